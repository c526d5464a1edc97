"""Error-controlled stepping: the loop of execution.py with each communication step chosen
from an estimate of the error it makes, through the components' FMU state.

Each step from t is taken twice from the same saved state: once as one step of h, once as
two of h/2. A master that holds its inputs over a step makes a local error of order h^2
(its global error is of order h), so the two differ by about the local error of the two
half steps, which the run keeps; the one step of h is only the probe. The step is
accepted when that difference, per output, is within the tolerance, and retaken from the
saved state with a smaller h when it is not. Then h for the next step follows from how
far the difference was from the tolerance (the step ratio is the error ratio to the
power 1/q, q the order of the difference in h), rounded down to the ladder of steps
H / 2^k below the largest step H: components that prepare something per step size (a
matrix exponential) make it for a few sizes only, and the communication points
lie on the grid of the finest step taken.

What the tolerance bounds differs by output, as what its error does differs:

- an output of a state the loop integrates (``accumulating``) carries every step's local
  error on to the end, about once for every unit of time the loop remembers it: its
  difference is held to ``tolerance * h`` (error per unit step), which keeps the global
  error proportional to the tolerance whatever the steps;
- an output set afresh each step (``per_step``, a sampled feedback law's command) carries
  no error of its own from step to step: its difference is held to ``tolerance``.

Both are relative to the largest magnitude the output has reached so far in the run.

Events act at their asked times exactly: a step ends where an event acts. Observers see
every accepted communication point (every ``interval``-th of them), as in execution.py.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .errors import RunError, StopRun
from .execution import FAILED, Observer
from .interrupts import deferred_interrupt
from .master import Master

SAFETY = 0.9
"""The next step aims at this fraction of the tolerance, so that it is seldom rejected."""
LARGEST_GROWTH, LARGEST_CUT = 2.0, 0.2
"""Bounds on the ratio of one step to the one before it."""
SMALLEST_STEP_FRACTION = 1e-10
"""A step shorter than this fraction of the horizon is refused (the tolerance cannot be
met: the run ends ``failed`` saying so, with what it reached), before t + h/2 rounds to t."""


@dataclass(frozen=True)
class StepControl:
    """How steps are chosen: the ``tolerance`` (relative, > 0), the ``largest_step`` (the
    scenario's step: the step its loop is meant to run at, never exceeded) and the
    ``first_step`` tried (default: the largest)."""

    tolerance: float
    largest_step: float
    first_step: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.tolerance) and self.tolerance > 0):
            raise RunError(f"the tolerance must be a finite number > 0, got {self.tolerance!r}")
        if not (math.isfinite(self.largest_step) and self.largest_step > 0):
            raise RunError(f"the largest step must be a finite number > 0, got {self.largest_step!r}")

    def next_step(self, h: float, ratio: float, order: float) -> float:
        """The step after one of ``h`` whose error was ``ratio`` times the allowed, the
        error of order ``order`` in h: on the ladder largest_step / 2^k."""
        if ratio <= 0:
            factor = LARGEST_GROWTH
        else:
            factor = min(LARGEST_GROWTH, max(LARGEST_CUT, SAFETY * ratio ** (-1.0 / order)))
        proposed = min(self.largest_step, h * factor)
        rung = math.ceil(math.log2(self.largest_step / proposed) - 1e-9)
        return self.largest_step * 2.0 ** -rung


class ErrorNorm:
    """The step's error against the tolerance, from the outputs ``read()`` returns
    (a copy; shape (n,)), of which the positions ``accumulating`` are held per unit step
    and the rest per step (see the module docstring)."""

    def __init__(self, read: Callable[[], np.ndarray], accumulating: Sequence[bool]):
        self.read = read
        self.accumulating = np.asarray(accumulating, dtype=bool)
        self.peak = np.zeros(len(self.accumulating))

    def start(self) -> None:
        self.peak = np.abs(self.read())

    def ratio(self, one_step: np.ndarray, two_steps: np.ndarray, h: float, tolerance: float) -> tuple[float, float]:
        """(the largest error over the allowed, the order in h of the output that set it):
        below 1 the step is accepted."""
        self.peak = np.maximum(self.peak, np.abs(two_steps))
        scale = np.where(self.peak > 0, self.peak, 1.0)
        relative = np.abs(two_steps - one_step) / scale
        allowed = np.where(self.accumulating, tolerance * h, tolerance)
        ratios = relative / allowed
        if not ratios.size:
            return 0.0, 2.0
        if not np.all(np.isfinite(ratios)):
            return math.inf, 2.0
        worst = int(np.argmax(ratios))
        # the local error is of order 2 in h; per unit step, one order less is asked of it
        return float(ratios[worst]), (1.0 if self.accumulating[worst] else 2.0)


class TimedManipulator(Protocol):
    def times(self) -> Iterable[float]:
        """The times at which :meth:`act_at` runs (before the step from that time)."""

    def act_at(self, time: float) -> None:
        ...


@dataclass
class StepRecord:
    """What the run took: ``accepted`` steps (each two of half its length in the
    components), ``rejected`` ones (taken again shorter), and the shortest and longest
    accepted step."""

    accepted: int = 0
    rejected: int = 0
    shortest: float = math.inf
    longest: float = 0.0

    @property
    def component_steps(self) -> int:
        """doStep calls each component made: three per step taken (the probe and the two
        halves), accepted or not."""
        return 3 * (self.accepted + self.rejected)

    def summary(self) -> dict:
        return {"accepted_steps": self.accepted, "rejected_steps": self.rejected,
                "component_steps": self.component_steps,
                "shortest_step": self.shortest if self.accepted else None,
                "longest_step": self.longest if self.accepted else None}


class AdaptiveExecution:
    """Steps ``master`` from ``start_time`` to ``stop_time``, each step chosen by
    ``control`` from ``norm`` (see the module docstring), with observers and timed
    manipulators. ``record`` says what was taken, also after :meth:`run` raised."""

    def __init__(self, master: Master, start_time: float, stop_time: float, control: StepControl,
                 norm: ErrorNorm, observers: Iterable[Observer] = (),
                 manipulators: Iterable[TimedManipulator] = ()):
        self.master, self.start_time, self.stop_time = master, start_time, stop_time
        self.control, self.norm = control, norm
        self.observers = list(observers)
        self.acting: dict[float, list[TimedManipulator]] = {}
        for manipulator in manipulators:
            for time in manipulator.times():
                self.acting.setdefault(max(time, start_time), []).append(manipulator)
        self.record = StepRecord()

    @property
    def steps(self) -> int:
        """The accepted steps (as execution.Execution's ``steps``)."""
        return self.record.accepted

    def _act(self, t: float, ends: list[float]) -> None:
        """Run the manipulators whose time has come (at t, to rounding); drop them from ``ends``."""
        while ends and ends[0] <= t + self._rounding:
            asked = ends.pop(0)
            for manipulator in self.acting[asked]:
                manipulator.act_at(asked)

    def run(self) -> None:
        horizon = self.stop_time - self.start_time
        self._rounding = 1e-12 * max(1.0, abs(self.stop_time))
        smallest = SMALLEST_STEP_FRACTION * horizon
        ends = sorted(time for time in self.acting if time < self.stop_time - self._rounding)
        watching = [(observer, observer.interval) for observer in self.observers]
        t = self.start_time
        for observer in self.observers:
            observer.start(t)
        self.norm.start()
        h = min(self.control.first_step or self.control.largest_step, self.control.largest_step)
        with deferred_interrupt() as interrupt:
            while t < self.stop_time - self._rounding:
                if interrupt.requested:
                    raise KeyboardInterrupt
                self._act(t, ends)
                until = ends[0] if ends else self.stop_time
                step = until - t if until - t <= h * (1 + 1e-9) else h  # a step ends at the next event
                if step < smallest:  # the run fails here, keeping what it reached
                    raise StopRun(FAILED, f"the step the tolerance {self.control.tolerance:g} asks for fell "
                                          f"below {smallest:.3g} at t = {t:g}: raise the tolerance")
                ratio, order = self._try(t, step)
                if ratio <= 1.0:
                    t = until if step == until - t else t + step
                    self._accepted(step)
                    for observer, interval in watching:
                        if self.steps % interval == 0:
                            observer.observe(self.steps, t)
                else:
                    self.record.rejected += 1
                h = self.control.next_step(step, ratio, order)

    def _try(self, t: float, h: float) -> tuple[float, float]:
        """One step of h from t, taken as the probe and as two halves; the components end
        after the halves if accepted, else back at t. (error ratio, its order)."""
        master, norm = self.master, self.norm
        before = master.get_state()
        try:
            master.step(t, h)
            one_step = norm.read()
            master.set_state(before)
            master.step(t, h / 2)
            master.step(t + h / 2, h / 2)
            ratio, order = norm.ratio(one_step, norm.read(), h, self.control.tolerance)
            if ratio > 1.0:
                master.set_state(before)
        finally:
            master.free_state(before)  # else the components hold every step's state to the end
        return ratio, order

    def _accepted(self, h: float) -> None:
        record = self.record
        record.accepted += 1
        record.shortest, record.longest = min(record.shortest, h), max(record.longest, h)
