"""One FMI 2.0 co-simulation FMU instance, through fmpy's FMU2Slave. FMI only: no physics.

Each FMU file is extracted once per process and the folder reused by every instance.
Instances are created with logging on and a logger callback, so the FMU's messages
(including the reason for an fmi2Error) reach the user and the error messages here.
"""
from __future__ import annotations

import atexit
import ctypes
import logging
import shutil

import numpy as np
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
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
from fmpy import calloc, free

from ..fmi_adapter.names import expand

log = logging.getLogger("rijke_cosim.fmu")

STATUS_NAMES = ("ok", "warning", "discard", "error", "fatal", "pending")

_extracted: dict[tuple[str, float], str] = {}


def _cleanup_extracted() -> None:
    for folder in _extracted.values():
        shutil.rmtree(folder, ignore_errors=True)


atexit.register(_cleanup_extracted)


def extracted(path: Path) -> str:
    """The folder the FMU at ``path`` is extracted to (once per process and file version)."""
    path = Path(path).resolve()
    key = (str(path), path.stat().st_mtime)
    if key not in _extracted:
        _extracted[key] = extract(str(path))
    return _extracted[key]


_VALUE_TYPES = {"Real": (int, float), "Integer": (int,), "Enumeration": (int,), "Boolean": (bool,), "String": (str,)}


class ComponentError(RuntimeError):
    """An FMU could not be loaded, or an FMI call failed; the message says why."""


@dataclass(frozen=True)
class Variable:
    """What the master needs of one model variable."""

    name: str
    value_reference: int
    type: str  # Real | Integer | Boolean | String | Enumeration
    causality: str
    variability: str
    start: object


class ModelVariables:
    """The variables of one component's FMU, by name, from its model description (read
    once; no FMU is instantiated).

    Attributes:
        name: the component (instance) name, for messages.
        path: the .fmu file.
        model_description: fmpy's ModelDescription.
        variables: name -> :class:`Variable`, in model-description order.
        feedthrough: output -> the inputs it depends on directly (None: unknown, i.e. all).
        real_outputs: the Real outputs' names, in model-description order.
    """

    def __init__(self, name: str, path: Path):
        self.name = name
        self.path = Path(path)
        if not self.path.is_file():
            raise ComponentError(f"{name}: FMU file {self.path} does not exist")
        try:
            md = read_model_description(str(self.path))
        except Exception as exc:  # fmpy raises plain exceptions for unreadable FMUs
            raise ComponentError(f"{name}: cannot read {self.path}: {exc}") from exc
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            raise ComponentError(f"{name}: {self.path} is not an FMI 2.0 co-simulation FMU")
        self.model_description = md
        self.variables = {
            v.name: Variable(v.name, v.valueReference, v.type, v.causality, v.variability, v.start)
            for v in md.modelVariables
        }
        self.feedthrough = {
            unknown.variable.name: None if unknown.dependencies is None
            else {d.name for d in unknown.dependencies if d.causality == "input"}
            for unknown in md.outputs
        }
        self.real_outputs = [v.name for v in self.variables.values() if v.causality == "output" and v.type == "Real"]

    def names(self, causality: str) -> list[str]:
        return [v.name for v in self.variables.values() if v.causality == causality]

    def variable(self, name: str) -> Variable:
        try:
            return self.variables[name]
        except KeyError:
            raise ComponentError(f"{self.name} has no variable {name!r}") from None

    def has(self, name: str) -> bool:
        """True if ``name`` is a variable or an array of them."""
        return bool(expand(name, self.variables))

    def expand(self, name: str) -> list[str]:
        """``name`` itself, or all elements ``name[1]``, ``name[2]``, ... of an array."""
        names = expand(name, self.variables)
        if not names:
            raise ComponentError(f"{self.name} has no variable {name!r}")
        return names

    def scalar_values(self, values: dict[str, Any], label: str) -> dict[str, Any]:
        """{'x_sensor': [..]} -> {'x_sensor[1]': .., ...}; a scalar for an array is broadcast.
        ``label`` says where the values come from, in messages."""
        out = {}
        for name, value in values.items():
            if not self.has(name):
                raise ComponentError(f"{label}: {self.name} has no variable {name!r}")
            names = self.expand(name)
            if isinstance(value, (list, tuple)):
                if len(value) != len(names):
                    raise ComponentError(f"{label}: {self.name}.{name} has {len(names)} elements, "
                                         f"got {len(value)} values")
                out.update(zip(names, value))
            else:
                out.update({n: value for n in names})
        return out


def contiguous_run(indices: Sequence[int]) -> slice | None:
    """slice(first, last + 1) if ``indices`` run upwards one by one (a view can stand
    for them), else None."""
    indices = list(indices)
    if indices and indices == list(range(indices[0], indices[0] + len(indices))):
        return slice(indices[0], indices[0] + len(indices))
    return None


def _unchecked(function) -> Callable[..., int]:
    """The same C function without fmpy's argument types: it takes ctypes objects as they
    are, with no per-call conversion (0.3 us a call instead of 0.7 us)."""
    return ctypes.CFUNCTYPE(ctypes.c_int)(ctypes.cast(function, ctypes.c_void_p).value)


class Channel:
    """Preallocated value references and values for reading (or, for Reals, writing) the
    same variables every step, without fmpy's per-call conversions (the hot loop's path).

    A channel holds Reals, or Integers and Booleans together: both are C ints in FMI 2,
    so they share one buffer, filled by one fmi2GetInteger and one fmi2GetBoolean call.

    Attributes:
        names: the variables, in the order of ``values``
        kind: "Real" or "Integer" (Integers and Booleans)
        values: the ctypes array the FMU reads from / writes to
        array: a numpy view of ``values``
    """

    def __init__(self, component: "FMUComponent", names: list[str]):
        self.component = component
        types = {component.variable(n).type for n in names}
        self.kind = "Integer" if types and types <= {"Integer", "Boolean"} else "Real"
        if self.kind == "Real" and types - {"Real"}:
            raise ComponentError(f"{component.name}: a channel holds Reals, or Integers and Booleans: {names}")
        # one run of the buffer per FMI call: Integers, then Booleans
        runs = {"Real": list(names)} if self.kind == "Real" else {
            kind: [n for n in names if component.variable(n).type == kind] for kind in ("Integer", "Boolean")}
        self.names = [n for run in runs.values() for n in run]
        self.size = len(names)
        c_type = fmi2Real if self.kind == "Real" else fmi2Integer  # fmi2Boolean is an int too
        self.values = (c_type * self.size)()
        self.array = np.frombuffer(self.values, dtype=np.float64 if self.kind == "Real" else np.intc)
        self._gets = []  # (kind, function, arguments) per FMI call
        start = 0
        for kind, run in runs.items():
            if run:
                where = ctypes.byref(self.values, start * ctypes.sizeof(c_type))
                get = _unchecked(getattr(component.fmu.dll, f"fmi2Get{kind}"))
                self._gets.append((kind, get, (*self._arguments(run), where)))
                start += len(run)
        if self.kind == "Real":
            self._set, self._set_arguments = _unchecked(component.fmu.dll.fmi2SetReal), self._arguments(names)

    def _arguments(self, names: list[str]) -> tuple:
        """(instance, value references, count) of an FMI get or set of ``names``."""
        c = self.component
        references = (fmi2ValueReference * len(names))(*(c.variable(n).value_reference for n in names))
        return c.handle, references, ctypes.c_size_t(len(names))

    def read(self) -> np.ndarray:
        """Get the variables from the FMU into ``values``; returns the numpy view."""
        for kind, get, arguments in self._gets:
            status = get(*arguments)
            if status > 1:
                self.component._raise(f"get{kind}", status)
        return self.array

    def write(self, values) -> None:
        """Set Real variables from a ctypes array of the same size (e.g. another channel's)
        or a pointer to ``size`` doubles (see :meth:`FMUComponent.output_pointer`)."""
        c = self.component
        c.changes += 1
        status = self._set(*self._set_arguments, values)
        if status > 1:
            c._raise("setReal", status)


class FMUComponent:
    """An instantiated co-simulation FMU, addressed by variable name.

    Args:
        name: the instance name (used in messages and result columns).
        path: the .fmu file.
    """

    def __init__(self, name: str, path: Path, model: ModelVariables | None = None):
        self.name = name
        self.path = Path(path)
        self.model = model or ModelVariables(name, self.path)
        md = self.model_description = self.model.model_description
        self.variables, self.feedthrough = self.model.variables, self.model.feedthrough
        self.messages: list[tuple[int, str]] = []
        self._callbacks = self._make_callbacks()
        try:
            self.fmu = FMU2Slave(
                guid=md.guid, unzipDirectory=extracted(self.path),
                modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name,
            )
            self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        except Exception as exc:
            raise ComponentError(f"{name}: cannot instantiate {self.path.name}: {self.last_error() or exc}") from exc
        # the instance as a ctypes object and the raw function for the hot loop (see Channel)
        self.handle = ctypes.c_void_p(self.fmu.component)
        self._raw_do_step = self.fmu.dll.fmi2DoStep
        self.real_outputs = self.model.real_outputs
        self._outputs = Channel(self, self.real_outputs)
        # counts the calls that may change an output (see _call); output_values() reads
        # again after one
        self.changes = 0
        self._outputs_read_at = -1

    def _make_callbacks(self) -> fmi2CallbackFunctions:
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(self._log_message)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        # Not fmpy's addLoggerProxy: it keeps one logger per process, so every FMU's
        # messages would reach the last component created.
        return callbacks

    def _log_message(self, env, instance_name, status, category, message) -> None:
        text = message.decode("utf-8", errors="replace") if isinstance(message, bytes) else str(message)
        # FMI passes a printf format; FMUs that log plain text escape '%' as '%%' (this
        # project's do) and pass no arguments, so printing it means undoing that.
        text = text.replace("%%", "%")
        self.messages.append((int(status), text))
        # An error's text travels in the ComponentError that follows the failed call,
        # so it is logged at debug level only; warnings reach the user as they come.
        level = logging.DEBUG if status >= 3 else logging.WARNING if status >= 1 else logging.INFO
        log.log(level, "[%s] %s", self.name, text)

    def last_error(self) -> str | None:
        """The newest message the FMU logged with status error or fatal."""
        errors = [m for s, m in self.messages if s >= 3]
        return errors[-1] if errors else None

    def output_values(self) -> np.ndarray:
        """Every Real output, in the order of ``real_outputs``, shape (len(real_outputs),).

        Read from the FMU at most once between two changes (a step, a set, a state
        restore; see ``changes``), so the master's connections and the recorder share one
        getReal per component and step. The array is reused: copy what must be kept."""
        if self._outputs_read_at != self.changes:
            self._outputs.read()
            self._outputs_read_at = self.changes
        return self._outputs.array

    def output_indices(self, names: list[str]) -> np.ndarray:
        """Positions of these Real outputs in :meth:`output_values`."""
        return np.array([self.real_outputs.index(n) for n in names], dtype=int)

    def output_pointer(self, names: list[str]):
        """A pointer to these Real outputs inside the buffer :meth:`output_values` fills,
        if they lie there contiguously and in this order (None otherwise): a connection
        then sets its target's inputs straight from the source's buffer, with no copy."""
        run = contiguous_run(self.output_indices(names).tolist())
        if run is None:
            return None
        return ctypes.byref(self._outputs.values, run.start * ctypes.sizeof(fmi2Real))

    def _raise(self, what: str, status: int):
        label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
        reason = self.last_error()  # the FMU's own message says where and why
        raise ComponentError(f"{self.name}: {reason}" if reason else f"{self.name}: {what} failed with status {label}")

    def channel(self, names: list[str]) -> Channel:
        """A :class:`Channel` for these variables: Reals, or Integers and Booleans."""
        return Channel(self, names)

    def _call(self, what: str, function, *args):
        # any call through fmpy may change an output (a set, a state, a preview in
        # initialisation mode); the hot loop's calls (Channel, do_step) count themselves
        self.changes += 1
        try:
            return function(*args)
        except FMICallException as exc:
            reason = self.last_error()  # the FMU's own message says where and why
            raise ComponentError(f"{self.name}: {reason}" if reason else f"{self.name}: {what} failed ({exc})") from exc

    # --- variables ---------------------------------------------------------------------

    def names(self, causality: str) -> list[str]:
        return self.model.names(causality)

    def variable(self, name: str) -> Variable:
        return self.model.variable(name)

    def expand(self, name: str) -> list[str]:
        return self.model.expand(name)

    def set_value(self, name: str, value) -> None:
        """Set one variable; a value of another type (a string for a Real, a number for
        a String, ...) is refused with ComponentError, never converted."""
        var = self.variable(name)
        vr = [var.value_reference]
        allowed = _VALUE_TYPES.get(var.type, (str,))
        if not isinstance(value, allowed) or (isinstance(value, bool) and bool not in allowed):
            kind = {"Real": "a number", "Integer": "an integer", "Enumeration": "an integer",
                    "Boolean": "true or false"}.get(var.type, "a string")
            raise ComponentError(f"{self.name}.{name} ({var.type} {var.causality}) takes {kind}, not {value!r}")
        if var.type == "Real":
            self._call(f"setting {name}", self.fmu.setReal, vr, [float(value)])
        elif var.type in ("Integer", "Enumeration"):
            self._call(f"setting {name}", self.fmu.setInteger, vr, [int(value)])
        elif var.type == "Boolean":
            self._call(f"setting {name}", self.fmu.setBoolean, vr, [bool(value)])
        else:
            self._call(f"setting {name}", self.fmu.setString, vr, [str(value)])

    def get_value(self, name: str):
        var = self.variable(name)
        vr = [var.value_reference]
        if var.type == "Real":
            return self._call(f"getting {name}", self.fmu.getReal, vr)[0]
        if var.type in ("Integer", "Enumeration"):
            return self._call(f"getting {name}", self.fmu.getInteger, vr)[0]
        if var.type == "Boolean":
            return bool(self._call(f"getting {name}", self.fmu.getBoolean, vr)[0])
        return self._call(f"getting {name}", self.fmu.getString, vr)[0].decode()

    def get_many(self, kind: str, value_references: list[int]) -> list:
        """Values of one type (Real, Integer or Boolean) in one FMI call."""
        get = {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger, "Boolean": self.fmu.getBoolean}[kind]
        return self._call(f"get{kind}", get, value_references)

    # --- life cycle --------------------------------------------------------------------

    def setup(self, start_time: float, stop_time: float) -> None:
        self._call("setupExperiment", self.fmu.setupExperiment, None, start_time, stop_time)

    def enter_initialization(self) -> None:
        self._call("enterInitializationMode", self.fmu.enterInitializationMode)

    def exit_initialization(self) -> None:
        self._call("exitInitializationMode", self.fmu.exitInitializationMode)

    def do_step(self, t: float, h: float) -> None:
        self.changes += 1
        status = self._raw_do_step(self.handle, t, h, fmi2True)
        if status > 1:
            self._raise(f"doStep at t = {t:g}", status)

    def get_state(self):
        return self._call("getFMUstate", self.fmu.getFMUstate)

    def set_state(self, state) -> None:
        self._call("setFMUstate", self.fmu.setFMUstate, state)

    def serialize_state(self, state) -> bytes:
        return bytes(self._call("serializeFMUstate", self.fmu.serializeFMUstate, state))

    def deserialize_state(self, data: bytes):
        return self._call("deSerializeFMUstate", self.fmu.deSerializeFMUstate, data)

    def free(self) -> None:
        """Terminate (if possible) and free the instance; never raises."""
        try:
            self.fmu.terminate()
        except Exception:  # noqa: BLE001 - an instance in error cannot terminate
            pass
        try:
            self.fmu.freeInstance()
        except Exception:  # noqa: BLE001
            pass
