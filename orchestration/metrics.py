"""Figures of merit computed from results (plain numpy, no FMI)."""
from __future__ import annotations

import numpy as np


def settling_time(time: np.ndarray, norm: np.ndarray, fraction: float) -> float:
    """The time after which ``norm`` stays below ``fraction * norm[0]``.

    Returns time[0] if it never rises above, and NaN if it is still above at the end
    (never settled within the run).
    """
    time, norm = np.asarray(time), np.asarray(norm)
    above = np.nonzero(~(norm < fraction * norm[0]))[0]  # NaN counts as above
    if above.size == 0:
        return float(time[0])
    last = above[-1]
    return float(time[last + 1]) if last + 1 < len(time) else float("nan")
