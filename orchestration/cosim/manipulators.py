"""Manipulators of a co-simulation (see execution.py): they change inputs.

:class:`EventSchedule` carries out a scenario's timed events: before the communication
step at which an event acts it sets the variable, and at its ``until`` it puts back the
value the variable had before the event. A loop of fixed steps asks it by step index
(``steps``, ``act``), an adaptive one by time (``times``, ``act_at``: events at their
asked times).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol


@dataclass(frozen=True)
class Action:
    """At communication step ``step`` (before it; ``time``, the time the event asked
    for, in an adaptive loop), set ``component.variable`` to ``value``, or back to what
    it was before the event (``value`` None, ``restore``)."""

    step: int
    component: str
    variable: str
    value: Any
    restore: bool = False
    time: float = 0.0


class Settable(Protocol):
    """What the schedule needs of a component: an FMUComponent, or any object that
    stands for one (a library model's inputs)."""

    def get_value(self, name: str) -> Any: ...

    def set_value(self, name: str, value: Any) -> None: ...


class EventSchedule:
    def __init__(self, actions: list[Action], components: Mapping[str, Settable]):
        self.components = components
        self._at: dict[int, list[Action]] = {}
        self._at_time: dict[float, list[Action]] = {}
        for action in actions:  # an action before the start acts before the first step
            self._at.setdefault(max(action.step, 0), []).append(action)
            self._at_time.setdefault(action.time, []).append(action)
        self._before: dict[tuple[str, str], Any] = {}

    def steps(self) -> list[int]:
        return sorted(self._at)

    def act(self, n: int) -> None:
        self._carry_out(self._at[n])

    def times(self) -> list[float]:
        return sorted(self._at_time)

    def act_at(self, time: float) -> None:
        """Carry out the actions asked for ``time`` (or before: every time not yet passed
        that is due)."""
        for asked in sorted(t for t in self._at_time if t <= time):
            self._carry_out(self._at_time.pop(asked))

    def _carry_out(self, actions: list[Action]) -> None:
        for a in actions:
            component = self.components[a.component]
            if a.restore:
                component.set_value(a.variable, self._before[(a.component, a.variable)])
            else:
                self._before.setdefault((a.component, a.variable), component.get_value(a.variable))
                component.set_value(a.variable, a.value)
