"""Co-simulation algorithms: how the components step and when they exchange values.

An algorithm is made from the system structure and the instantiated components; it owns
the links it transfers and steps every component from t to t + h in ``step(t, h)``: the
same calls in C where every component allows it (call_lists.py), else through Python. A
new algorithm is a new class in :data:`ALGORITHMS`, not a branch in the master.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol

from .call_lists import gauss_seidel_step, jacobi_step
from .fmu import FMUComponent
from .links import Links
from .structure import SystemStructure


class Algorithm(Protocol):
    name: str
    links: Links

    def step(self, t: float, h: float) -> None:
        """One communication step of every component from t to t + h."""


class GaussSeidel:
    """Components step one after another in the structure's order; each first takes its
    inputs from the newest outputs of its sources. A component whose outputs depend
    directly on its inputs, stepped before the one it feeds, so sees that one's outputs
    of t_n in its step from t_n."""

    name = "gauss-seidel"

    def __init__(self, structure: SystemStructure, components: Mapping[str, FMUComponent]):
        self.links = Links(structure, components)
        # each component in stepping order with the links into it
        self.plan = [(components[name], self.links.into[name]) for name in structure.order]
        self.compiled = gauss_seidel_step(self.plan)
        if self.compiled is not None:  # the same calls in C (call_lists.py)
            self.step = self.compiled.step  # type: ignore[method-assign]  # the same step, in C

    def step(self, t: float, h: float) -> None:
        """The step through Python (where no CompiledStep can be made)."""
        for component, links_into in self.plan:
            for link in links_into:
                link.transfer()
            component.do_step(t, h)


class Jacobi:
    """Every component steps from the outputs at t_n (exchanged after the last step),
    then all connections are exchanged: a one-step delay on every connection with
    direct feedthrough."""

    name = "jacobi"

    def __init__(self, structure: SystemStructure, components: Mapping[str, FMUComponent]):
        self.links = Links(structure, components)
        self.stepping = [components[name] for name in structure.order]
        self.compiled = jacobi_step(self.stepping, self.links.all)
        if self.compiled is not None:  # the same calls in C (call_lists.py)
            self.step = self.compiled.step  # type: ignore[method-assign]  # the same step, in C

    def step(self, t: float, h: float) -> None:
        """The step through Python (where no CompiledStep can be made)."""
        for component in self.stepping:
            component.do_step(t, h)
        self.links.transfer_all()


ALGORITHMS: dict[str, type] = {algorithm.name: algorithm for algorithm in (GaussSeidel, Jacobi)}
"""The algorithms by the name a scenario's ``algorithm`` gives."""
