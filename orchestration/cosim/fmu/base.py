"""The version-neutral part of an FMU instance in the master: what an FMI 2.0 component
(fmi2.py) and an FMI 3.0 one (fmi3.py) share, as FMPy's ``_FMU`` under ``_FMU2`` and
``_FMU3``. FMI only: no physics.

Instances are created with logging on and a logger callback of their own, so the FMU's
messages (including the reason for an error status) reach the user and the error
messages here. The hot loop reads and writes through channels that the component makes
and calls: preallocated value references and buffers, no per-call conversion.
"""
from __future__ import annotations

import contextlib
import ctypes
import functools
import logging
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from fmpy.fmi1 import FMICallException

from ..errors import ComponentError
from ..variables import ModelVariables, Variable

log = logging.getLogger("rijke_cosim.fmu")

STATUS_NAMES = ("ok", "warning", "discard", "error", "fatal", "pending")

_VALUE_TYPES = {"Real": (int, float), "Integer": (int,), "Enumeration": (int,), "Boolean": (bool,), "String": (str,)}
_VALUE_KINDS = {"Real": "a number", "Integer": "an integer", "Enumeration": "an integer", "Boolean": "true or false"}
_CONVERSIONS: dict[str, Callable[[Any], Any]] = {"Real": float, "Integer": int, "Enumeration": int, "Boolean": bool}


class Channel(Protocol):
    """Preallocated value references and values for reading (or, for Reals, writing) the
    same variables of one instance every step. Made by :meth:`FMUComponent.channel` and
    used through :meth:`FMUComponent.read` and :meth:`FMUComponent.write`, which check
    the status and keep the component's output cache right. A channel holds Reals, or
    Integers and Booleans together (one int buffer).

    Attributes:
        names: the variables, in the order of ``values``
        kind: "Real" or "Integer" (Integers and Booleans)
        values: the ctypes array the FMU reads from / writes to
        array: a numpy view of ``values``, shape (len(names),)
        gets: (FMI type, call) per FMI get that fills ``values``; each call returns the status
        set: for Reals, the set call that takes the values (a ctypes array of this size, or,
            if ``takes_pointer``, a pointer to as many doubles) and returns the status
        takes_pointer: set takes a pointer too (an FMI 3.0 channel may take only ``values``)
    """

    names: list[str]
    kind: str
    values: Any
    array: np.ndarray
    gets: list[tuple[str, Callable[[], int]]]
    set: Callable[[Any], int]
    takes_pointer: bool

    def get_calls(self) -> list[tuple[tuple, str]] | None:
        """The gets that fill ``values`` as call-list entries (call_lists.py) with their
        names (getReal, getInteger, getBoolean); None if they cannot be entries."""

    def set_call(self, address: int) -> tuple | None:
        """The set of these Reals from the doubles at ``address`` as a call-list entry."""


def contiguous_run(indices: Sequence[int]) -> slice | None:
    """slice(first, last + 1) if ``indices`` run upwards one by one (a view can stand
    for them), else None."""
    indices = list(indices)
    if indices and indices == list(range(indices[0], indices[0] + len(indices))):
        return slice(indices[0], indices[0] + len(indices))
    return None


def function_address(function) -> int:
    """The address of a C function of a loaded library (a ctypes function)."""
    address = ctypes.cast(function, ctypes.c_void_p).value
    if address is None:
        raise ComponentError("a C function of the FMU's binary has no address")
    return address


def unchecked(function) -> Callable[..., int]:
    """The same C function without fmpy's argument types: it takes ctypes objects as they
    are, with no conversion at each call."""
    return ctypes.CFUNCTYPE(ctypes.c_int)(function_address(function))


def channel_runs(variables: list[Variable]) -> tuple[str, dict[str, list[Variable]]]:
    """A channel's kind, "Real" or "Integer" (Integers and Booleans), and its variables in
    the runs one FMI call each reads: the Reals, or the Integers then the Booleans."""
    types = {v.type for v in variables}
    kind = "Integer" if types and types <= {"Integer", "Boolean"} else "Real"
    if kind == "Real" and types - {"Real"}:
        raise ComponentError(f"a channel holds Reals, or Integers and Booleans: {[v.name for v in variables]}")
    if kind == "Real":
        return kind, {"Real": list(variables)}
    return kind, {k: [v for v in variables if v.type == k] for k in ("Integer", "Boolean")}


def cannot_set(values: Any) -> int:
    """The ``set`` of a channel of Integers and Booleans: the master sets only Reals."""
    raise ComponentError("only Real variables are set through a channel")


class FMUComponent:
    """An instantiated co-simulation FMU, addressed by variable name; made by
    :func:`~.open_component`, which picks the version's class.

    Args:
        name: the instance name (used in messages and result columns).
        path: the .fmu file.
        model: its variables, if already read (else read from ``path``).

    A version's class makes the instance (``fmu``, fmpy's slave, ``_handle``, ``_step``:
    doStep(t, h) -> status), its channels, its call-list entries and its life cycle.
    """

    STATE_CALLS: dict[str, str] = {}
    """The version's names of fmpy's get, set, free, serialize and deserialize state calls."""

    def __init__(self, name: str, path: Path, model: ModelVariables | None = None):
        self.name, self.path = name, Path(path)
        self.model = m = model or ModelVariables(name, self.path)
        self.model_description, self.variables, self.feedthrough = m.model_description, m.variables, m.feedthrough
        self.messages: list[tuple[int, str]] = []
        try:
            self._instantiate()
        except Exception as exc:
            raise ComponentError(f"{name}: cannot instantiate {self.path.name}: {self.last_error() or exc}") from exc
        self.real_outputs = self.model.real_outputs
        self._outputs = self.channel(self.real_outputs)
        # the Integer and Boolean outputs, read as the Real ones are (discrete_values())
        discrete = [n for n in self.names("output") if self.variables[n].type in ("Integer", "Boolean")]
        self._discrete = self.channel(discrete) if discrete else None
        self._discrete_gets = frozenset(f"get{kind}" for kind, _ in self._discrete.gets) if self._discrete else None
        # counts the calls that may change an output; output_values() reads again after one
        self._changes = 0
        self._outputs_read_at = self._discrete_read_at = -1

    # --- what a version's class provides ---------------------------------------------------

    fmu: Any  # fmpy's slave, its instance and doStep(t, h) -> status
    _handle: ctypes.c_void_p
    _step: Callable[[float, float], int]

    def _instantiate(self) -> None:
        raise NotImplementedError

    def channel(self, names: list[str]) -> Channel:
        """A channel for these variables: Reals, or Integers and Booleans."""
        raise NotImplementedError

    def step_call(self) -> tuple:
        """doStep(t, h) as a call list's entry."""
        raise NotImplementedError

    def _accessor(self, verb: str, kind: str) -> Callable:
        """fmpy's get or set method for variables of this (the master's) type."""
        raise NotImplementedError

    def setup(self, start_time: float, stop_time: float) -> None:
        raise NotImplementedError

    def enter_initialization(self) -> None:
        raise NotImplementedError

    # --- messages and status ---------------------------------------------------------------

    def _record_message(self, status: int, text: str) -> None:
        self.messages.append((int(status), text))
        # an error's text travels in the ComponentError of the failed call: debug level only
        level = logging.DEBUG if status >= 3 else logging.WARNING if status >= 1 else logging.INFO
        log.log(level, "[%s] %s", self.name, text)

    def last_error(self) -> str | None:
        """The newest message the FMU logged with status error or fatal."""
        errors = [m for s, m in self.messages if s >= 3]
        return errors[-1] if errors else None

    def raise_status(self, what: str, status: int):
        """Raise ComponentError for the failed call ``what`` (its status), with the FMU's reason."""
        label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
        reason = self.last_error()  # the FMU's own message says where and why
        raise ComponentError(f"{self.name}: {reason}" if reason else f"{self.name}: {what} failed with status {label}")

    def _call(self, what: str, function, *args):
        # any call through fmpy may change an output (a set, a state, a preview in
        # initialisation mode); the hot loop's calls (write, do_step) count themselves
        self._changes += 1
        try:
            return function(*args)
        except FMICallException as exc:
            reason = self.last_error()  # the FMU's own message says where and why
            raise ComponentError(f"{self.name}: {reason}" if reason else f"{self.name}: {what} failed ({exc})") from exc

    # --- the hot loop: channels and outputs ------------------------------------------

    def read(self, channel: Channel) -> np.ndarray:
        """Get the channel's variables from the FMU; returns its numpy view (reused)."""
        for kind, get in channel.gets:
            status = get()
            if status > 1:
                self.raise_status(f"get{kind}", status)
        return channel.array

    def write(self, channel: Channel, values) -> None:
        """Set the channel's Real variables from a ctypes array of its size (e.g. another
        channel's) or a pointer to as many doubles (see :meth:`output_pointer`)."""
        self._changes += 1
        status = channel.set(values)
        if status > 1:
            self.raise_status("setReal", status)

    def output_values(self) -> np.ndarray:
        """Every Real output, in the order of ``real_outputs``, shape (len(real_outputs),).

        Read from the FMU at most once between two changes (a step, a set, a state
        restore), so the master's connections and the recorder share one get per
        component and step. The array is reused: copy what must be kept."""
        if self._outputs_read_at != self._changes:
            self.read(self._outputs)
            self._outputs_read_at = self._changes
        return self._outputs.array

    def discrete_values(self) -> np.ndarray:
        """The Integer, then the Boolean outputs, read as :meth:`output_values` reads the Reals."""
        assert self._discrete is not None, "asked only of components with Integer or Boolean outputs"
        if self._discrete_read_at != self._changes:
            self.read(self._discrete)
            self._discrete_read_at = self._changes
        return self._discrete.array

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
        return ctypes.byref(self._outputs.values, run.start * ctypes.sizeof(ctypes.c_double))

    def outputs_address(self) -> int:  # of output_values()' buffer (doubles, as real_outputs)
        return ctypes.addressof(self._outputs.values)

    def reader(self, names: list[str]) -> Callable[[], np.ndarray]:
        """A function that returns the current values of these outputs (all Real, or all
        Integer and Boolean, Integers first), shape (len(names),). Real outputs come from
        :meth:`output_values`, which the connections share."""
        if names == self.real_outputs:
            return self.output_values
        if set(names) <= set(self.real_outputs):
            indices = self.output_indices(names)
            return lambda: self.output_values()[indices]
        if self._discrete is not None and set(names) <= set(self._discrete.names):
            if names == self._discrete.names:
                return self.discrete_values
            indices = np.array([self._discrete.names.index(n) for n in names], dtype=int)
            return lambda: self.discrete_values()[indices]
        return functools.partial(self.read, self.channel(names))

    def do_step(self, t: float, h: float) -> None:
        self._changes += 1
        status = self._step(t, h)
        if status > 1:
            self.raise_status(f"doStep at t = {t:g}", status)

    # --- the hot loop as a call list (call_lists.py) -------------------------------------

    def output_calls(self) -> list[tuple[tuple, str]] | None:
        """output_values()' and discrete_values()' gets as call-list entries with their names;
        None if the Real ones cannot be (discrete ones that cannot: read through Python)."""
        real = self._outputs.get_calls() if self.real_outputs else []
        discrete = self._discrete.get_calls() if self._discrete is not None else None
        return None if real is None else real + (discrete or [])

    def after_calls(self, current: frozenset[str]) -> None:
        """A call list stepped this component; the gets named in ``current`` were made
        after its last doStep and set, so their buffers are current."""
        self._changes += 1
        if "getReal" in current:
            self._outputs_read_at = self._changes
        if self._discrete_gets is not None and self._discrete_gets <= current:
            self._discrete_read_at = self._changes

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
        allowed = _VALUE_TYPES.get(var.type, (str,))
        if not isinstance(value, allowed) or (isinstance(value, bool) and bool not in allowed):
            kind = _VALUE_KINDS.get(var.type, "a string")
            raise ComponentError(f"{self.name}.{name} ({var.type} {var.causality}) takes {kind}, not {value!r}")
        converted = _CONVERSIONS.get(var.type, str)(value)
        self._call(f"setting {name}", self._accessor("set", var.type), [var.value_reference], [converted])

    def get_value(self, name: str):
        var = self.variable(name)
        value = self._call(f"getting {name}", self._accessor("get", var.type), [var.value_reference])[0]
        return bool(value) if var.type == "Boolean" else value.decode() if isinstance(value, bytes) else value

    def get_many(self, kind: str, value_references: list[int]) -> list:
        """Values of one type (Real, Integer or Boolean) in one FMI call."""
        return self._call(f"get{kind}", self._accessor("get", kind), value_references)

    # --- life cycle and state ------------------------------------------------------------

    def exit_initialization(self) -> None:
        self._call("exitInitializationMode", self.fmu.exitInitializationMode)

    def _state_call(self, kind: str, *args):
        name = self.STATE_CALLS[kind]  # fmpy's name of the call in this version
        return self._call(name, getattr(self.fmu, name), *args)

    def get_state(self):
        return self._state_call("get")

    def set_state(self, state) -> None:
        self._state_call("set", state)

    def free_state(self, state) -> None:  # the FMU holds every state it saved until it is freed
        self._state_call("free", state)

    def serialize_state(self, state) -> bytes:
        return bytes(self._state_call("serialize", state))

    def deserialize_state(self, data: bytes):
        return self._state_call("deserialize", data)

    def reset(self) -> None:
        """Back to the state after instantiation, for another run (pool.py); ComponentError if refused."""
        self._call("reset", self.fmu.reset)
        self.messages.clear()

    def free(self) -> None:
        """Terminate (if possible: an instance in error cannot) and free the instance; never raises."""
        with contextlib.suppress(Exception):
            self.fmu.terminate()
        with contextlib.suppress(Exception):
            self.fmu.freeInstance()
