"""The block of memory a slave shares with the FMU's binary (``fmu_core.c``): its
layout, defined here once, and the slave's side of it.

Layout: ``block[STATUS]`` is the status of the slave's last call (the binary returns
fmi2Error / fmi3Error where the slave wrote it); the ports follow from
``block[FIRST_PORT]`` on, one double per value (an FMI 3.0 array port holds its size),
in value-reference order: Real inputs and outputs, Integer and Boolean outputs. The
binary's variable table (binary.py) is generated from :func:`port_positions`, so the C
side indexes the block as the slave does.

Input arrays are views into the block, and outputs are published into it after every
change (or written there by the model: ``in_place`` arrays), so that after
initialisation the binary answers their get/set calls without entering Python.
"""
from __future__ import annotations

import ctypes
import math
import os
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from .declarations import Declarations
from .guard import SlaveError
from .names import element_name

STATUS = 0
"""The block's element holding the slave's status."""
FIRST_PORT = 1
"""The block's element holding the first port."""


def port_positions(variables: Iterable[tuple[int, str, str, int]]) -> dict[int, int]:
    """Value reference -> position of its first value in the block, for every port.

    ``variables``: (value reference, kind "real"/"integer"/"boolean"/"string",
    causality, number of values). Ports are Real inputs and outputs and Integer/Boolean
    outputs, in value-reference order, each taking as many slots as it has values. The
    FMU's binary (from the model description, at build time) and the slave (from its
    declared variables) both call this: one rule, one layout."""
    ports = sorted((vr, size) for vr, kind, causality, size in variables
                   if (kind == "real" and causality in ("input", "output"))
                   or (kind in ("integer", "boolean") and causality == "output"))
    positions, slot = {}, FIRST_PORT
    for vr, size in ports:
        positions[vr] = slot
        slot += size
    return positions


def block_size(n_slots: int) -> int:
    return FIRST_PORT + n_slots


def binary_memory(binary: Path | None, n_slots: int, step: Callable, refuse: Callable,
                  setup: Callable) -> np.ndarray | None:
    """The block of the FMU binary instance creating this slave, or None (no such binary
    in this process: the library's own binary, a build, a test). The binary also gets
    the slave's ``step`` and ``refuse`` functions, which it then calls for doStep, and
    (the FMI 3.0 binary, which passes the start time on itself) ``setup``; the caller
    keeps them alive (the binary's references are borrowed)."""
    functions = None if binary is None else binary_functions(binary)
    if functions is None:
        return None
    get_block, take_step_function, take_setup_function = functions
    pointer = get_block(n_slots)
    if not pointer:
        return None
    take_step_function(step, refuse)
    take_setup_function(setup)
    return np.ctypeslib.as_array(pointer, shape=(block_size(n_slots),))


_GET_BLOCK = ctypes.CFUNCTYPE(ctypes.POINTER(ctypes.c_double), ctypes.c_size_t)
_TAKE_STEP = ctypes.CFUNCTYPE(None, ctypes.py_object, ctypes.py_object)
_TAKE_SETUP = ctypes.CFUNCTYPE(None, ctypes.py_object)


def binary_functions(binary: Path) -> tuple[Callable, Callable, Callable] | None:
    """The binary's fmi_adapter_block, fmi_adapter_step_function and
    fmi_adapter_setup_function, or None if it has none. A binary whose slave runs in a
    standalone runtime's namespace of its own (fmu_runtime.c) registered their addresses
    in this interpreter's sys, since loading it by its path here would load a copy;
    otherwise the binary is the one loaded in this process by that path."""
    registered = getattr(sys, "_rijke_cosim_binaries", {}).get(os.path.realpath(binary))
    if registered is not None:
        block, step, setup = registered
        return _GET_BLOCK(block), _TAKE_STEP(step), _TAKE_SETUP(setup)
    try:
        library = ctypes.CDLL(str(binary))
        return (_GET_BLOCK(("fmi_adapter_block", library)), _TAKE_STEP(("fmi_adapter_step_function", library)),
                _TAKE_SETUP(("fmi_adapter_setup_function", library)))
    except (OSError, AttributeError):
        return None


class PortBlock:
    """The slave's side of the block: where its ports lie, what it publishes there,
    which inputs it pulls from there, and the finite check of its Real ports.

    Made once the model has declared its variables: it fills the block with their
    values, makes input arrays (and ``in_place`` output arrays) views into it, and has
    scalar inputs read and written there. ``values`` is the block (``memory`` if given,
    the binary's; else a private array)."""

    def __init__(self, slave: Any, declared: Declarations, memory: np.ndarray | None):
        variables = slave.vars
        positions = self.positions = port_positions(slave._port_layout())
        n_slots = sum(declared.sizes[vr] for vr in positions)
        self.values = memory if memory is not None else np.zeros(block_size(n_slots))
        for vr, position in positions.items():
            value = variables[vr].getter()
            self.values[position:position + declared.sizes[vr]] = value if isinstance(value, list) else float(value)
        self._declared = declared
        self.published: list[tuple[slice | int, str]] = []  # (where, attribute) copied in by publish()
        self.scalar_inputs: list[tuple[int, str]] = []  # (position, name) pulled by pull_scalar_inputs()
        self._attach_arrays(slave)
        scalar_ports = self._attach_scalars(variables)
        self._finite_ports = {causality: self._real_ports(causality, scalar_ports[causality])
                              for causality in ("input", "output")}
        self._finite_runs = {causality: [slice(a, b) for a, b in _merged_runs([(a, b) for _, a, b, _ in ports])]
                             for causality, ports in self._finite_ports.items()}

    def _attach_arrays(self, slave: Any) -> None:
        for name, (attribute, vrs, causality, size) in self._declared.arrays.items():
            if vrs and vrs[0] in self.positions:
                start = self.positions[vrs[0]]
                if causality == "input" or name in self._declared.in_place:  # the model reads / writes them here
                    setattr(slave, attribute, self.values[start:start + size])
                else:
                    self.published.append((slice(start, start + size), attribute))

    def _attach_scalars(self, variables: dict) -> dict[str, list[tuple[int, str]]]:
        in_arrays = {vr for port in self._declared.arrays.values() for vr in port.vrs}
        ports: dict[str, list[tuple[int, str]]] = {"input": [], "output": []}
        for vr, position in self.positions.items():
            var = variables[vr]
            if vr in in_arrays:
                continue
            causality = var.causality.name
            ports[causality].append((position, var.name))
            if causality == "output":
                self.published.append((position, var.name))
            if causality == "input":  # served from the block, read in advance
                self.scalar_inputs.append((position, var.name))
                var.getter = lambda s=position: float(self.values[s])
                var.setter = lambda value, s=position: self.values.__setitem__(s, value)
        return ports

    def _real_ports(self, causality: str, scalars: list[tuple[int, str]]) -> list[tuple[str, int, int, bool]]:
        """(name, start, stop, is_array) of the Real ports of a causality, by position."""
        arrays = [
            (n, self.positions[vrs[0]], self.positions[vrs[0]] + size, True)
            for n, (_, vrs, c, size) in self._declared.arrays.items()
            if c == causality and vrs[0] in self.positions
        ]
        reals = [(n, position, position + 1, False) for position, n in scalars if n in self._declared.units]
        return sorted(arrays + reals, key=lambda port: port[1])

    def publish(self, slave: Any) -> None:
        """Copy the outputs into the block (after every change of the model's state)."""
        block = self.values
        for where, attribute in self.published:
            block[where] = getattr(slave, attribute)

    def pull_scalar_inputs(self, slave: Any) -> None:
        for position, name in self.scalar_inputs:
            setattr(slave, name, float(self.values[position]))

    def view(self, names: tuple[str, ...]) -> np.ndarray:
        """One writable view of the block over the array ports ``names``, which must lie
        there one after another in this order (value-reference order)."""
        start = stop = None
        for previous, name in zip((None,) + names, names, strict=False):
            _, vrs, causality, size = self._declared.arrays.get(name, (None, [], None, 0))
            if not (causality == "input" or name in self._declared.in_place):
                raise ValueError(f"port_view: {name} is neither an input array nor an output array declared in_place")
            first = self.positions[vrs[0]]
            if stop is not None and first != stop:
                raise ValueError(f"port_view: {name} does not follow {previous} in the block")
            start = first if start is None else start
            stop = first + size
        return self.values[start:stop]

    def check_finite(self, causality: str, suffix: Callable[[], str]) -> None:
        """Raise SlaveError naming the first non-finite Real port of this causality, as
        the block holds it (outputs: after :meth:`publish`); ``suffix()`` ends the
        message (built only for a failure, not every step)."""
        block = self.values
        # One sum per run of the block first (a few values: Python floats beat numpy
        # here); a non-finite sum, or an overflow of it, sends us to the loop that names it.
        for run in self._finite_runs[causality]:
            if not math.isfinite(sum(block[run].tolist())):
                break
        else:
            return
        for name, start, stop, is_array in self._finite_ports[causality]:
            for i, value in enumerate(block[start:stop].tolist()):
                if not math.isfinite(value):
                    label = element_name(name, i + 1) if is_array else name
                    raise SlaveError(f"{causality} {label} = {value!r} {suffix()}")


def _merged_runs(runs: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Adjacent [start, stop) runs joined: [(1, 5), (5, 9), (12, 13)] -> [(1, 9), (12, 13)]."""
    merged: list[tuple[int, int]] = []
    for start, stop in sorted(runs):
        if merged and merged[-1][1] == start:
            merged[-1] = (merged[-1][0], stop)
        else:
            merged.append((start, stop))
    return merged
