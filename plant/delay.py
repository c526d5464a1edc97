"""History buffer for the delayed heater velocity v_f(t - tau).

Stores (t, v_f, dv_f/dt) at every accepted integrator step and interpolates between
them with cubic Hermite polynomials, which are fourth-order accurate like the integrator. For
times before the start the history is constant (spec §2: eta(s) = eta(0) for s < 0).

Each interval's cubic is written in powers of x = (s - t_i) / h_i once, when the sample
that ends it arrives (:func:`hermite_cubic`): a query is then a Horner evaluation, and the
plant queries three points of every step. The samples are Python floats in lists: an
element of a list costs a fraction of a numpy item access.
"""
from __future__ import annotations

from bisect import bisect_right

import numpy as np

_COMPACT_AFTER = 256  # discarded samples kept before the lists are rebuilt without them
CROSSINGS_KEPT = 64  # level crossings remembered (the newest; a caller looks a few delays back)


def hermite_cubic(t0: float, v0: float, dv0: float, t1: float, v1: float, dv1: float) -> tuple:
    """The cubic Hermite interpolant of (v0, dv0) at t0 and (v1, dv1) at t1 as
    (t0, h, v0, c1, c2, c3): v(s) = v0 + x (c1 + x (c2 + x c3)) with x = (s - t0) / h."""
    h = t1 - t0
    return t0, h, v0, h * dv0, 3.0 * (v1 - v0) - h * (2.0 * dv0 + dv1), 2.0 * (v0 - v1) + h * (dv0 + dv1)


def cubic_root(cubic: tuple, level: float) -> float:
    """The time in the cubic's interval where it equals ``level``, given that its ends
    lie on either side of it (bisection, 2^-60 of the interval: a cubic may bend back)."""
    t0, h, v0, c1, c2, c3 = cubic
    below = v0 < level
    lo, hi = 0.0, 1.0
    for _ in range(60):
        x = 0.5 * (lo + hi)
        if (v0 + x * (c1 + x * (c2 + x * c3)) < level) == below:
            lo = x
        else:
            hi = x
    return t0 + h * 0.5 * (lo + hi)


class DelayHistory:
    """Samples of one scalar signal and its derivative, oldest first.

    Attributes:
        start_time: t0; queries before it return the value at t0 (constant history).
        level: with a value, the history also finds where its interpolant crosses it
            (:meth:`crossings_between`; King's law's flow reversal, v_f = -1/3).
    """

    def __init__(self, start_time: float, value: float, derivative: float, level: float | None = None):
        self.start_time = float(start_time)
        self.level = level
        self._t: list[float] = []
        self._v: list[float] = []
        self._dv: list[float] = []
        self._cubics: list[tuple] = []  # [i]: the cubic from sample i to sample i + 1
        # (n, time): the level crossed in the cubic that starts at the n-th sample ever
        # appended, in time order; kept beyond the live samples (a caller may look
        # further back than it queries), the last CROSSINGS_KEPT of them. Read-only to
        # others: crossings[-1][1] is the latest (or one a rollback undid) at a glance
        self.crossings: list[tuple[int, float]] = []
        self._base = 0  # how many samples were dropped from the lists' front (compaction)
        self._first = 0  # the live samples are [_first, _end) of the lists
        self._end = 0
        self.append(start_time, value, derivative)

    def __len__(self) -> int:
        return self._end - self._first

    def append(self, t: float, value: float, derivative: float) -> None:
        """Add a sample at t, which must be later than the last one."""
        end = self._end
        t, value, derivative = float(t), float(value), float(derivative)
        if end:
            last = end - 1
            if t <= self._t[last]:
                raise ValueError(f"history time {t!r} is not after the last sample {self._t[last]!r}")
            cubic = hermite_cubic(self._t[last], self._v[last], self._dv[last], t, value, derivative)
        if end == len(self._t):
            if self._first >= _COMPACT_AFTER and self._first >= end - self._first:
                self._compact()
                end = self._end
            self._t.append(t)
            self._v.append(value)
            self._dv.append(derivative)
            if end:
                self._cubics.append(cubic)
        else:  # past the end after a rollback: overwrite what the rollback undid
            self._t[end], self._v[end], self._dv[end] = t, value, derivative
            self._cubics[end - 1] = cubic
        if end and self.level is not None:
            self._note_crossing(self._base + end - 1, cubic)
        self._end = end + 1

    def _note_crossing(self, n: int, cubic: tuple) -> None:
        crossings, level = self.crossings, self.level
        assert level is not None
        if crossings and crossings[-1][0] >= n:  # left from before a rollback: a new list
            self.crossings = crossings = [c for c in crossings if c[0] < n]
        v0, v1 = cubic[2], cubic[2] + cubic[3] + cubic[4] + cubic[5]
        if (v0 < level) != (v1 < level):
            if len(crossings) >= CROSSINGS_KEPT:
                self.crossings = crossings = crossings[-CROSSINGS_KEPT // 2:]
            crossings.append((n, cubic_root(cubic, level)))

    def crossings_between(self, after: float, before: float) -> list[float]:
        """The times in [after, before] where the interpolant crosses ``level`` (one per
        interval whose ends lie on either side of it), oldest first."""
        found = []
        last = self._base + self._end - 1  # crossings at or past it are left from before a rollback
        for n, time in reversed(self.crossings):
            if time < after:
                break
            if n < last and time <= before:
                found.append(time)
        return found[::-1]
    def _compact(self) -> None:
        # new lists, never the old ones changed: a checkpoint keeps referring to its own
        live = slice(self._first, self._end)
        self._t, self._v, self._dv = self._t[live], self._v[live], self._dv[live]
        self._cubics = self._cubics[self._first:self._end - 1]
        self._base += self._first
        self._first, self._end = 0, len(self._t)

    def discard_before(self, t: float) -> None:
        """Forget samples no longer needed for queries at times >= t."""
        times, first, end = self._t, self._first, self._end
        while end - first >= 2 and times[first + 1] <= t:
            first += 1
        self._first = first

    def value(self, s: float) -> float:
        """The interpolated signal at time s (constant before the start time)."""
        return self.values((s,))[0]

    def values(self, times) -> list[float]:
        """:meth:`value` at each of ``times``, which must not decrease: one search for
        the first, then forward from there (the delayed plant asks for three points in
        one step's window, every step)."""
        t, v, cubics = self._t, self._v, self._cubics
        first, end = self._first, self._end
        oldest, newest = t[first], t[end - 1]
        out, i = [], None
        for s in times:
            if s <= oldest:
                if s < oldest and oldest != self.start_time:
                    raise ValueError(f"history no longer holds time {s!r} (oldest {oldest!r})")
                out.append(v[first])
                continue
            if s >= newest:
                if s > newest:
                    raise ValueError(f"history does not reach time {s!r} yet (newest {newest!r})")
                out.append(v[end - 1])
                continue
            if i is None:
                i = bisect_right(t, s, first, end) - 1
            else:  # the last sample at or before s, as bisect_right would find it
                while t[i + 1] <= s:
                    i += 1
            t0, h, v0, c1, c2, c3 = cubics[i]
            x = (s - t0) / h
            out.append(v0 + x * (c1 + x * (c2 + x * c3)))
        return out

    def checkpoint(self) -> tuple:
        """A cheap marker to undo the appends and discards that follow (no copies: the
        lists are only written past the end, and replaced, not changed, when compacted; the
        crossings past the end are ignored, and dropped by the next append)."""
        return (self._t, self._v, self._dv, self._cubics, self.crossings, self._base, self._first, self._end)

    def rollback(self, mark: tuple) -> None:
        self._t, self._v, self._dv, self._cubics, self.crossings, self._base, self._first, self._end = mark

    def to_arrays(self) -> dict[str, np.ndarray]:
        """A copy of the live samples (for FMU state), with the start time and the
        crossings' times."""
        live = slice(self._first, self._end)
        last = self._base + self._end - 1
        return {
            "t": np.array(self._t[live]),
            "v": np.array(self._v[live]),
            "dv": np.array(self._dv[live]),
            "start_time": np.array(self.start_time),
            "crossings": np.array([time for n, time in self.crossings if n < last], dtype=float),
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], level: float | None = None) -> DelayHistory:
        """Rebuild a history saved by :meth:`to_arrays`, bit for bit."""
        t, v, dv = (np.asarray(arrays[k], dtype=float) for k in ("t", "v", "dv"))
        if not (t.ndim == 1 and t.shape == v.shape == dv.shape and len(t) >= 1):
            raise ValueError(
                f"delay history: t, v, dv must be 1-D of one length >= 1; got {t.shape}, {v.shape}, {dv.shape}"
            )
        if not (np.isfinite(t).all() and np.isfinite(v).all() and np.isfinite(dv).all() and (np.diff(t) > 0).all()):
            raise ValueError("delay history: t must increase and every value be finite")
        history = cls(float(arrays["start_time"]), 0.0, 0.0, level)
        history._t, history._v, history._dv = t.tolist(), v.tolist(), dv.tolist()
        t, v, dv = history._t, history._v, history._dv
        history._cubics = [hermite_cubic(t[i], v[i], dv[i], t[i + 1], v[i + 1], dv[i + 1]) for i in range(len(t) - 1)]
        crossings = np.asarray(arrays.get("crossings", ()), dtype=float).reshape(-1)
        if not (np.isfinite(crossings).all() and (np.diff(crossings) >= 0).all()):
            raise ValueError("delay history: crossings must be finite and in time order")
        history.crossings = [(-1, float(c)) for c in crossings]  # older than every sample to come
        history._first, history._end = 0, len(t)
        return history
