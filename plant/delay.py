"""History buffer for the delayed heater velocity v_f(t - tau).

Stores (t, v_f, dv_f/dt) at every accepted integrator step and interpolates between
them with cubic Hermite polynomials, which are fourth-order accurate like the integrator. For
times before the start the history is constant (spec §2: eta(s) = eta(0) for s < 0).

The samples are Python floats in lists: the plant queries the history several times per
step, one value at a time, and an element of a list costs a fraction of a numpy item
access (the arithmetic is the same, so the values are too).
"""
from __future__ import annotations

from bisect import bisect_right

import numpy as np

_COMPACT_AFTER = 256  # discarded samples kept before the lists are rebuilt without them


class DelayHistory:
    """Samples of one scalar signal and its derivative, oldest first.

    Attributes:
        start_time: t0; queries before it return the value at t0 (constant history).
    """

    def __init__(self, start_time: float, value: float, derivative: float):
        self.start_time = float(start_time)
        self._t: list[float] = []
        self._v: list[float] = []
        self._dv: list[float] = []
        self._first = 0  # the live samples are [_first, _end) of the lists
        self._end = 0
        self.append(start_time, value, derivative)

    def __len__(self) -> int:
        return self._end - self._first

    def append(self, t: float, value: float, derivative: float) -> None:
        """Add a sample at t, which must be later than the last one."""
        end = self._end
        if end and t <= self._t[end - 1]:
            raise ValueError(f"history time {t!r} is not after the last sample {self._t[end - 1]!r}")
        if end == len(self._t):
            if self._first >= _COMPACT_AFTER and self._first >= end - self._first:
                self._compact()
                end = self._end
            self._t.append(float(t))
            self._v.append(float(value))
            self._dv.append(float(derivative))
        else:  # past the end after a rollback: overwrite what the rollback undid
            self._t[end], self._v[end], self._dv[end] = float(t), float(value), float(derivative)
        self._end = end + 1

    def _compact(self) -> None:
        # new lists, never the old ones changed: a checkpoint keeps referring to its own
        live = slice(self._first, self._end)
        self._t, self._v, self._dv = self._t[live], self._v[live], self._dv[live]
        self._first, self._end = 0, len(self._t)

    def discard_before(self, t: float) -> None:
        """Forget samples no longer needed for queries at times >= t."""
        times, first, end = self._t, self._first, self._end
        while end - first >= 2 and times[first + 1] <= t:
            first += 1
        self._first = first

    def value(self, s: float) -> float:
        """The interpolated signal at time s (constant before the start time)."""
        t = self._t
        first, end = self._first, self._end
        oldest, newest = t[first], t[end - 1]
        if s <= oldest:
            if s < oldest and oldest != self.start_time:
                raise ValueError(f"history no longer holds time {s!r} (oldest {oldest!r})")
            return self._v[first]
        if s >= newest:
            if s > newest:
                raise ValueError(f"history does not reach time {s!r} yet (newest {newest!r})")
            return self._v[end - 1]
        i = bisect_right(t, s, first, end) - 1
        v, dv = self._v, self._dv
        t0, v0, dv0, v1, dv1 = t[i], v[i], dv[i], v[i + 1], dv[i + 1]
        h = t[i + 1] - t0
        x = (s - t0) / h
        x2, x3 = x * x, x * x * x
        return (2 * x3 - 3 * x2 + 1) * v0 + (x3 - 2 * x2 + x) * h * dv0 + (-2 * x3 + 3 * x2) * v1 + (x3 - x2) * h * dv1

    def checkpoint(self) -> tuple:
        """A cheap marker to undo the appends and discards that follow (no copies: the
        lists are only written past the end, and replaced, not changed, when compacted)."""
        return (self._t, self._v, self._dv, self._first, self._end)

    def rollback(self, mark: tuple) -> None:
        self._t, self._v, self._dv, self._first, self._end = mark

    def to_arrays(self) -> dict[str, np.ndarray]:
        """A copy of the live samples (for FMU state), with the start time."""
        live = slice(self._first, self._end)
        return {
            "t": np.array(self._t[live]),
            "v": np.array(self._v[live]),
            "dv": np.array(self._dv[live]),
            "start_time": np.array(self.start_time),
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> "DelayHistory":
        """Rebuild a history saved by :meth:`to_arrays`, bit for bit."""
        t, v, dv = (np.asarray(arrays[k], dtype=float) for k in ("t", "v", "dv"))
        if not (t.ndim == 1 and t.shape == v.shape == dv.shape and len(t) >= 1):
            raise ValueError(f"delay history: t, v, dv must be 1-D of one length >= 1; got {t.shape}, {v.shape}, {dv.shape}")
        if not (np.isfinite(t).all() and np.isfinite(v).all() and np.isfinite(dv).all() and (np.diff(t) > 0).all()):
            raise ValueError("delay history: t must increase and every value be finite")
        history = cls(float(arrays["start_time"]), 0.0, 0.0)
        history._t, history._v, history._dv = t.tolist(), v.tolist(), dv.tolist()
        history._first, history._end = 0, len(t)
        return history
