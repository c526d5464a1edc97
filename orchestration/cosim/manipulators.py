"""Manipulators of a co-simulation (see execution.py): they change inputs.

:class:`EventSchedule` carries out a scenario's timed events: before the communication
step at which an event acts it sets the variable, and at its ``until`` it puts back the
value the variable had before the event.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol


@dataclass(frozen=True)
class Action:
    """At communication step ``step`` (before it), set ``component.variable`` to
    ``value``, or back to what it was before the event (``value`` None, ``restore``)."""

    step: int
    component: str
    variable: str
    value: Any
    restore: bool = False


class Settable(Protocol):
    """What the schedule needs of a component: an FMUComponent, or any object that
    stands for one (a library model's inputs)."""

    def get_value(self, name: str) -> Any: ...

    def set_value(self, name: str, value: Any) -> None: ...


class EventSchedule:
    def __init__(self, actions: list[Action], components: Mapping[str, Settable]):
        self.components = components
        self._at: dict[int, list[Action]] = {}
        for action in actions:  # an action before the start acts before the first step
            self._at.setdefault(max(action.step, 0), []).append(action)
        self._before: dict[tuple[str, str], Any] = {}

    def steps(self) -> list[int]:
        return sorted(self._at)

    def act(self, n: int) -> None:
        for a in self._at[n]:
            component = self.components[a.component]
            if a.restore:
                component.set_value(a.variable, self._before[(a.component, a.variable)])
            else:
                self._before.setdefault((a.component, a.variable), component.get_value(a.variable))
                component.set_value(a.variable, a.value)
