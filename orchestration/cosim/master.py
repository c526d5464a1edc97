"""The co-simulation master: instantiated FMU components, a system structure and an
algorithm. It initialises the components, steps them as the algorithm does, saves and
restores their states and frees them. No physics, and no configuration: it takes the
structure as it is (structure.py checked it).
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .algorithms import ALGORITHMS, Algorithm
from .errors import StructureError
from .fmu import FMUComponent
from .structure import SystemStructure


def make_algorithm(name: str, structure: SystemStructure, components: Mapping[str, FMUComponent]) -> Algorithm:
    """The algorithm called ``name`` (a key of :data:`ALGORITHMS`) for this system."""
    if name not in ALGORITHMS:
        raise StructureError(f"algorithm must be one of {', '.join(ALGORITHMS)}; got {name!r}")
    return ALGORITHMS[name](structure, components)


class Master:
    """Co-simulates ``components`` as ``structure`` joins them.

    Args:
        components: name -> instantiated component (the names of ``structure``).
        structure: the checked connections and orders.
        algorithm: a name of :data:`ALGORITHMS` ("gauss-seidel", "jacobi").
        initial_exchange: set connected inputs from the initial outputs before the first
            step (default). False leaves them at their start values until the first
            exchange after a step, as fmpy's SSP runner does.
    """

    def __init__(self, components: Mapping[str, FMUComponent], structure: SystemStructure,
                 algorithm: str = "gauss-seidel", initial_exchange: bool = True):
        self.components = dict(components)
        self.structure = structure
        self.order = structure.order
        self.algorithm = make_algorithm(algorithm, structure, self.components)
        self.initial_exchange = initial_exchange
        # one communication step from t to t + h, as the algorithm does it (bound once:
        # the loop calls it every step)
        self.step = self.algorithm.step

    def initialize(self, start_time: float, stop_time: float, values: Mapping[str, Mapping[str, Any]]) -> None:
        """Set up, set parameters and start values, and leave initialisation mode.

        Components whose outputs need no inputs leave initialisation first; the others
        follow in stepping order with their inputs set from the outputs already known.
        Finally every connected input is set from its source (unless initial_exchange
        is off, when inputs keep their start values).
        """
        links = self.algorithm.links
        for name, comp in self.components.items():
            comp.setup(start_time, stop_time)
            comp.enter_initialization()
            for var, value in values.get(name, {}).items():
                comp.set_value(var, value)
        for name in self.structure.initialization_order:
            if self.initial_exchange:
                links.transfer_into(name)
            self.components[name].exit_initialization()
        if self.initial_exchange:
            links.transfer_all()

    def get_state(self) -> dict[str, object]:
        """Every component's FMU state (for a rollback with :meth:`set_state`)."""
        return {name: comp.get_state() for name, comp in self.components.items()}

    def set_state(self, state: Mapping[str, object]) -> None:
        for name, comp in self.components.items():
            comp.set_state(state[name])

    def free_state(self, state: Mapping[str, object]) -> None:
        """Free a state of :meth:`get_state`: each holds a copy of every component's state."""
        for name, comp in self.components.items():
            comp.free_state(state[name])

    def free(self) -> None:
        for comp in self.components.values():
            comp.free()
