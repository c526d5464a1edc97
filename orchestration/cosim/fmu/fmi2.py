"""One FMI 2.0 co-simulation FMU instance, through fmpy's FMU2Slave: the version's side
of :class:`~.base.FMUComponent`. FMI only: no physics."""
from __future__ import annotations

import ctypes
import functools
from collections.abc import Callable
from typing import Any

import numpy as np
from fmpy import calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Integer,
    fmi2Real,
    fmi2True,
    fmi2ValueReference,
)

from .. import call_lists
from ..errors import ComponentError
from ..variables import Variable, extracted
from .base import FMUComponent, cannot_set, channel_runs, function_address, unchecked

_ACCESSORS = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean"}
"""fmpy's get/set method of each variable type (the rest: String)."""


class Channel2:
    """A :class:`~.base.Channel` of an FMI 2.0 instance. Integers and Booleans are both C
    ints in FMI 2.0, so they share one buffer, filled by one fmi2GetInteger and one
    fmi2GetBoolean call."""

    def __init__(self, variables: list[Variable], dll: Any, handle: ctypes.c_void_p):
        self.kind, runs = channel_runs(variables)  # one run of the buffer per FMI call
        self.names = [v.name for run in runs.values() for v in run]
        c_type = fmi2Real if self.kind == "Real" else fmi2Integer  # fmi2Boolean is an int too
        self.values = (c_type * len(variables))()
        self.array = np.frombuffer(self.values, dtype=np.float64 if self.kind == "Real" else np.intc)
        self.gets: list[tuple[str, Callable[[], int]]] = []
        self._get_runs: list[tuple[str, Any, tuple, int]] = []  # (kind, function, arguments, address) per get
        start = 0
        for kind, run in runs.items():
            if run:
                offset = start * ctypes.sizeof(c_type)
                get, arguments = getattr(dll, f"fmi2Get{kind}"), _arguments(handle, run)
                self.gets.append((kind, functools.partial(unchecked(get), *arguments,
                                                          ctypes.byref(self.values, offset))))
                self._get_runs.append((kind, get, arguments, ctypes.addressof(self.values) + offset))
                start += len(run)
        self._set_arguments = _arguments(handle, variables)
        self._raw_set = dll.fmi2SetReal
        self.set: Callable[[Any], int] = (
            functools.partial(unchecked(self._raw_set), *self._set_arguments) if self.kind == "Real" else cannot_set)
        self.takes_pointer = True  # set may take a pointer into another component's buffer

    def get_calls(self) -> list[tuple[tuple, str]]:
        return [(_values_call(get, arguments, address), f"get{kind}")
                for kind, get, arguments, address in self._get_runs]

    def set_call(self, address: int) -> tuple:
        return _values_call(self._raw_set, self._set_arguments, address)


def _arguments(handle: ctypes.c_void_p, variables: list[Variable]) -> tuple:
    """(instance, value references, count) of an FMI get or set of ``variables``."""
    references = (fmi2ValueReference * len(variables))(*(v.value_reference for v in variables))
    return handle, references, ctypes.c_size_t(len(variables))


def _values_call(function, arguments: tuple, address: int) -> tuple:
    """An FMI 2.0 get or set of (instance, references, count) at ``address`` as a call
    list's entry (call_lists.py)."""
    handle, references, count = arguments
    return (call_lists.VALUES2, function_address(function), handle.value, ctypes.addressof(references),
            count.value, address)


def logging_callbacks(log_message: Callable) -> fmi2CallbackFunctions:
    """FMI 2.0 callbacks whose logger is ``log_message`` (an instance's own: not fmpy's
    addLoggerProxy, which keeps one logger per process, so every FMU's messages would
    reach the last component created)."""
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(log_message)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return callbacks


class FMU2Component(FMUComponent):
    """An instantiated FMI 2.0 co-simulation FMU (see :class:`~.base.FMUComponent`)."""

    STATE_CALLS = {"get": "getFMUstate", "set": "setFMUstate", "free": "freeFMUstate",
                   "serialize": "serializeFMUstate", "deserialize": "deSerializeFMUstate"}

    def _instantiate(self) -> None:
        md = self.model_description
        self._callbacks = logging_callbacks(self._log_message)
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extracted(self.path),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=self.name)
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        self._handle = ctypes.c_void_p(self.fmu.component)
        self._raw_do_step = self.fmu.dll.fmi2DoStep
        raw, handle = self._raw_do_step, self._handle
        self._step = lambda t, h: raw(handle, t, h, fmi2True)

    def _log_message(self, env, instance_name, status, category, message) -> None:
        text = message.decode("utf-8", errors="replace") if isinstance(message, bytes) else str(message)
        self._record_message(status, text.replace("%%", "%"))  # a printf format without arguments

    def channel(self, names: list[str]) -> Channel2:
        try:
            return Channel2([self.variable(n) for n in names], self.fmu.dll, self._handle)
        except ComponentError as exc:
            raise ComponentError(f"{self.name}: {exc}") from None

    def step_call(self) -> tuple:
        return call_lists.DO_STEP2, function_address(self._raw_do_step), self._handle.value

    def _accessor(self, verb: str, kind: str) -> Callable:
        return getattr(self.fmu, f"{verb}{_ACCESSORS.get(kind, 'String')}")

    def setup(self, start_time: float, stop_time: float) -> None:
        self._call("setupExperiment", self.fmu.setupExperiment, None, start_time, stop_time)

    def enter_initialization(self) -> None:
        self._call("enterInitializationMode", self.fmu.enterInitializationMode)
