"""History buffer for the delayed heater velocity v_f(t - tau).

Stores (t, v_f, dv_f/dt) at every accepted integrator step and interpolates between
them with cubic Hermite polynomials, which are fourth-order accurate like the integrator. For
times before the start the history is constant (spec §2: eta(s) = eta(0) for s < 0).
"""
from __future__ import annotations

from bisect import bisect_right

import numpy as np


class DelayHistory:
    """Samples of one scalar signal and its derivative, oldest first.

    Attributes:
        start_time: t0; queries before it return the value at t0 (constant history).
    """

    def __init__(self, start_time: float, value: float, derivative: float, capacity: int = 256):
        self.start_time = float(start_time)
        self._t = np.empty(capacity)
        self._v = np.empty(capacity)
        self._dv = np.empty(capacity)
        self._first = 0
        self._end = 0
        self.append(start_time, value, derivative)

    def __len__(self) -> int:
        return self._end - self._first

    def append(self, t: float, value: float, derivative: float) -> None:
        """Add a sample at t, which must be later than the last one."""
        if self._end and t <= self._t[self._end - 1]:
            raise ValueError(f"history time {t!r} is not after the last sample {self._t[self._end - 1]!r}")
        if self._end == len(self._t):
            self._make_room()
        self._t[self._end] = t
        self._v[self._end] = value
        self._dv[self._end] = derivative
        self._end += 1

    def _make_room(self) -> None:
        n = len(self)
        capacity = len(self._t) if n < len(self._t) // 2 else 2 * len(self._t)
        for name in ("_t", "_v", "_dv"):
            old = getattr(self, name)
            new = np.empty(capacity)
            new[:n] = old[self._first:self._end]
            setattr(self, name, new)
        self._first, self._end = 0, n

    def discard_before(self, t: float) -> None:
        """Forget samples no longer needed for queries at times >= t."""
        times = self._t
        while self._end - self._first >= 2 and times.item(self._first + 1) <= t:
            self._first += 1

    def value(self, s: float) -> float:
        """The interpolated signal at time s (constant before the start time)."""
        # bisect and item() on Python floats: a numpy call per query costs more than the
        # whole interpolation, and the plant asks for several values every step
        t = self._t
        first, end = self._first, self._end
        if s <= t.item(first):
            if s < t.item(first) and t.item(first) != self.start_time:
                raise ValueError(f"history no longer holds time {s!r} (oldest {t.item(first)!r})")
            return self._v.item(first)
        if s >= t.item(end - 1):
            if s > t.item(end - 1):
                raise ValueError(f"history does not reach time {s!r} yet (newest {t.item(end - 1)!r})")
            return self._v.item(end - 1)
        i = bisect_right(t, s, first, end) - 1
        t0, v0, dv0 = t.item(i), self._v.item(i), self._dv.item(i)
        v1, dv1 = self._v.item(i + 1), self._dv.item(i + 1)
        h = t.item(i + 1) - t0
        x = (s - t0) / h
        x2, x3 = x * x, x * x * x
        return (2 * x3 - 3 * x2 + 1) * v0 + (x3 - 2 * x2 + x) * h * dv0 + (-2 * x3 + 3 * x2) * v1 + (x3 - x2) * h * dv1

    def checkpoint(self) -> tuple:
        """A cheap marker to undo the appends and discards that follow (no copies: the
        arrays are only written past the end, and replaced, not changed, when they grow)."""
        return (self._t, self._v, self._dv, self._first, self._end)

    def rollback(self, mark: tuple) -> None:
        self._t, self._v, self._dv, self._first, self._end = mark

    def to_arrays(self) -> dict[str, np.ndarray]:
        """A copy of the live samples (for FMU state), with the start time."""
        sl = slice(self._first, self._end)
        return {
            "t": self._t[sl].copy(),
            "v": self._v[sl].copy(),
            "dv": self._dv[sl].copy(),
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
        history = cls(float(arrays["start_time"]), 0.0, 0.0, capacity=max(256, 2 * len(t)))
        n = len(t)
        history._t[:n], history._v[:n], history._dv[:n] = t, v, dv
        history._first, history._end = 0, n
        return history
