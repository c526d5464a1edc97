"""One FMI 3.0 co-simulation FMU instance, through fmpy's FMU3Slave: the version's side
of :class:`~.base.FMUComponent` (same names, channels, life cycle and errors as the FMI 2.0
one). FMI only: no physics.

FMI 3.0 gets and sets whole variables, where the master (variables.py) knows an array
``x`` by its elements ``x[i]``: a channel reads and writes the whole arrays its elements
belong to, and a set of some elements of an array writes the array with the others as
the master last set them (it is their only writer: inputs and parameters).
"""
from __future__ import annotations

import ctypes
import functools
from collections.abc import Callable
from typing import Any

import numpy as np
from fmpy.fmi3 import FMU3Slave, fmi3Boolean, fmi3Float64, fmi3Int32, fmi3ValueReference

from .. import call_lists
from ..errors import ComponentError
from ..variables import Variable, extracted
from .base import FMUComponent, cannot_set, channel_runs, function_address, unchecked

_C_TYPES = {"Real": fmi3Float64, "Integer": fmi3Int32, "Boolean": fmi3Boolean}
_FUNCTIONS = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
_ACCESSORS = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Int64", "Boolean": "Boolean"}
"""fmpy's get/set method of each of the master's variable types (the rest: String)."""


class _WholeVariables:
    """The FMI variables behind some element names of one type: their value references,
    a buffer for all their values, and where each element lies in it."""

    def __init__(self, variables: list[Variable], kind: str, dll, handle: ctypes.c_void_p):
        offsets: dict[int, int] = {}
        sizes: list[int] = []
        for v in variables:
            if v.value_reference not in offsets:
                offsets[v.value_reference] = sum(sizes)
                sizes.append(v.size)
        self.vrs = list(offsets)
        self.size = sum(sizes)
        self.positions = np.array([offsets[v.value_reference] + max(v.element, 0) for v in variables], dtype=int)
        self.whole = self.positions.tolist() == list(range(self.size))  # the elements are the variables, in order
        self.buffer = (_C_TYPES[kind] * self.size)()
        self.view = np.ctypeslib.as_array(self.buffer)
        references = (fmi3ValueReference * len(self.vrs))(*self.vrs)
        arguments = (handle, references, ctypes.c_size_t(len(self.vrs)))
        n_values = ctypes.c_size_t(self.size)
        get = getattr(dll, f"fmi3Get{_FUNCTIONS[kind]}")
        self.get = functools.partial(unchecked(get), *arguments, self.buffer, n_values)
        # the same calls as a call list's entries (call_lists.py), from any address
        entry = (handle.value, ctypes.addressof(references), len(self.vrs))
        self.get_call = (call_lists.VALUES3, function_address(get), *entry, ctypes.addressof(self.buffer), self.size)
        if kind == "Real":
            raw_set = unchecked(dll.fmi3SetFloat64)
            self.set_from = lambda values: raw_set(*arguments, values, n_values)  # noqa: E731
            self.set_call = lambda address: (call_lists.VALUES3, function_address(dll.fmi3SetFloat64), *entry,
                                             address, self.size)


class Channel3:
    """A :class:`~.base.Channel` of an FMI 3.0 instance: Reals, or Integers and Booleans
    (Int32 and Boolean, read into one int buffer).

    A channel whose elements are whole variables, in order (the usual case: every output,
    an array port connected element by element) reads into and writes from ``values``
    directly; otherwise the values are gathered from, or scattered into, the variables'
    own buffer, and a set writes the other elements as ``mirror`` holds them."""

    gets: list[tuple[str, Callable[[], int]]]
    values: Any
    array: np.ndarray

    def __init__(self, variables: list[Variable], dll, handle: ctypes.c_void_p, mirror: Callable):
        self.kind, runs = channel_runs(variables)
        self.names = [v.name for run in runs.values() for v in run]
        groups = [(kind, _WholeVariables(run, kind, dll, handle)) for kind, run in runs.items() if run]
        self.takes_pointer = self.kind == "Real" and len(groups) == 1 and groups[0][1].whole
        self._whole = groups[0][1] if self.takes_pointer else None
        if self.takes_pointer:
            group = groups[0][1]
            self.values, self.array = group.buffer, group.view
            self.gets = [("Real", group.get)]
            self.set: Callable[[Any], int] = group.set_from
            return
        c_type = fmi3Float64 if self.kind == "Real" else ctypes.c_int
        self.values = (c_type * len(self.names))()
        self.array = np.ctypeslib.as_array(self.values)
        self.gets = []
        start = 0
        for kind, group in groups:
            self.gets.append((kind, functools.partial(self._gather, group, slice(start, start + len(group.positions)))))
            start += len(group.positions)
        real = self.kind == "Real"
        self.set = functools.partial(self._scatter, groups[0][1], mirror, variables) if real else cannot_set

    def get_calls(self) -> list[tuple[tuple, str]] | None:
        """The get that fills ``values`` as a call list's entry (call_lists.py); None
        unless the channel's elements are whole variables, in order (else the values are
        gathered in Python)."""
        return None if self._whole is None else [(self._whole.get_call, "getReal")]

    def set_call(self, address: int) -> tuple | None:
        """The set from the doubles at ``address`` as a call list's entry (None: see
        :meth:`get_calls`)."""
        return None if self._whole is None else self._whole.set_call(address)

    def _gather(self, group: _WholeVariables, where: slice) -> int:
        status = group.get()
        self.array[where] = group.view[group.positions]
        return status

    def _scatter(self, group: _WholeVariables, mirror: Callable, variables: list[Variable], values) -> int:
        """Set the variables with these elements from ``values`` (a ctypes array of the
        channel's size) and the rest from the component's mirror."""
        offset = 0
        for vr in group.vrs:
            current = mirror(vr)
            group.view[offset:offset + current.size] = current
            offset += current.size
        group.view[group.positions] = np.ctypeslib.as_array(values)[: len(group.positions)]
        status = group.set_from(group.buffer)
        offset = 0
        for vr in group.vrs:  # what was set is what the master last set
            current = mirror(vr)
            current[:] = group.view[offset:offset + current.size]
            offset += current.size
        return status


class FMU3Component(FMUComponent):
    """An instantiated FMI 3.0 co-simulation FMU, addressed by element names (see the
    module docstring and :class:`~.base.FMUComponent`)."""

    STATE_CALLS = {"get": "getFMUState", "set": "setFMUState", "free": "freeFMUState",
                   "serialize": "serializeFMUState", "deserialize": "deserializeFMUState"}

    def _instantiate(self) -> None:
        md = self.model_description
        self._mirrors: dict[int, np.ndarray] = {}
        self._start_time: float = 0.0
        self._stop_time: float | None = None
        self.fmu = FMU3Slave(guid=md.guid, unzipDirectory=extracted(self.path),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=self.name)
        self.fmu.instantiate(loggingOn=True, logMessage=self._log_message)
        self._handle = ctypes.c_void_p(self.fmu.component)
        self._step_flags = [fmi3Boolean(), fmi3Boolean(), fmi3Boolean(), fmi3Float64()]
        raw, handle = unchecked(self.fmu.dll.fmi3DoStep), self._handle
        flags = [ctypes.byref(f) for f in self._step_flags]
        self._step = lambda t, h: raw(handle, fmi3Float64(t), fmi3Float64(h), fmi3Boolean(True), *flags)

    def _log_message(self, env, status, category, message) -> None:
        # FMI 3.0 passes the message as text, not a printf format
        self._record_message(status, message.decode("utf-8", errors="replace") if message else "")

    def channel(self, names: list[str]) -> Channel3:
        try:
            return Channel3([self.variable(n) for n in names], self.fmu.dll, self._handle, self._mirror)
        except ComponentError as exc:
            raise ComponentError(f"{self.name}: {exc}") from None

    def step_call(self) -> tuple:
        return (call_lists.DO_STEP3, function_address(self.fmu.dll.fmi3DoStep), self._handle.value,
                *(ctypes.addressof(f) for f in self._step_flags))

    # --- values by element ---------------------------------------------------------------

    def _mirror(self, vr: int) -> np.ndarray:
        """The values the master last set (else the start values) of the Real variable
        ``vr``: what a set of some of its elements writes to the others."""
        if vr not in self._mirrors:
            elements = sorted((v for v in self.variables.values() if v.value_reference == vr), key=lambda v: v.element)
            starts = [v.start for v in elements]  # a Real's start: a number (variables.py)
            self._mirrors[vr] = np.array([0.0 if start is None else float(start) for start in starts])  # type: ignore[arg-type]
        return self._mirrors[vr]

    def set_value(self, name: str, value) -> None:
        var = self.variable(name)
        if var.element < 0:
            return super().set_value(name, value)
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ComponentError(f"{self.name}.{name} ({var.type} {var.causality}) takes a number, not {value!r}")
        values = self._mirror(var.value_reference).copy()
        values[var.element] = float(value)
        self._call(f"setting {name}", self.fmu.setFloat64, [var.value_reference], values.tolist())
        self._mirrors[var.value_reference] = values

    def get_value(self, name: str):
        var = self.variable(name)
        if var.element >= 0:
            return self._call(f"getting {name}", self.fmu.getFloat64, [var.value_reference], var.size)[var.element]
        return super().get_value(name)

    def _accessor(self, verb: str, kind: str) -> Callable:
        return getattr(self.fmu, f"{verb}{_ACCESSORS.get(kind, 'String')}")

    # --- life cycle and state ------------------------------------------------------------

    def setup(self, start_time: float, stop_time: float) -> None:
        self._start_time, self._stop_time = start_time, stop_time  # FMI 3.0: given at enterInitializationMode

    def enter_initialization(self) -> None:
        self._call("enterInitializationMode", self.fmu.enterInitializationMode, None, self._start_time,
                   self._stop_time)

    def set_state(self, state) -> None:
        super().set_state(state)
        for vr, values in self._mirrors.items():  # the restored inputs and parameters
            values[:] = self._call("getFloat64", self.fmu.getFloat64, [vr], values.size)

    def reset(self) -> None:
        super().reset()
        self._mirrors.clear()
        self._start_time, self._stop_time = 0.0, None
