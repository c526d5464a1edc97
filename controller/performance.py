"""Figures of merit of a closed-loop run (plain numpy on sampled arrays, no FMI):
settling of the modal amplitude ||eta||, the peak command, the final learnt values."""
from __future__ import annotations

import math
from typing import Any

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


def _finite_or_none(x: float | None) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def modal_figures(time: np.ndarray, eta: np.ndarray, complete: bool) -> dict[str, Any]:
    """||eta|| at the start and the end, the settling times to 1 % and 0.1 % of
    ||eta(0)|| and whether it converged to 0.1 %; ``eta`` has shape (rows, N). The
    settling times are those the samples show (None: still above at the last sample), so
    a run that stopped early keeps what it reached; it has not converged, though."""
    norm = np.linalg.norm(eta, axis=1)
    return {
        "eta_norm_initial": float(norm[0]),
        "eta_norm_final": _finite_or_none(norm[-1]),
        "settling_time_1pct": _finite_or_none(settling_time(time, norm, 1e-2)),
        "settling_time_0.1pct": _finite_or_none(settling_time(time, norm, 1e-3)),
        "converged_0.1pct": bool(complete and norm[-1] < 1e-3 * norm[0]),
    }


def controller_figures(actuator: np.ndarray | None = None, final: dict[str, float] | None = None,
                       d_hat: np.ndarray | None = None, stability: bool | None = None) -> dict[str, Any]:
    """The peak |u| over the run (``actuator`` shape (rows, K)), the final values of
    ``final`` (k1, k2, cost: name -> value), the final d_hat (shape (rows, N)) and the
    stability condition (30) as checked at the start."""
    figures: dict[str, Any] = {}
    if actuator is not None and actuator.size:
        figures["peak_abs_actuator"] = _finite_or_none(float(np.max(np.abs(actuator))))
    for name, value in (final or {}).items():
        figures[f"final_{name}"] = _finite_or_none(value)
    if d_hat is not None and d_hat.size:
        figures["final_d_hat"] = [_finite_or_none(v) for v in d_hat[-1]]
    if stability is not None:
        figures["stability_condition_met"] = bool(stability)
    return figures
