"""The co-simulation master: FMI components, connections and time. No physics.

How the components step is the algorithm's (orchestration/algorithms.py: Gauss-Seidel,
Jacobi); the master keeps the stepping order and does the exchanges. The default order
is derived from the FMUs' ModelStructure: a component whose connected output depends
directly on its inputs steps before the component that consumes it.

Connections copy Real outputs to Real inputs (arrays element by element).
"""
from __future__ import annotations

from dataclasses import dataclass
from graphlib import CycleError, TopologicalSorter

from .algorithms import ALGORITHMS, Algorithm
from .components import ComponentError, FMUComponent


class MasterError(ValueError):
    """A configuration the master cannot run (bad connection, algebraic loop, ...)."""


@dataclass(frozen=True)
class Connection:
    """source.output -> target.input (scalar variable names)."""

    source: str
    output: str
    target: str
    input: str

    def __str__(self) -> str:
        return f"{self.source}.{self.output} -> {self.target}.{self.input}"


def split_name(qualified: str, components: dict[str, FMUComponent]) -> tuple[str, str]:
    """'plant.eta[1]' -> ('plant', 'eta[1]'), checking that the component exists."""
    component, _, variable = qualified.partition(".")
    if component not in components or not variable:
        known = ", ".join(components)
        raise MasterError(f"unknown component in {qualified!r} (components: {known}); write component.variable")
    return component, variable


def connect(source: str, target: str, components: dict[str, FMUComponent]) -> list[Connection]:
    """Connections for 'plant.pressure' -> 'controller.pressure' (arrays element-wise)."""
    src, out = split_name(source, components)
    dst, inp = split_name(target, components)
    try:
        outs, ins = components[src].expand(out), components[dst].expand(inp)
    except ComponentError as exc:
        raise MasterError(f"connection {source} -> {target}: {exc}") from None
    if len(outs) != len(ins):
        raise MasterError(f"connection {source} -> {target}: {len(outs)} outputs but {len(ins)} inputs")
    return [Connection(src, o, dst, i) for o, i in zip(outs, ins)]


def connect_by_name(a: str, b: str, components: dict[str, FMUComponent]) -> list[Connection]:
    """Every output of one component that is an input of the other, by equal name."""
    result = []
    for src, dst in ((a, b), (b, a)):
        inputs = set(components[dst].names("input"))
        result += [Connection(src, name, dst, name) for name in components[src].names("output") if name in inputs]
    if not result:
        raise MasterError(f"{a} and {b} share no variable name between an output and an input")
    return result


def stepping_order(components: dict, connections: list[Connection]) -> list[str]:
    """A component whose connected output depends directly on its inputs steps before
    the components it feeds; an algebraic loop is an error. ``components``: name ->
    anything with a ``feedthrough`` map (FMUComponent, ModelVariables)."""
    graph = TopologicalSorter({name: set() for name in components})
    for c in connections:
        deps = components[c.source].feedthrough.get(c.output)
        if deps is None or deps:  # unknown or non-empty: direct feedthrough
            graph.add(c.target, c.source)
    try:
        return list(graph.static_order())
    except CycleError as exc:
        raise MasterError(f"algebraic loop through components {exc.args[1]}; give an explicit order") from None


def initialization_order(components: dict, order: list[str]) -> list[str]:
    """Components whose outputs need no inputs leave initialisation first, the others
    follow in stepping order."""
    def feeds_through(name: str) -> bool:
        return not all(deps == set() for deps in components[name].feedthrough.values())
    return sorted(order, key=feeds_through)


class Link:
    """The connections from one source to one target: the source's outputs ``outputs``
    to the target's inputs behind ``destination`` (a Real channel).

    ``values`` is what a setReal of the destination takes: a pointer into the source's
    output buffer when the outputs lie there contiguously in order, else the channel's
    own values, filled by :meth:`gather`."""

    def __init__(self, source: FMUComponent, outputs: list[str], destination):
        self.source, self.destination = source, destination
        self.indices = source.output_indices(outputs)
        self.pointer = source.output_pointer(outputs)
        self.values = self.pointer if self.pointer is not None else destination.values

    def gather(self) -> None:
        """Bring the source's outputs up to date (and into the channel, if not contiguous)."""
        outputs = self.source.output_values()
        if self.pointer is None:
            outputs.take(self.indices, out=self.destination.array)

    def transfer(self) -> None:
        """Set the target's inputs from the source's current outputs."""
        self.gather()
        self.destination.write(self.values)


class Master:
    """Co-simulates ``components`` joined by ``connections``.

    Args:
        components: name -> instantiated component.
        connections: scalar connections (see :func:`connect`, :func:`connect_by_name`).
        algorithm: a name of :data:`ALGORITHMS` ("gauss-seidel", "jacobi") or an algorithm object.
        order: the Gauss-Seidel stepping order (default: derived, see module docstring).
        initial_exchange: set connected inputs from the initial outputs before the first
            step (default). False leaves them at their start values until the first
            exchange after a step, as fmpy's SSP runner does.
    """

    def __init__(self, components: dict[str, FMUComponent], connections: list[Connection],
                 algorithm: str | Algorithm = "gauss-seidel", order: list[str] | None = None,
                 initial_exchange: bool = True):
        if isinstance(algorithm, str):
            if algorithm not in ALGORITHMS:
                raise MasterError(f"algorithm must be one of {', '.join(ALGORITHMS)}; got {algorithm!r}")
            algorithm = ALGORITHMS[algorithm]()
        self.components = components
        self.connections = list(connections)
        self.algorithm = algorithm
        self.initial_exchange = initial_exchange
        self._check_connections()
        self.order = self._check_order(order) if order is not None else self.derived_order()
        self.stepping = [components[name] for name in self.order]
        # connections grouped per (source, target) pair: the source's outputs come from
        # its output_values() (one getReal per change, shared with the recorder) and go
        # to the target in one setReal, straight from the source's buffer where they lie
        # there in order (the usual case), else gathered into the target's channel
        self._links_into: dict[str, list[Link]] = {name: [] for name in components}
        for src in components:
            for dst in components:
                conns = [c for c in self.connections if c.source == src and c.target == dst]
                if conns:
                    self._links_into[dst].append(Link(components[src], [c.output for c in conns],
                                                      components[dst].channel([c.input for c in conns])))
        self._links = [link for name in components for link in self._links_into[name]]
        # Gauss-Seidel's plan: each component in stepping order with the links into it
        self.stepping_plan = [(component, self._links_into[component.name]) for component in self.stepping]

    def _check_connections(self) -> None:
        driven = {}
        for c in self.connections:
            for comp, name, causality in ((c.source, c.output, "output"), (c.target, c.input, "input")):
                if comp not in self.components:
                    raise MasterError(f"connection {c}: unknown component {comp!r}")
                var = self.components[comp].variables.get(name)
                if var is None:
                    raise MasterError(f"connection {c}: {comp} has no variable {name!r}")
                if var.causality != causality:
                    raise MasterError(f"connection {c}: {comp}.{name} is not an {causality} (it is {var.causality})")
                if var.type != "Real":
                    raise MasterError(f"connection {c}: only Real variables can be connected ({comp}.{name} is {var.type})")
            key = (c.target, c.input)
            if key in driven:
                raise MasterError(f"{c.target}.{c.input} is driven twice: by {driven[key]} and by {c}")
            driven[key] = c

    def _check_order(self, order: list[str]) -> list[str]:
        if sorted(order) != sorted(self.components):
            raise MasterError(f"order {order} must name every component exactly once: {', '.join(self.components)}")
        return list(order)

    def derived_order(self) -> list[str]:
        return stepping_order(self.components, self.connections)

    def connected_inputs(self) -> set[tuple[str, str]]:
        return {(c.target, c.input) for c in self.connections}

    def transfer_into(self, target: str) -> None:
        """Set the connected inputs of ``target`` from its sources' current outputs."""
        for link in self._links_into[target]:
            link.transfer()

    def transfer(self) -> None:
        """Every connected input from the current outputs: all read before any is set,
        so no output read reflects an input set in the same exchange."""
        for link in self._links:
            link.gather()
        # a source's buffer is only refilled by its next output_values(), after this
        for link in self._links:
            link.destination.write(link.values)

    def initialize(self, start_time: float, stop_time: float, values: dict[str, dict[str, object]]) -> None:
        """Set up, set parameters and start values, and leave initialisation mode.

        Components whose outputs need no inputs leave initialisation first; the others
        follow in stepping order with their inputs set from the outputs already known.
        Finally every connected input is set from its source (unless initial_exchange
        is off, when inputs keep their start values).
        """
        for name, comp in self.components.items():
            comp.setup(start_time, stop_time)
            comp.enter_initialization()
            for var, value in values.get(name, {}).items():
                comp.set_value(var, value)
        for name in initialization_order(self.components, self.order):
            if self.initial_exchange:
                self.transfer_into(name)
            self.components[name].exit_initialization()
        if self.initial_exchange:
            self.transfer()

    def step(self, t: float, h: float) -> None:
        """One communication step from t to t + h, as the algorithm does it."""
        self.algorithm.step(self, t, h)

    def get_state(self) -> dict[str, object]:
        """Every component's FMU state (for a rollback with :meth:`set_state`)."""
        return {name: comp.get_state() for name, comp in self.components.items()}

    def set_state(self, state: dict[str, object]) -> None:
        for name, comp in self.components.items():
            comp.set_state(state[name])

    def free(self) -> None:
        for comp in self.components.values():
            comp.free()
