"""The coupling error of a co-simulation, estimated from the same system at h, 2h and 4h
(Richardson): no physics, only rows of results against time.

A master that holds every input constant over a communication step (Gauss-Seidel,
Jacobi) makes an error of first order in h against the limit h -> 0 (the one its
refinement series measures: tests/unit/test_integrator.py). Where the error is in its
asymptotic range, y_h - y* = C h + O(h^2), so y_2h - y_h = C h + O(h^2): the run at 2h,
against the run at h, estimates the error of the run at h itself,
e_h = |y_h - y_2h| / (2^p - 1) with p = 1. The run at 4h checks that range: the observed
order log2(max|y_4h - y_2h| / max|y_2h - y_h|) near p says the estimate can be trusted.

This estimates the global error of the whole trajectory, which is what a result is
judged by; a step-doubling estimate of each macro step's local error would leave out how
the loop carries errors on (it damps them when the loop is stable, and grows them when it
is not).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

ORDER = 1
"""The coupling's order in h (inputs held over each communication step)."""


@dataclass(frozen=True)
class CouplingError:
    """The estimated error of a run at step ``step`` against the limit h -> 0.

    Attributes:
        step: the run's communication step h.
        largest: column -> the largest estimated error over the run, in the column's unit.
        observed_order: column -> log2 of the 4h-2h difference over the 2h-h difference
            (near ORDER where the estimate holds; NaN where both are round-off).
        times: the times of ``over_time`` (the run's recorded times on the 2h grid).
        over_time: column -> the estimated error at ``times``.
        note: why the order could not be observed ("" if it was).
    """

    step: float
    largest: dict[str, float]
    observed_order: dict[str, float]
    times: np.ndarray
    over_time: dict[str, np.ndarray]
    note: str = ""

    def summary(self) -> dict:
        """The JSON form (no arrays)."""
        return {"step": self.step, "order": ORDER, "method": "Richardson: the run again at 2h and 4h; "
                "|y_h - y_2h| / (2^p - 1) with p = 1, the coupling's order",
                "largest": {c: float(v) for c, v in self.largest.items()},
                "observed_order": {c: _rounded(v) for c, v in self.observed_order.items()},
                **({"note": self.note} if self.note else {})}


def _rounded(value: float) -> float | None:
    return None if not np.isfinite(value) else round(float(value), 3)


def _keys(rows: np.ndarray, step: float) -> np.ndarray:
    """The rows' times as whole multiples of ``step`` (communication points are
    start + n h, to round-off)."""
    return np.rint(rows["time"] / step).astype(np.int64)


def estimate(fine: np.ndarray, coarse: np.ndarray, coarser: np.ndarray | None, columns: Sequence[str],
             step: float, note: str = "") -> CouplingError:
    """The error of ``fine`` (rows at step h) from the same run at 2h (``coarse``) and
    4h (``coarser``; None if it has none: no observed order, and ``note`` says why);
    rows are structured arrays with "time" and ``columns``, each in time order, compared
    at the times both runs recorded."""
    if coarser is None:
        coarser = coarse[:0]
    kf, kc, kcc = _keys(fine, step), _keys(coarse, step), _keys(coarser, step)
    two = np.intersect1d(kf, kc)
    four = np.intersect1d(two, kcc)
    f2, c2 = np.searchsorted(kf, two), np.searchsorted(kc, two)
    f4, c4, cc4 = np.searchsorted(kf, four), np.searchsorted(kc, four), np.searchsorted(kcc, four)
    largest, observed, over_time = {}, {}, {}
    for c in columns:
        error = np.abs(fine[c][f2] - coarse[c][c2]) / (2**ORDER - 1)
        over_time[c] = error
        largest[c] = float(np.max(error)) if error.size else float("nan")
        near = float(np.max(np.abs(fine[c][f4] - coarse[c][c4]), initial=0.0))
        far = float(np.max(np.abs(coarse[c][c4] - coarser[c][cc4]), initial=0.0))
        observed[c] = float(np.log2(far / near)) if near > 0 and far > 0 else float("nan")
    return CouplingError(step, largest, observed, fine["time"][f2], over_time, note)
