"""A pythonfmu slave base class that never lets an exception escape.

pythonfmu turns a Python exception into fmi2Fatal and leaves the host process unsafe,
and it can report nothing between fmi2Discard and fmi2Fatal. :class:`GuardedSlave`
therefore catches everything (KeyboardInterrupt included), logs it through the FMI
logger and writes the status into the block it shares with the FMU's binary
(``fmu_binary.c``), which returns fmi2Error where the slave says so.

The block also holds the port values (Real inputs and outputs, Integer and Boolean
outputs; see :func:`port_slots`): input arrays are views into it, and outputs are
published into it after every change (or written there by the model: ``in_place``
arrays), so that after initialisation the binary answers their get/set calls without
entering Python.

It also provides what every model FMU here needs and pythonfmu does not: array ports
(``name[i]``, 1-based), a check that inputs are finite before a step and outputs after
it, the whole internal state in FMI get/set state and serialisation (validated as a
whole before anything is applied), units, and an honest ModelStructure.

A model subclasses it and implements :meth:`declare`, :meth:`initialize`,
:meth:`advance`, :meth:`internal_state` and :meth:`restore_internal_state`.
"""
from __future__ import annotations

import ctypes
import functools
import io
import json
import math
import os
import re
import signal
import sys
import threading
import traceback
import warnings
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence
from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status
from pythonfmu.variables import Boolean

from .names import element_name, expand

OK, DISCARD, ERROR = int(Fmi2Status.ok), int(Fmi2Status.discard), int(Fmi2Status.error)

_KINDS = {"real": Real, "integer": Integer, "boolean": Boolean, "string": String}
_CAUSALITY = {c.name: c for c in Fmi2Causality}
_VARIABILITY = {v.name: v for v in Fmi2Variability}

BUILD_CONFIG = "rijke_build.json"
"""Build options the builder writes into an FMU's resources folder."""

SI_UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "m": {"m": 1},
    "m2": {"m": 2},
    "m/s": {"m": 1, "s": -1},
    "K": {"K": 1},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "kg/m3": {"kg": 1, "m": -3},
    "J/(kg.K)": {"m": 2, "s": -2, "K": -1},
    "W/(m.K)": {"kg": 1, "m": 1, "s": -3, "K": -1},
}
"""The units a variable may carry, as exponents of SI base units (FMI UnitDefinitions)."""


class SlaveError(Exception):
    """A refusal the slave reports as fmi2Error with this message (bad parameter or input)."""


def read_build_config(resources: str | None) -> dict:
    """The build options of this FMU (N, K, S, source hash), from its resources folder."""
    if resources is None:
        raise SlaveError("the FMU has no resources folder; it cannot read its build configuration")
    with open(Path(resources) / BUILD_CONFIG) as f:
        return json.load(f)


def build_sizes(resources: str | None) -> tuple[int, int, int]:
    """(N modes, K actuators, S sensors) this FMU was built for."""
    config = read_build_config(resources)
    return int(config["modes"]), int(config["actuators"]), int(config["sensors"])


def port_slots(variables: Iterable[tuple[int, str, str]]) -> dict[int, int]:
    """Value reference -> slot (0-based) in the port part of the shared block.

    ``variables``: (value reference, type "Real"/"Integer"/"Boolean"/"String", causality).
    Ports are Real inputs and outputs and Integer/Boolean outputs, in value-reference
    order. The FMU's binary (from the model description, at build time) and the slave
    (from its registered variables) both call this: one rule, one layout."""
    ports = sorted(vr for vr, kind, causality in variables
                   if (kind == "Real" and causality in ("input", "output"))
                   or (kind in ("Integer", "Boolean") and causality == "output"))
    return {vr: slot for slot, vr in enumerate(ports)}


class _DeferredInterrupt:
    """Ctrl-C while Python runs slave code, deferred to the end of the FMI call.

    A KeyboardInterrupt can be raised at the first instruction of any Python frame,
    before a ``try`` could catch it, and pythonfmu frees the slave when one escapes.
    So in a Python host the slave wraps the host's SIGINT handler (main thread only):
    a signal that arrives while a frame of slave code (any file under an FMU's
    resources folder) is running only sets ``pending``; doStep then refuses the step
    as interrupted and rolls it back. Elsewhere the host's handler runs as before.
    A handler marked ``raises_nothing`` (one that only records the signal, as this
    project's master does) is left as it is."""

    def __init__(self) -> None:
        self.pending = False
        self.roots: set[str] = set()

    def install(self, resources: str) -> None:
        self.roots.update({str(Path(resources)) + os.sep, str(Path(resources).resolve()) + os.sep})
        if threading.current_thread() is not threading.main_thread():
            return
        current = signal.getsignal(signal.SIGINT)
        marks = ("defers_slave_code", "raises_nothing")
        if not callable(current) or any(getattr(current, mark, False) for mark in marks):
            return  # ignored, a C-level default, or one that only records it: nothing raised in Python

        def handler(signum, frame, previous=current):
            if self._in_slave_code(frame):
                self.pending = True
            else:
                previous(signum, frame)

        handler.defers_slave_code = True
        signal.signal(signal.SIGINT, handler)

    def _in_slave_code(self, frame) -> bool:
        while frame is not None:
            if frame.f_code.co_filename.startswith(tuple(self.roots)):
                return True
            frame = frame.f_back
        return False

    def take(self) -> bool:
        pending, self.pending = self.pending, False
        return pending


DEFERRED_INTERRUPT = _DeferredInterrupt()

# A model that diverges overflows in numpy, which warns on stderr; the step is refused by
# the output check and reported through the FMI logger instead. np.errstate around every
# step would cost 2 us a step, so numpy's RuntimeWarnings are silenced once, for the
# model code shipped beside this module only.
_MODEL_CODE = re.escape(__name__.rsplit(".", 2)[0]) + r"\.(plant|controller|fmi_adapter)(\.|$)"
warnings.filterwarnings("ignore", category=RuntimeWarning, module=_MODEL_CODE)


def _guarded(call: str, on_failure: Callable[..., Any] = lambda self, *args: None):
    """Run an FMI entry point so that nothing escapes it: a failure (any BaseException,
    KeyboardInterrupt too) is logged and reported, and ``on_failure(self, *args)`` is
    returned (values of the right count and type for pythonfmu's binary)."""
    def wrap(method):
        @functools.wraps(method)
        def guarded(self, *args):
            try:
                return method(self, *args)
            except BaseException as exc:  # noqa: BLE001 - nothing may escape a slave
                self._fail(call, exc)
                return on_failure(self, *args)
        return guarded
    return wrap


def _default_values(value: Any) -> Callable[..., list]:
    return lambda self, vrs, *rest: [value] * len(vrs)


class GuardedSlave(Fmi2Slave):
    """Base class of the project's FMUs (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # pythonfmu puts the resources folder at the front of sys.path once per instance;
        # keep one entry, or sys.path (and every later import) grows with each instance.
        if self.resources is not None:
            while sys.path.count(self.resources) > 1:
                sys.path.remove(self.resources)
        self.start_time = 0.0
        self._block = np.zeros(1)  # replaced by _attach_block once the ports are known
        self._initialized = False
        self._in_initialization = False
        self._output_dependencies: dict[str, list[str]] = {}
        self._units: dict[str, str] = {}
        self._elements: dict[int, tuple[str, int]] = {}  # value reference -> (attribute, index)
        self._writable: set[int] = set()  # the elements of input and parameter arrays
        self._arrays: dict[str, tuple[str, list[int], str]] = {}  # port name -> (attribute, vrs, causality)
        self._in_place: set[str] = set()  # output arrays the model writes in the block itself
        self._plans: dict[tuple, tuple] = {}  # get/set plans per requested value references
        self._unchecked_step: tuple | None = None  # (rollback mark, end time) until the binary checked the outputs
        if self.resources is not None:
            DEFERRED_INTERRUPT.install(self.resources)
        self.declare()
        self._attach_block()
        self.apply_build_defaults()

    # --- declaring variables ---------------------------------------------------------------

    def declare(self) -> None:
        """Register the model's variables (called once by ``__init__``)."""
        raise NotImplementedError

    def add_variable(
        self,
        name: str,
        kind: str,
        causality: str,
        description: str,
        getter: Callable[[], Any],
        setter: Callable[[Any], None] | None = None,
        variability: str | None = None,
        unit: str | None = None,
    ) -> None:
        """Register one scalar variable.

        kind: real | integer | boolean | string. causality: parameter | input | output |
        calculatedParameter | local. variability defaults to fixed for parameters,
        discrete for non-real variables and continuous otherwise (pythonfmu's own default
        for Integer/Boolean, continuous, is illegal). unit: a key of SI_UNITS; Real
        variables default to "1" (nondimensional).
        """
        if variability is None:
            if causality in ("parameter", "calculatedParameter"):
                variability = "fixed"
            else:
                variability = "continuous" if kind == "real" else "discrete"
        if kind == "real":
            unit = unit or "1"
            if unit not in SI_UNITS:
                raise ValueError(f"unit {unit!r} of {name} is not one of {', '.join(SI_UNITS)}")
            self._units[name] = unit
        initial = Fmi2Initial.calculated if causality == "calculatedParameter" else None
        var = _KINDS[kind](
            name,
            causality=_CAUSALITY[causality],
            variability=_VARIABILITY[variability],
            description=description,
            initial=initial,
            getter=getter,
            setter=setter,
        )
        self.register_variable(var, nested=False)

    def add_scalar(self, name: str, kind: str, causality: str, description: str, **options) -> None:
        """Register the attribute ``self.<name>`` as a scalar variable."""
        setter = None if causality in ("output", "calculatedParameter") else (lambda v: setattr(self, name, v))
        getter = lambda: getattr(self, name)  # noqa: E731
        self.add_variable(name, kind, causality, description, getter, setter, **options)

    def add_array(
        self,
        name: str,
        size: int,
        causality: str,
        description: Callable[[int], str],
        attribute: str | None = None,
        in_place: bool = False,
        **options,
    ) -> list[str]:
        """Register ``self.<attribute>`` (a float array of ``size``) as ``name[1]..name[size]``.

        ``description(i)`` gives the text of element i (1-based). Outputs and parameters
        are looked up at every access, so the model may replace those arrays; an input
        array becomes a view into the shared block and must be written in place.
        ``in_place`` makes an output array such a view too: the model writes it in place
        (see :meth:`port_view`), so publishing has nothing to copy; the model must then
        not keep the array as a rollback mark (the next step overwrites it).
        Returns the names.
        """
        if in_place and causality != "output":
            raise ValueError(f"{name}: in_place is for output arrays ({causality} arrays are never copied)")
        attribute = attribute or name
        names, vrs = [], []
        writable = causality not in ("output", "calculatedParameter")
        for i in range(size):
            var_name = element_name(name, i + 1)

            def getter(i=i):
                return float(getattr(self, attribute)[i])

            def setter(value, i=i):
                getattr(self, attribute)[i] = value

            self.add_variable(var_name, "real", causality, description(i + 1), getter,
                              setter if writable else None, **options)
            vr = len(self.vars) - 1
            self._elements[vr] = (attribute, i)
            if writable:
                self._writable.add(vr)
            names.append(var_name)
            vrs.append(vr)
        self._arrays[name] = (attribute, vrs, causality)
        if in_place:
            self._in_place.add(name)
        return names

    def port_view(self, *names: str) -> np.ndarray:
        """One writable view of the shared block over the array ports ``names``, which
        must lie there one after another in this order (value-reference order), so that
        a model can compute several outputs declared ``in_place`` with one product."""
        start = stop = None
        for previous, name in zip((None,) + names, names):
            _, vrs, causality = self._arrays.get(name, (None, [], None))
            if not (causality == "input" or name in self._in_place):
                raise ValueError(f"port_view: {name} is neither an input array nor an output array declared in_place")
            first = 1 + self._slots[vrs[0]]
            if stop is not None and first != stop:
                raise ValueError(f"port_view: {name} does not follow {previous} in the block")
            start = first if start is None else start
            stop = first + len(vrs)
        return self._block[start:stop]

    def declare_dependencies(self, outputs: Sequence[str], inputs: Sequence[str]) -> None:
        """State that ``outputs`` depend directly on ``inputs`` (FMI ModelStructure).
        Outputs not declared depend on no input directly."""
        for out in outputs:
            self._output_dependencies[out] = list(inputs)

    def apply_build_defaults(self) -> None:
        """Give parameters the start values baked in at build time (``defaults`` of the
        build configuration; arrays by element name ``x[i]`` or whole)."""
        by_name = self._by_name
        for name, value in read_build_config(self.resources).get("defaults", {}).items():
            names = expand(name, by_name)
            if not names:
                raise SlaveError(f"build default {name!r} is not a variable of this FMU")
            values = value if isinstance(value, list) else [value] * len(names)
            if len(values) != len(names):
                raise SlaveError(f"build default {name!r} needs {len(names)} values, got {len(values)}")
            for n, v in zip(names, values):
                if by_name[n].setter is None or by_name[n].causality != Fmi2Causality.parameter:
                    raise SlaveError(f"build default {n!r} is not a parameter")
                by_name[n].setter(v)

    def warn(self, message: str) -> None:
        """Log a warning through the FMI logger."""
        self.log(message, Fmi2Status.warning)

    # --- the block shared with the FMU's binary --------------------------------------------

    def _attach_block(self) -> None:
        """Lay the ports out in the block (see :func:`port_slots`): the binary's own block
        when this slave runs inside the project's FMU binary, a private one otherwise."""
        slots = self._slots = port_slots((vr, type(v).__name__, v.causality.name) for vr, v in self.vars.items())
        self._block = self._binary_block(len(slots))
        if self._block is None:
            self._block = np.zeros(1 + len(slots))
        self._block[1:] = [float(self.vars[vr].getter()) for vr in slots]
        in_arrays = {vr for _, vrs, _ in self._arrays.values() for vr in vrs}
        # the outputs to copy into the block: (slice, attribute) for arrays, (slot, attribute) for scalars
        self._published: list[tuple[slice | int, str]] = []
        self._scalar_ports: dict[str, list[tuple[int, str]]] = {"input": [], "output": []}  # (slot, name)
        for name, (attribute, vrs, causality) in self._arrays.items():
            if vrs and vrs[0] in slots:
                start = 1 + slots[vrs[0]]
                if causality == "input" or name in self._in_place:  # the model reads / writes them here
                    setattr(self, attribute, self._block[start:start + len(vrs)])
                else:
                    self._published.append((slice(start, start + len(vrs)), attribute))
        for vr, slot in slots.items():
            var = self.vars[vr]
            if vr not in in_arrays:
                self._scalar_ports[var.causality.name].append((1 + slot, var.name))
                if var.causality == Fmi2Causality.output:
                    self._published.append((1 + slot, var.name))
                if var.causality == Fmi2Causality.input:  # served from the block, read in advance
                    var.getter = lambda s=1 + slot: float(self._block[s])
                    var.setter = lambda value, s=1 + slot: self._block.__setitem__(s, value)
        # what _check_finite looks at in the block: the Real ports' slots, by name, and
        # merged into as few contiguous runs as the layout allows (one for these models)
        self._finite_ports: dict[str, list[tuple[str, int, int, bool]]] = {
            causality: sorted([(n, 1 + slots[vrs[0]], 1 + slots[vrs[0]] + len(vrs), True)
                               for n, (_, vrs, c) in self._arrays.items() if c == causality and vrs[0] in slots]
                              + [(n, slot, slot + 1, False) for slot, n in self._scalar_ports[causality]
                                 if n in self._units], key=lambda port: port[1])
            for causality in ("input", "output")
        }
        self._finite_runs = {causality: [slice(a, b) for a, b in _merged_runs([(a, b) for _, a, b, _ in ports])]
                             for causality, ports in self._finite_ports.items()}
        self._by_name = {v.name: v for v in self.vars.values()}
        # what an FMU state saves (every variable with a setter), and its parameters
        self._saved_variables = {v.name: v for v in self.vars.values() if v.setter is not None}
        self._saved_parameters = [n for n, v in self._saved_variables.items() if v.causality == Fmi2Causality.parameter]

    def _binary_block(self, slots: int) -> np.ndarray | None:
        """The block of the FMU binary instance creating this slave, or None (no such
        binary in this process: pythonfmu's own binary, a build, a test). The binary
        also gets :meth:`_step_for_binary`, which it then calls for doStep."""
        if self.resources is None:
            return None
        binary = Path(self.resources).parent / "binaries" / "linux64" / f"{type(self).__name__}.so"
        try:
            library = ctypes.CDLL(str(binary))
            get_block, take_step_function = library.fmi_adapter_block, library.fmi_adapter_step_function
        except (OSError, AttributeError):
            return None
        get_block.restype = ctypes.POINTER(ctypes.c_double)
        get_block.argtypes = [ctypes.c_size_t]
        pointer = get_block(slots)
        if not pointer:
            return None
        take_step_function.restype = None
        take_step_function.argtypes = [ctypes.py_object, ctypes.py_object]
        # the binary's references are borrowed: keep the bound methods alive
        self._binary_functions = (self._step_for_binary, self._refuse_step_for_binary)
        take_step_function(*self._binary_functions)
        return np.ctypeslib.as_array(pointer, shape=(slots + 1,))

    def _step_for_binary(self, current_time: float, step_size: float, inputs_finite: int) -> int:
        """doStep as the FMU binary calls it. The binary has checked whether every Real
        input is finite (``inputs_finite``) and checks the Real outputs after the step
        (calling :meth:`_refuse_step_for_binary` if one is not). Returns bit 0 set if
        the step was refused, bit 1 if log messages wait (the binary then has pythonfmu
        send them). Guarded as :func:`_guarded` does it, written out: a wrapper frame
        costs as much as the rest of this function, and this runs every step."""
        try:
            self._step(current_time, step_size, inputs_finite == 1, True)
        except BaseException as exc:  # noqa: BLE001 - nothing may escape a slave
            self._fail("doStep", exc)
            return 1 | (2 if self.log_queue else 0)
        return 2 if self.log_queue else 0

    @_guarded("doStep")
    def _refuse_step_for_binary(self) -> None:
        """Undo the last step, whose outputs the binary found not finite, and say which."""
        mark, end = self._unchecked_step
        self._unchecked_step = None
        try:
            self._check_outputs(lambda: f"t = {end:g}")  # raises, naming the output
            raise SlaveError(f"at t = {end:g}: an output is not finite; step refused")
        except BaseException:
            self._undo(mark)
            raise

    def _publish(self) -> None:
        """Copy the outputs into the block (after every change of the model's state)."""
        block = self._block
        for where, attribute in self._published:
            block[where] = getattr(self, attribute)

    def _pull_scalar_inputs(self) -> None:
        for slot, name in self._scalar_ports["input"]:
            setattr(self, name, float(self._block[slot]))

    # --- what a model implements -----------------------------------------------------------

    def initialize(self) -> None:
        """Build the model from the parameters; raise SlaveError or ValueError to refuse."""
        raise NotImplementedError

    def advance(self, current_time: float, step_size: float) -> None:
        """Advance the model by one communication step (inputs are finite)."""
        raise NotImplementedError

    def internal_state(self) -> dict[str, np.ndarray]:
        """Everything not held in a registered variable that determines the future."""
        raise NotImplementedError

    def restore_internal_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore :meth:`internal_state`; raise SlaveError naming what does not fit
        (the slave then puts back the state it had)."""
        raise NotImplementedError

    def check_inputs(self, current_time: float) -> None:
        """Refuse a step whose real inputs are not finite. A model may override it to
        refuse fewer (only the inputs it uses), never more: it is skipped when every Real
        input is known to be finite."""
        self._check_finite("input", lambda: f"at t = {current_time:g} is not finite; step refused")

    def _check_finite(self, causality: str, suffix: Callable[[], str]) -> None:
        """Raise SlaveError naming the first non-finite Real port of this causality, as
        the block holds it (outputs: after :meth:`_publish`); ``suffix()`` ends the
        message (built only for a failure, not every step)."""
        block = self._block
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

    def checkpoint(self) -> Any:
        """A marker of the model's state for :meth:`rollback` (default: a full copy; a
        model may return something cheaper)."""
        return self.internal_state()

    def rollback(self, mark: Any) -> None:
        self.restore_internal_state(mark)

    # --- FMI calls, guarded ----------------------------------------------------------------

    def _fail(self, where: str, exc: BaseException) -> None:
        self._block[0] = ERROR  # first: the binary must see the refusal whatever follows
        try:
            if isinstance(exc, (SlaveError, ValueError)):
                message = f"{where}: {exc}"
            elif isinstance(exc, (KeyboardInterrupt, SystemExit)):
                message = f"{where}: interrupted ({type(exc).__name__}); the call was refused and changed nothing"
            else:  # a bug: keep the traceback for the log
                message = f"{where}: internal error {exc!r}\n{traceback.format_exc()}"
            self.log(message, Fmi2Status.error)
        except BaseException:  # noqa: BLE001 - a second interrupt while reporting the first
            pass

    @_guarded("setupExperiment")
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.start_time = float(start_time)

    @_guarded("enterInitializationMode")
    def enter_initialization_mode(self):
        self._in_initialization = True

    @property
    def in_initialization_mode(self) -> bool:
        """True between enterInitializationMode and exitInitializationMode, where
        :meth:`initialize` also runs to preview the outputs."""
        return self._in_initialization

    def _refresh_initial_outputs(self, vrs) -> None:
        """In initialisation mode, outputs follow the parameters and inputs set so far
        (FMI 2: a master may read them before exitInitializationMode). A failure here is
        reported by exitInitializationMode."""
        if any(self.vars[vr].causality in (Fmi2Causality.output, Fmi2Causality.calculatedParameter) for vr in vrs):
            try:
                with np.errstate(all="ignore"):
                    self.initialize()
            except Exception:  # noqa: BLE001 - reported at exitInitializationMode
                pass

    def _plan(self, vrs) -> tuple | None:
        """How to serve a request for Real value references: runs of consecutive
        elements of one array, (attribute, start, stop, None), and scalars,
        (None, 0, 0, getter), in the order asked. Cached per request; None if a
        reference is not a Real variable (pythonfmu then reports it)."""
        key = tuple(vrs)
        plan = self._plans.get(key)
        if plan is None:
            runs: list[tuple] = []
            for vr in key:
                if vr in self._elements:
                    attribute, index = self._elements[vr]
                    if runs and runs[-1][0] == attribute and runs[-1][2] == index:
                        runs[-1] = (attribute, runs[-1][1], index + 1, None)
                    else:
                        runs.append((attribute, index, index + 1, None))
                elif vr in self.vars and isinstance(self.vars[vr], Real):
                    runs.append((None, 0, 0, self.vars[vr].getter))
                else:
                    return None
            plan = tuple(runs)
            if len(self._plans) < 256:
                self._plans[key] = plan
        return plan

    @_guarded("getReal", _default_values(0.0))
    def get_real(self, vrs):
        if self._in_initialization:
            self._refresh_initial_outputs(vrs)
        plan = self._plan(vrs)
        if plan is None:
            return super().get_real(vrs)
        # slices of whole runs and plain lists: far cheaper than numpy fancy indexing
        out: list[float] = []
        for attribute, start, stop, getter in plan:
            if getter is None:
                out += getattr(self, attribute)[start:stop].tolist()
            else:
                out.append(float(getter()))
        return out

    @_guarded("setReal")
    def set_real(self, vrs, values):
        plan = self._plan(vrs) if self._writable.issuperset(vrs) else None
        if plan is None:
            return super().set_real(vrs, values)
        position = 0
        for attribute, start, stop, _ in plan:  # only array elements here (see _writable)
            getattr(self, attribute)[start:stop] = values[position:position + stop - start]
            position += stop - start

    @_guarded("getInteger", _default_values(0))
    def get_integer(self, vrs):
        if self._in_initialization:
            self._refresh_initial_outputs(vrs)
        return super().get_integer(vrs)

    @_guarded("getBoolean", _default_values(False))
    def get_boolean(self, vrs):
        if self._in_initialization:
            self._refresh_initial_outputs(vrs)
        return super().get_boolean(vrs)

    @_guarded("getString", _default_values(""))
    def get_string(self, vrs):
        return super().get_string(vrs)

    @_guarded("setInteger")
    def set_integer(self, vrs, values):
        return super().set_integer(vrs, values)

    @_guarded("setBoolean")
    def set_boolean(self, vrs, values):
        return super().set_boolean(vrs, values)

    @_guarded("setString")
    def set_string(self, vrs, values):
        return super().set_string(vrs, values)

    @_guarded("exitInitializationMode")
    def exit_initialization_mode(self):
        self._in_initialization = False  # before initialize(): this run is the real one
        try:
            self.initialize()
            self._publish()
            self._check_outputs(lambda: "initialization")
            self._initialized = True
        except BaseException:
            self._initialized = False
            self._in_initialization = True  # still in initialisation mode: parameters may be corrected
            raise

    @_guarded("doStep", lambda self, *args: False)
    def do_step(self, current_time: float, step_size: float) -> bool:
        return self._step(current_time, step_size)

    def _step(self, current_time: float, step_size: float, inputs_finite: bool = False,
              outputs_checked_after: bool = False) -> bool:
        """One step; raises to refuse it, and then changes nothing. ``inputs_finite``: every
        Real input is known to be finite, so :meth:`check_inputs`, which refuses only
        non-finite ones, would pass and is skipped. ``outputs_checked_after``: the caller
        checks the published outputs and calls :meth:`_refuse_step_for_binary` if one is
        not finite (the FMU binary does, in C)."""
        self._unchecked_step = None
        if not self._initialized:
            raise SlaveError("the FMU was not initialised successfully; no step is possible")
        if self._scalar_ports["input"]:
            self._pull_scalar_inputs()
        if not inputs_finite:
            self.check_inputs(current_time)
        mark = self.checkpoint()
        try:
            self.advance(current_time, step_size)  # numpy's overflow warnings: see _MODEL_CODE
            self._publish()
            if outputs_checked_after:
                self._unchecked_step = (mark, current_time + step_size)
            else:
                self._check_outputs(lambda: f"t = {current_time + step_size:g}")
            if DEFERRED_INTERRUPT.pending and DEFERRED_INTERRUPT.take():
                raise KeyboardInterrupt
        except BaseException:
            self._unchecked_step = None
            self._undo(mark)  # a refused step changes nothing
            raise
        return True

    def _undo(self, mark: Any) -> None:
        try:
            self.rollback(mark)
            self._publish()
        except BaseException:  # noqa: BLE001 - the state is unknown now: no further step
            self._initialized = False
            self._block[0] = ERROR
            self.log("doStep: the refused step could not be rolled back; reset or restore a state", Fmi2Status.error)

    @_guarded("terminate")
    def terminate(self):
        pass

    def _check_outputs(self, when: Callable[[], str]) -> None:
        self._check_finite("output", lambda: f"at {when()}: the model diverged; step refused")

    # --- FMU state -------------------------------------------------------------------------

    def _snapshot(self) -> dict[str, Any]:
        state: dict[str, Any] = {"model": type(self).__name__, "initialized": self._initialized}
        state.update({f"var:{name}": v.getter() for name, v in self._saved_variables.items()})
        if self._initialized:
            state.update({f"internal:{k}": np.array(v, copy=True) for k, v in self.internal_state().items()})
        return state

    @_guarded("getFMUstate", lambda self: {})
    def _get_fmu_state(self) -> dict[str, Any]:
        return self._snapshot()

    @_guarded("setFMUstate")
    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        values, internal, initialized = self._checked_state(state)
        before = self._snapshot()
        try:
            self._apply_state(values, internal, initialized)
        except BaseException:
            self._apply_state(*self._checked_state(before))  # refused as a whole
            raise

    def _checked_state(self, state: Any) -> tuple[dict, dict, bool]:
        """(variable values, internal arrays, initialized) of a state, checked against
        this FMU before anything is applied; SlaveError says what does not fit."""
        if not isinstance(state, dict) or not state:
            raise SlaveError("the FMU state is empty or unreadable (it was not saved successfully)")
        model = str(np.asarray(state.get("model", "")))
        if model != type(self).__name__:
            raise SlaveError(f"the state is one of {model or 'an unknown model'}, not of {type(self).__name__}")
        expected = self._saved_variables
        saved = {k[4:] for k in state if k.startswith("var:")}
        _require_same_names(expected.keys(), saved, "the state does not fit this FMU")
        values = {name: _state_value(var, state[f"var:{name}"]) for name, var in expected.items()}
        internal = {k[9:]: np.asarray(v) for k, v in state.items() if k.startswith("internal:")}
        others = set(state) - {"model", "initialized"} - {f"var:{n}" for n in saved} - {f"internal:{k}" for k in internal}
        if others:
            raise SlaveError(f"the state has entries this FMU does not know: {', '.join(sorted(others)[:5])}")
        initialized = bool(np.asarray(state.get("initialized", False)))
        if initialized != bool(internal):
            raise SlaveError("the state's model state is missing" if initialized else
                             "the state has a model state but says it was not initialised")
        return values, internal, initialized

    def _apply_state(self, values: dict[str, Any], internal: dict, initialized: bool) -> None:
        rebuild = not self._initialized or any(self._by_name[n].getter() != values[n] for n in self._saved_parameters)
        for name, value in values.items():
            self._by_name[name].setter(value)
        self._initialized = initialized
        if initialized:
            if rebuild:  # the model as the restored parameters define it
                self.initialize()
            self._check_internal_state(internal)
            self.restore_internal_state(internal)
            self._publish()

    variable_length_state: frozenset[str] = frozenset()
    """Internal-state entries whose length may differ from the current one (buffers)."""

    def _check_internal_state(self, internal: dict[str, np.ndarray]) -> None:
        """The saved model state has the entries, shapes and kinds of the model's own."""
        template = self.internal_state()
        _require_same_names(template.keys(), internal.keys(), "the state's model state does not fit this FMU")
        for key, current in template.items():
            saved, current = np.asarray(internal[key]), np.asarray(current)
            fits = (saved.ndim == current.ndim) if key in self.variable_length_state else saved.shape == current.shape
            if not fits or saved.dtype.kind not in "biuf":
                raise SlaveError(f"the state's {key} is {saved.dtype} of shape {saved.shape}; this FMU "
                                 f"keeps {current.dtype} of shape {current.shape} there")

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        # numpy's .npz keeps every float bit for bit and loads without pickle; b"" tells
        # the binary that the state could not be serialised.
        try:
            buffer = io.BytesIO()
            np.savez(buffer, **{k: np.asarray(v) for k, v in state.items()})
            return buffer.getvalue() if state else b""
        except BaseException:  # noqa: BLE001
            return b""

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> dict[str, Any]:
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as npz:
                return {k: npz[k] for k in npz.files}
        except BaseException:  # noqa: BLE001 - refused by _set_fmu_state as an empty state
            return {}

    # --- model description -----------------------------------------------------------------

    def to_xml(self, model_options: dict[str, str] = dict()) -> Element:  # noqa: B006 - pythonfmu's signature
        """pythonfmu's model description with units, the capability flags this FMU has,
        and an honest ModelStructure: output dependencies as declared, and the initial
        unknowns FMI 2 requires."""
        root = super().to_xml(model_options)
        cosimulation = root.find("CoSimulation")
        cosimulation.set("maxOutputDerivativeOrder", "0")
        cosimulation.set("providesDirectionalDerivative", "false")
        self._add_units(root)
        structure = root.find("ModelStructure")
        for child in list(structure):
            structure.remove(child)
        index = {v.name: i + 1 for i, v in enumerate(self.vars.values())}
        outputs = [v for v in self.vars.values() if v.causality == Fmi2Causality.output]
        if outputs:
            node = SubElement(structure, "Outputs")
            for v in outputs:
                deps = " ".join(str(index[n]) for n in self._output_dependencies.get(v.name, []))
                SubElement(node, "Unknown", index=str(index[v.name]), dependencies=deps)
        initial_unknowns = [
            v for v in self.vars.values()
            if v.causality == Fmi2Causality.calculatedParameter
            or (v.causality == Fmi2Causality.output and v.initial != Fmi2Initial.exact)
        ]
        if initial_unknowns:
            node = SubElement(structure, "InitialUnknowns")
            for v in initial_unknowns:  # no 'dependencies': they may depend on every known
                SubElement(node, "Unknown", index=str(index[v.name]))
        return root

    def _add_units(self, root: Element) -> None:
        """UnitDefinitions (after CoSimulation, as the schema orders them) and each Real's unit."""
        used = sorted(set(self._units.values()))
        definitions = Element("UnitDefinitions")
        for unit in used:
            SubElement(SubElement(definitions, "Unit", name=unit), "BaseUnit",
                       {k: str(v) for k, v in SI_UNITS[unit].items()})
        position = list(root).index(root.find("CoSimulation")) + 1
        root.insert(position, definitions)
        for scalar in root.find("ModelVariables"):
            unit = self._units.get(scalar.get("name"))
            if unit is not None:
                scalar.find("Real").set("unit", unit)


def _merged_runs(runs: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Adjacent [start, stop) runs joined: [(1, 5), (5, 9), (12, 13)] -> [(1, 9), (12, 13)]."""
    merged: list[tuple[int, int]] = []
    for start, stop in sorted(runs):
        if merged and merged[-1][1] == start:
            merged[-1] = (merged[-1][0], stop)
        else:
            merged.append((start, stop))
    return merged


def _require_same_names(expected, saved, what: str) -> None:
    """Raise SlaveError ``what: missing a, b; unknown c`` unless both name sets agree."""
    missing, unknown = sorted(set(expected) - set(saved)), sorted(set(saved) - set(expected))
    if missing or unknown:
        raise SlaveError(f"{what}: " + "; ".join(
            f"{label} {', '.join(names[:5])}{' ...' if len(names) > 5 else ''}"
            for label, names in (("missing", missing), ("unknown", unknown)) if names))


def _state_value(var: Any, value: Any) -> Any:
    """A saved variable's value, checked to be one scalar of the variable's type."""
    array = np.asarray(value)
    if array.shape != ():
        raise SlaveError(f"the state's value of {var.name} has shape {array.shape}, not a scalar")
    item = array.item()
    kinds = {Real: (float, int), Integer: (int,), Boolean: (bool, int), String: (str,)}[type(var)]
    if not isinstance(item, kinds) or (type(var) is not Boolean and isinstance(item, bool)):
        raise SlaveError(f"the state's value of {var.name} is {item!r}, not a {type(var).__name__}")
    return item
