"""The co-simulation loop, kept apart (as in libcosim) from what watches and what changes
a run:

- an **observer** watches: it is told the start and then every ``interval``-th
  communication point (a recorder, a divergence guard, a progress bar); it may end the
  run by raising :class:`StopRun`;
- a **manipulator** changes inputs: it names the communication steps before which it
  acts (``steps``) and acts there (the scenario's timed events).

The loop itself only steps the master, so the structure costs nothing per step beyond
one dictionary look-up and the observers whose interval is due. Ctrl-C is a flag
checked between steps (interrupts.py), never an exception inside FMU code.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from typing import Protocol

from .errors import StopRun
from .interrupts import deferred_interrupt

COMPLETE, FAILED, DIVERGED, INTERRUPTED = "complete", "failed", "diverged", "interrupted"
"""How a run ended (its status)."""


class Observer(Protocol):
    interval: int  # observe() after every interval-th step

    def start(self, t: float) -> None:
        """The state after initialisation, at the start time."""

    def observe(self, steps: int, t: float) -> None:
        """The state after ``steps`` steps, at time t."""


class Manipulator(Protocol):
    def steps(self) -> Iterable[int]:
        """The step indices n before which :meth:`act` runs (step n goes from t_n)."""

    def act(self, n: int) -> None:
        ...


class Stepper(Protocol):
    def step(self, t: float, h: float) -> None:
        ...


class Execution:
    """Steps ``master`` ``n_steps`` times from ``start_time`` (t_n = start_time + n step),
    with observers and manipulators (see the module docstring).

    ``steps`` counts the completed steps, also after :meth:`run` raised: StopRun (from
    an observer), KeyboardInterrupt (Ctrl-C, at a step boundary) or the master's own
    error. The observers have seen every completed communication point up to then."""

    def __init__(self, master: Stepper, start_time: float, step: float, n_steps: int,
                 observers: Iterable[Observer] = (), manipulators: Iterable[Manipulator] = ()):
        self.master, self.start_time, self.step, self.n_steps = master, start_time, step, n_steps
        self.observers = list(observers)
        self.acting: dict[int, list[Manipulator]] = {}
        for manipulator in manipulators:
            for n in manipulator.steps():
                self.acting.setdefault(n, []).append(manipulator)
        self.steps = 0

    def run(self) -> None:
        start, h, acting, master = self.start_time, self.step, self.acting, self.master
        watching = [(observer, observer.interval) for observer in self.observers]
        for observer in self.observers:
            observer.start(start)
        with deferred_interrupt() as interrupt:
            for n in range(self.n_steps):
                if interrupt.requested:
                    raise KeyboardInterrupt
                if n in acting:
                    for manipulator in acting[n]:
                        manipulator.act(n)
                master.step(start + n * h, h)
                self.steps = steps = n + 1
                for observer, interval in watching:
                    if steps % interval == 0:
                        observer.observe(steps, start + steps * h)


class Runnable(Protocol):
    def run(self) -> None: ...


def run_to_end(execution: Runnable, last_time: Callable[[], float],
               failures: tuple[type[Exception], ...] = ()) -> tuple[str, str, float]:
    """Run ``execution`` and say how it ended: (status, error, wall time in s). The status
    is complete, an observer's StopRun status, failed (one of ``failures``, e.g. an FMU's
    error) or interrupted (Ctrl-C; ``last_time()`` says where the results end)."""
    start = time.perf_counter()
    status, error = COMPLETE, ""
    try:
        execution.run()
    except StopRun as stop:
        status, error = stop.status, str(stop)
    except failures as exc:
        status, error = FAILED, str(exc)
    except KeyboardInterrupt:  # keep what was computed
        status, error = INTERRUPTED, f"interrupted by the user at t = {last_time():g}"
    return status, error, time.perf_counter() - start
