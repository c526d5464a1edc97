"""The system structure: which components there are, how they are connected, and in
which order they step and leave initialisation. No FMU is instantiated here: it is built
from the components' model descriptions (:class:`ModelVariables`, or anything with
``variables``, ``names``, ``expand`` and ``feedthrough``), checked once, and then
executed (master.py) as it is.

Connections copy Real outputs to Real inputs (arrays element by element). The default
stepping order is derived from the FMUs' ModelStructure: a component whose connected
output depends directly on its inputs steps before the component that consumes it.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from graphlib import CycleError, TopologicalSorter
from typing import Any

from .errors import ComponentError, StructureError


@dataclass(frozen=True)
class Connection:
    """source.output -> target.input (scalar variable names)."""

    source: str
    output: str
    target: str
    input: str

    def __str__(self) -> str:
        return f"{self.source}.{self.output} -> {self.target}.{self.input}"


def split_name(qualified: str, components: Mapping[str, Any]) -> tuple[str, str]:
    """'a.x[1]' -> ('a', 'x[1]'), checking that the component exists."""
    component, _, variable = qualified.partition(".")
    if component not in components or not variable:
        known = ", ".join(components)
        raise StructureError(f"unknown component in {qualified!r} (components: {known}); write component.variable")
    return component, variable


def connect(source: str, target: str, components: Mapping[str, Any]) -> list[Connection]:
    """Connections for 'a.y' -> 'b.u' (arrays element-wise)."""
    src, out = split_name(source, components)
    dst, inp = split_name(target, components)
    try:
        outs, ins = components[src].expand(out), components[dst].expand(inp)
    except ComponentError as exc:
        raise StructureError(f"connection {source} -> {target}: {exc}") from None
    if len(outs) != len(ins):
        raise StructureError(f"connection {source} -> {target}: {len(outs)} outputs but {len(ins)} inputs")
    return [Connection(src, o, dst, i) for o, i in zip(outs, ins, strict=True)]


def connect_by_name(a: str, b: str, components: Mapping[str, Any]) -> list[Connection]:
    """Every output of one component that is an input of the other, by equal name."""
    result = []
    for src, dst in ((a, b), (b, a)):
        inputs = set(components[dst].names("input"))
        result += [Connection(src, name, dst, name) for name in components[src].names("output") if name in inputs]
    if not result:
        raise StructureError(f"{a} and {b} share no variable name between an output and an input")
    return result


def stepping_order(components: Mapping[str, Any], connections: Sequence[Connection]) -> list[str]:
    """A component whose connected output depends directly on its inputs steps before
    the components it feeds; an algebraic loop is an error. ``components``: name ->
    anything with a ``feedthrough`` map (ModelVariables, FMUComponent)."""
    graph = TopologicalSorter({name: set() for name in components})
    for c in connections:
        deps = components[c.source].feedthrough.get(c.output)
        if deps is None or deps:  # unknown or non-empty: direct feedthrough
            graph.add(c.target, c.source)
    try:
        return list(graph.static_order())
    except CycleError as exc:
        raise StructureError(f"algebraic loop through components {exc.args[1]}; give an explicit order") from None


def initialization_order(components: Mapping[str, Any], order: Sequence[str]) -> list[str]:
    """Components whose outputs need no inputs leave initialisation first, the others
    follow in stepping order."""
    def feeds_through(name: str) -> bool:
        return not all(deps == set() for deps in components[name].feedthrough.values())
    return sorted(order, key=feeds_through)


def check_order(order: Sequence[str], components: Mapping[str, Any]) -> list[str]:
    """``order`` if it names every component exactly once, else StructureError."""
    if sorted(order) != sorted(components):
        raise StructureError(f"order {list(order)} must name every component exactly once: {', '.join(components)}")
    return list(order)


def check_connections(connections: Sequence[Connection], components: Mapping[str, Any]) -> None:
    """Each connection joins an existing Real output to an existing Real input, and no
    input is driven twice; StructureError names the first that does not."""
    driven: dict[tuple[str, str], Connection] = {}
    for c in connections:
        for comp, name, causality in ((c.source, c.output, "output"), (c.target, c.input, "input")):
            if comp not in components:
                raise StructureError(f"connection {c}: unknown component {comp!r}")
            var = components[comp].variables.get(name)
            if var is None:
                raise StructureError(f"connection {c}: {comp} has no variable {name!r}")
            if var.causality != causality:
                raise StructureError(f"connection {c}: {comp}.{name} is not an {causality} (it is {var.causality})")
            if var.type != "Real":
                raise StructureError(
                    f"connection {c}: only Real variables can be connected ({comp}.{name} is {var.type})"
                )
        key = (c.target, c.input)
        if key in driven:
            raise StructureError(f"{c.target}.{c.input} is driven twice: by {driven[key]} and by {c}")
        driven[key] = c


class SystemStructure:
    """Components joined by connections, checked, with their stepping order.

    Args:
        components: name -> the component's variables (see the module docstring).
        connections: scalar connections (see :func:`connect`, :func:`connect_by_name`).
        order: the stepping order (default: derived, see the module docstring).

    Attributes:
        names: the components' names, as given.
        connections: the checked connections.
        order: the stepping order; ``initialization_order`` the order of leaving
            initialisation mode.
    """

    def __init__(self, components: Mapping[str, Any], connections: Sequence[Connection],
                 order: Sequence[str] | None = None):
        check_connections(connections, components)
        self.names = list(components)
        self.connections = list(connections)
        self.order = check_order(order, components) if order is not None else stepping_order(components, connections)
        self.initialization_order = initialization_order(components, self.order)

    def connected_inputs(self) -> set[tuple[str, str]]:
        return {(c.target, c.input) for c in self.connections}

    def between(self, source: str, target: str) -> list[Connection]:
        """The connections from ``source`` to ``target``, in the order given."""
        return [c for c in self.connections if c.source == source and c.target == target]
