"""A communication step's FMI calls made in C, in one call from Python.

An algorithm (algorithms.py) steps its components through Python: per step, the sets of
the connected inputs, the doSteps and the gets of the outputs, each a call through
ctypes with its argument conversion and GIL hand-over, and the Python around it (eight
calls a step in case1). When every component is an FMU instance of this master whose calls are plain C
calls (FMUComponent; FMU3Component whose channels hold whole variables), the algorithm
instead makes a :class:`CompiledStep`: the same calls, in the same order, as one list
that the extension call_list.c runs: one call from Python and one release of the GIL
instead of one of each per FMI call (benchmarks/instructions.py counts the difference).
Anything else (tests/helpers/mock_slave.py's components, an
FMI 3.0 channel that gathers elements of arrays) steps through Python, as everything does
when the extension is not built.

An entry of a list is (kind, function address, instance address, ...): see call_list.c.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence

try:
    from .call_list import DO_STEP2, DO_STEP3, GATHER, VALUES2, VALUES3, CallList
except ImportError:  # a source tree on sys.path without the built extension
    CallList = None  # type: ignore[assignment,misc]  # no extension: the steps go through Python

__all__ = ["CallList", "CompiledStep", "DO_STEP2", "DO_STEP3", "GATHER", "VALUES2", "VALUES3"]


class CompiledStep:
    """One communication step's calls, made in C: ``step(t, h)``.

    Args:
        calls: (entry, component, what) in order; ``what`` names the FMI call in an error
            ("doStep", "setReal", "getReal", ...), the component is the one it is made on
            (None for a copy between buffers).
        components: every component the calls step.
        read_before: the components whose outputs the calls use before stepping them
            (a Gauss-Seidel step's sources stepped later): read first, if stale.
        owners: what keeps the calls' buffers alive (links' gathered indices).
    """

    def __init__(self, calls: Sequence[tuple], components: Iterable, read_before: Iterable = (),
                 owners: object = None):
        self._calls = CallList([entry for entry, _, _ in calls], owners)
        self._where = [(component, what) for _, component, what in calls]
        self._after = [(component, current_after(calls, component)) for component in components]
        self._before = list(read_before)

    def step(self, t: float, h: float) -> None:
        for component in self._before:
            component.output_values()  # no FMI call when current
        failed = self._calls.run(t, h)
        if failed is None:
            for component, current in self._after:
                component.after_calls(current)
            return
        index, status = failed
        for component, _ in self._after:
            component.after_calls(frozenset())  # some were stepped: no output is known current
        component, what = self._where[index]
        component.raise_status(f"doStep at t = {t:g}" if what == "doStep" else what, status)


def component_calls(component) -> tuple[tuple, list[tuple]] | None:
    """(doStep, the gets of its outputs) of ``component`` as a call list's entries (with
    the component and the call's name), or None if it cannot take part."""
    if CallList is None or not hasattr(component, "step_call"):
        return None
    outputs = component.output_calls()
    if outputs is None:
        return None
    return (component.step_call(), component, "doStep"), [(entry, component, what) for entry, what in outputs]


def current_after(calls: Sequence[tuple], component) -> frozenset[str]:
    """The gets of ``component`` (by name) whose buffers are current after the calls:
    made after its last doStep and set (a set may change outputs that depend on inputs
    directly, as the exchange after a Jacobi step's reads does)."""
    current: set[str] = set()
    for _, owner, what in calls:
        if owner is component:
            if what.startswith("get"):
                current.add(what)
            else:
                current.clear()
    return frozenset(current)


def gauss_seidel_step(plan: Sequence[tuple]) -> CompiledStep | None:
    """A Gauss-Seidel step (algorithms.GaussSeidel's ``plan``: each component in stepping
    order with the links into it) as a CompiledStep: per component, the sets of its
    inputs, its doStep and the gets of its outputs. None if a part cannot be a call."""
    if CallList is None:
        return None
    calls, stepped, read_before = [], [], []
    for component, links_into in plan:
        for link in links_into:
            entries = link.calls()
            if entries is None:
                return None
            if link.source not in stepped and link.source not in read_before:
                read_before.append(link.source)  # its outputs of the last step
            calls += entries
        own = component_calls(component)
        if own is None:
            return None
        calls += [own[0], *own[1]]
        stepped.append(component)
    return CompiledStep(calls, stepped, read_before, owners=plan)


def jacobi_step(stepping: Sequence, links: Sequence) -> CompiledStep | None:
    """A Jacobi step (algorithms.Jacobi's) as a CompiledStep: every doStep, every get of
    outputs, then every link's set. None if a part cannot be a call."""
    if CallList is None:
        return None
    own = [component_calls(component) for component in stepping]
    entries = [link.calls() for link in links]
    if any(calls is None for calls in own) or any(entry is None for entry in entries):
        return None
    known = [calls for calls in own if calls is not None]  # all of them; said again for the type checker
    calls = [step for step, _ in known] + [get for _, gets in known for get in gets]
    calls += [entry for link_entries in entries if link_entries is not None for entry in link_entries]
    return CompiledStep(calls, stepping, owners=(list(stepping), list(links)))
