"""Figures of merit of a closed-loop run (plain numpy on sampled arrays, no FMI):
settling of the modal amplitude ||eta||, the peak command, the final learnt values.

Each is an accumulator fed the samples in blocks, in time order (a long run's rows as
they are recorded, never all in memory), or all at once; the functions below are one
block's worth of them."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

_PENDING = object()  # above the threshold at the last sample seen: settled at the next one, if any


class Settling:
    """When ``norm`` settles below ``fraction`` of its first value, fed in blocks: the
    time after which it stays below (the first sample's time if it never rose above; NaN
    while it is above at the last sample)."""

    def __init__(self, fraction: float):
        self.fraction = fraction
        self._first: float | None = None
        self._start: float | None = None
        self._settled: object = None  # None (never above), _PENDING, or the time

    def update(self, time: np.ndarray, norm: np.ndarray) -> Settling:
        if len(time) == 0:
            return self
        if self._first is None:
            self._first, self._start = float(norm[0]), float(time[0])
        above = np.nonzero(~(norm < self.fraction * self._first))[0]  # NaN counts as above
        if above.size:
            last = above[-1]
            self._settled = float(time[last + 1]) if last + 1 < len(time) else _PENDING
        elif self._settled is _PENDING:
            self._settled = float(time[0])
        return self

    def time(self) -> float:
        if self._settled is None:
            return self._start if self._start is not None else float("nan")
        return float("nan") if self._settled is _PENDING else float(self._settled)  # type: ignore[arg-type]  # a time


def settling_time(time: np.ndarray, norm: np.ndarray, fraction: float) -> float:
    """The time after which ``norm`` stays below ``fraction * norm[0]``.

    Returns time[0] if it never rises above, and NaN if it is still above at the end
    (never settled within the run).
    """
    return Settling(fraction).update(np.asarray(time), np.asarray(norm)).time()


def _finite_or_none(x: float | None) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


class GrowthFit:
    """The exponential fit ||eta|| ~ exp(offset + rate t), by least squares on log ||eta||
    over the samples where ||eta|| is finite and > 0, fed in blocks (its sums, the times
    counted from the first sample's, so that they stay small)."""

    EXPONENTIAL = 0.8
    """The share of log ||eta||'s variance a line must explain for the run to grow (or
    decay) exponentially; below it the run is bounded (a limit cycle, or irregular)."""

    def __init__(self):
        self._t0: float | None = None
        self._sums = np.zeros(6)  # n, sum t, sum t^2, sum y, sum t y, sum y^2

    def update(self, time: np.ndarray, norm: np.ndarray) -> GrowthFit:
        keep = np.isfinite(norm) & (norm > 0)
        if keep.any():
            if self._t0 is None:
                self._t0 = float(time[keep][0])
            t, y = time[keep] - self._t0, np.log(norm[keep])
            self._sums += [t.size, t.sum(), t.dot(t), y.sum(), t.dot(y), y.dot(y)]
        return self

    def fit(self) -> tuple[float, float, float] | None:
        """(rate, offset, explained share of the variance), the offset for the times as
        given; None with fewer than three samples or no spread in time."""
        n, st, stt, sy, sty, syy = self._sums
        denominator = n * stt - st * st
        if n < 3 or denominator <= 0 or self._t0 is None:
            return None
        rate = (n * sty - st * sy) / denominator
        offset = (sy - rate * st) / n
        spread = syy - sy * sy / n
        residual = syy - offset * sy - rate * sty
        explained = 1.0 - residual / spread if spread > 0 else 0.0
        return float(rate), float(offset - rate * self._t0), float(explained)


class ModalFigures:
    """:func:`modal_figures`, fed blocks of (time, eta) in time order."""

    KEYS = {"settling_time_1pct": 1e-2, "settling_time_0.1pct": 1e-3}

    def __init__(self, fit_growth: bool = True):
        """``fit_growth``: fit the growth rate too (what an open loop reports)."""
        self._settling = {key: Settling(fraction) for key, fraction in self.KEYS.items()}
        self._initial: float | None = None
        self._final: float | None = None
        self.growth = GrowthFit() if fit_growth else None

    def update(self, time: np.ndarray, eta: np.ndarray) -> ModalFigures:
        if len(time):
            norm = np.linalg.norm(eta, axis=1)
            self._initial = float(norm[0]) if self._initial is None else self._initial
            self._final = float(norm[-1])
            for settling in self._settling.values():
                settling.update(time, norm)
            if self.growth is not None:
                self.growth.update(time, norm)
        return self

    def growth_figures(self) -> dict[str, Any]:
        """Without a controller: the growth rate sigma of ||eta|| ~ exp(sigma t) where a
        line explains log ||eta|| (else None: bounded) and the share it explains."""
        fit = None if self.growth is None else self.growth.fit()
        if fit is None:
            return {"growth_rate": None, "growth_fit_r2": None}
        rate, _, explained = fit
        return {"growth_rate": rate if explained >= GrowthFit.EXPONENTIAL else None, "growth_fit_r2": explained}

    def figures(self, complete: bool) -> dict[str, Any]:
        return {
            "eta_norm_initial": self._initial,
            "eta_norm_final": _finite_or_none(self._final),
            **{key: _finite_or_none(s.time()) for key, s in self._settling.items()},
            "converged_0.1pct": bool(complete and self._final is not None and self._initial is not None
                                     and self._final < 1e-3 * self._initial),
        }


def modal_figures(time: np.ndarray, eta: np.ndarray, complete: bool) -> dict[str, Any]:
    """||eta|| at the start and the end, the settling times to 1 % and 0.1 % of
    ||eta(0)|| and whether it converged to 0.1 %; ``eta`` has shape (rows, N). The
    settling times are those the samples show (None: still above at the last sample), so
    a run that stopped early keeps what it reached; it has not converged, though."""
    return ModalFigures().update(np.asarray(time), np.asarray(eta)).figures(complete)


class ControllerFigures:
    """:func:`controller_figures`, fed blocks in time order: the running peak |u|, the
    last values of ``final`` and d_hat, the first value of the stability condition."""

    def __init__(self):
        self._peak: float | None = None
        self._final: dict[str, float] = {}
        self._d_hat: np.ndarray | None = None
        self._stability: bool | None = None

    def update(self, actuator: np.ndarray | None = None, final: dict[str, np.ndarray] | None = None,
               d_hat: np.ndarray | None = None, stability: np.ndarray | None = None) -> ControllerFigures:
        """Columns of one block: ``actuator`` (rows, K), ``final`` name -> (rows,),
        ``d_hat`` (rows, N), ``stability`` (rows,)."""
        if actuator is not None and actuator.size:
            peak = float(np.max(np.abs(actuator)))  # NaN stays NaN
            self._peak = peak if self._peak is None else float(np.max([self._peak, peak]))
        for name, column in (final or {}).items():
            if len(column):
                self._final[name] = float(column[-1])
        if d_hat is not None and d_hat.size:
            self._d_hat = np.array(d_hat[-1])
        if stability is not None and len(stability) and self._stability is None:
            self._stability = bool(stability[0])
        return self

    def figures(self) -> dict[str, Any]:
        figures: dict[str, Any] = {}
        if self._peak is not None:
            figures["peak_abs_actuator"] = _finite_or_none(self._peak)
        for name, value in self._final.items():
            figures[f"final_{name}"] = _finite_or_none(value)
        if self._d_hat is not None:
            figures["final_d_hat"] = [_finite_or_none(v) for v in self._d_hat]
        if self._stability is not None:
            figures["stability_condition_met"] = self._stability
        return figures


def controller_figures(actuator: np.ndarray | None = None, final: dict[str, float] | None = None,
                       d_hat: np.ndarray | None = None, stability: bool | None = None) -> dict[str, Any]:
    """The peak |u| over the run (``actuator`` shape (rows, K)), the final values of
    ``final`` (k1, k2, cost: name -> value), the final d_hat (shape (rows, N)) and the
    stability condition (30) as checked at the start."""
    figures = ControllerFigures().update(
        actuator, {name: np.array([value]) for name, value in (final or {}).items()}, d_hat,
        None if stability is None else np.array([stability])).figures()
    return figures
