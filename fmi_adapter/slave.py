"""A pythonfmu slave base class that never lets an exception escape.

pythonfmu turns a Python exception into fmi2Fatal and leaves the host process unsafe,
and it can report nothing between fmi2Discard and fmi2Fatal. :class:`GuardedSlave`
therefore catches everything, logs it through the FMI logger, and sets the Integer
variable ``fmi_status`` (value reference 0). The FMU's binary (``status_shim.c``)
reads that flag after the calls that can fail and returns fmi2Error where it says so.

It also provides what every model FMU here needs and pythonfmu does not: array ports
(``name[i]``, 1-based), a check that inputs are finite before a step and outputs after
it, the whole internal state in FMI get/set state and serialisation, and an honest
ModelStructure (output dependencies and initial unknowns).

A model subclasses it and implements :meth:`initialize`, :meth:`advance`,
:meth:`internal_state` and :meth:`restore_internal_state`.
"""
from __future__ import annotations

import io
import json
import math
import sys
import traceback
from pathlib import Path
from typing import Any, Callable, Sequence
from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status
from pythonfmu.variables import Boolean

STATUS_VALUE_REFERENCE = 0
"""``fmi_status`` is registered first, so pythonfmu gives it value reference 0."""

OK, DISCARD, ERROR = int(Fmi2Status.ok), int(Fmi2Status.discard), int(Fmi2Status.error)

_KINDS = {"real": Real, "integer": Integer, "boolean": Boolean, "string": String}
_CAUSALITY = {c.name: c for c in Fmi2Causality}
_VARIABILITY = {v.name: v for v in Fmi2Variability}


BUILD_CONFIG = "rijke_build.json"
"""Build options the builder writes into an FMU's resources folder."""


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


def _element_order(name: str) -> int:
    """Index of an array element name ``x[i]`` (0 for a scalar)."""
    return int(name[name.index("[") + 1:-1]) if name.endswith("]") else 0


class GuardedSlave(Fmi2Slave):
    """Base class of the project's FMUs (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # pythonfmu puts the resources folder at the front of sys.path once per instance;
        # keep one entry, or sys.path (and every later import) grows with each instance.
        if self.resources is not None:
            while sys.path.count(self.resources) > 1:
                sys.path.remove(self.resources)
        self.fmi_status = OK
        self.register_variable(
            Integer(
                "fmi_status",
                causality=Fmi2Causality.local,
                variability=Fmi2Variability.discrete,
                description="Status of the last FMI call as the slave saw it "
                "(0 ok, 2 discard, 3 error); read by the FMU's binary to report fmi2Error",
            )
        )
        self._initialized = False
        self._in_initialization = False
        self._output_dependencies: dict[str, list[str]] = {}
        # Real inputs and outputs to check for finite values: scalars by getter, arrays whole
        self._real_inputs: list[tuple[str, Callable[[], float]]] = []
        self._real_outputs: list[tuple[str, Callable[[], float]]] = []
        self._array_inputs: list[tuple[str, str]] = []  # (port name, attribute)
        self._array_outputs: list[tuple[str, str]] = []
        self._elements: dict[int, tuple[str, int]] = {}  # value reference -> (attribute, index)
        self._writable: set[int] = set()  # the elements of input and parameter arrays
        self._plans: dict[tuple, tuple] = {}  # get/set plans per requested value references

    # --- declaring variables ---------------------------------------------------------------

    def add_variable(
        self,
        name: str,
        kind: str,
        causality: str,
        description: str,
        getter: Callable[[], Any],
        setter: Callable[[Any], None] | None = None,
        variability: str | None = None,
    ) -> None:
        """Register one scalar variable.

        kind: real | integer | boolean | string. causality: parameter | input | output |
        calculatedParameter | local. variability defaults to fixed for parameters,
        discrete for non-real variables and continuous otherwise (pythonfmu's own default
        for Integer/Boolean, continuous, is illegal).
        """
        if variability is None:
            if causality in ("parameter", "calculatedParameter"):
                variability = "fixed"
            else:
                variability = "continuous" if kind == "real" else "discrete"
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

    def _track_finite(self, name: str, kind: str, causality: str, getter) -> None:
        if kind == "real" and causality == "input":
            self._real_inputs.append((name, getter))
        if kind == "real" and causality == "output":
            self._real_outputs.append((name, getter))

    def add_scalar(self, name: str, kind: str, causality: str, description: str, **options) -> None:
        """Register the attribute ``self.<name>`` as a scalar variable."""
        setter = None if causality in ("output", "calculatedParameter") else (lambda v: setattr(self, name, v))
        getter = lambda: getattr(self, name)  # noqa: E731
        self.add_variable(name, kind, causality, description, getter, setter, **options)
        self._track_finite(name, kind, causality, getter)

    def add_array(
        self,
        name: str,
        size: int,
        causality: str,
        description: Callable[[int], str],
        attribute: str | None = None,
        **options,
    ) -> list[str]:
        """Register ``self.<attribute>`` (a float array of ``size``) as ``name[1]..name[size]``.

        ``description(i)`` gives the text of element i (1-based). The attribute is looked
        up at every access, so the model may replace the array. Returns the names.
        """
        attribute = attribute or name
        names = []
        for i in range(size):
            var_name = f"{name}[{i + 1}]"

            def getter(i=i):
                return float(getattr(self, attribute)[i])

            def setter(value, i=i):
                getattr(self, attribute)[i] = value

            writable = causality not in ("output", "calculatedParameter")
            self.add_variable(var_name, "real", causality, description(i + 1), getter,
                              setter if writable else None, **options)
            self._elements[len(self.vars) - 1] = (attribute, i)
            if writable:
                self._writable.add(len(self.vars) - 1)
            names.append(var_name)
        if causality == "input":
            self._array_inputs.append((name, attribute))
        elif causality == "output":
            self._array_outputs.append((name, attribute))
        return names

    def declare_dependencies(self, outputs: Sequence[str], inputs: Sequence[str]) -> None:
        """State that ``outputs`` depend directly on ``inputs`` (FMI ModelStructure).
        Outputs not declared depend on no input directly."""
        for out in outputs:
            self._output_dependencies[out] = list(inputs)

    def apply_build_defaults(self) -> None:
        """Give parameters the start values baked in at build time (``defaults`` of the
        build configuration; arrays by element name ``x[i]`` or whole). Call at the end of
        ``__init__``, after every variable is registered."""
        by_name = {v.name: v for v in self.vars.values()}
        for name, value in read_build_config(self.resources).get("defaults", {}).items():
            names = [name] if name in by_name else [n for n in by_name if n.startswith(name + "[")]
            if not names:
                raise SlaveError(f"build default {name!r} is not a variable of this FMU")
            values = value if isinstance(value, list) else [value] * len(names)
            if len(values) != len(names):
                raise SlaveError(f"build default {name!r} needs {len(names)} values, got {len(values)}")
            for n, v in zip(sorted(names, key=_element_order), values):
                if by_name[n].setter is None or by_name[n].causality != Fmi2Causality.parameter:
                    raise SlaveError(f"build default {n!r} is not a parameter")
                by_name[n].setter(v)

    def warn(self, message: str) -> None:
        """Log a warning through the FMI logger."""
        self.log(message, Fmi2Status.warning)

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
        raise NotImplementedError

    def check_inputs(self, current_time: float) -> None:
        """Refuse a step whose real inputs are not finite; a model may override."""
        self._check_finite(self._real_inputs, self._array_inputs, "input",
                           lambda: f"at t = {current_time:g} is not finite; step refused")

    def _check_finite(self, scalars, arrays, kind: str, suffix: Callable[[], str]) -> None:
        """Raise SlaveError naming the first non-finite value; ``suffix()`` ends the
        message (a callable: the text is built only for a failure, not every step)."""
        # One sum over everything first (a few values: Python floats beat numpy here); a
        # non-finite sum, or an overflow of the sum, sends us to the loops that name it.
        values = [g() for _, g in scalars]
        for _, attribute in arrays:
            values += getattr(self, attribute).tolist()
        if math.isfinite(sum(values)):
            return
        for name, attribute in arrays:
            array = getattr(self, attribute)
            if not np.isfinite(array).all():
                i = int(np.argmin(np.isfinite(array)))
                raise SlaveError(f"{kind} {name}[{i + 1}] = {float(array[i])!r} {suffix()}")
        for name, getter in scalars:
            value = getter()
            if not math.isfinite(value):
                raise SlaveError(f"{kind} {name} = {value!r} {suffix()}")

    def checkpoint(self) -> Any:
        """A marker of the model's state for :meth:`rollback` (default: a full copy; a
        model may return something cheaper)."""
        return self.internal_state()

    def rollback(self, mark: Any) -> None:
        self.restore_internal_state(mark)

    # --- FMI calls, guarded ----------------------------------------------------------------

    def _fail(self, where: str, exc: BaseException) -> None:
        if isinstance(exc, (SlaveError, ValueError)):
            message = f"{where}: {exc}"
        else:  # a bug: keep the traceback for the log
            message = f"{where}: internal error {exc!r}\n{traceback.format_exc()}"
        self.fmi_status = ERROR
        self.log(message, Fmi2Status.error)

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
        (None, 0, 0, getter), in the order asked. Cached per request (a master asks for
        the same value references every step); None if a reference is not a Real
        variable (pythonfmu then reports it)."""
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

    def get_real(self, vrs):
        if self._in_initialization:
            self._refresh_initial_outputs(vrs)
        plan = self._plan(vrs)
        if plan is None:
            return super().get_real(vrs)
        # slices of whole runs and plain lists: far cheaper than numpy fancy indexing
        # for the few values of a step
        out: list[float] = []
        for attribute, start, stop, getter in plan:
            if getter is None:
                out += getattr(self, attribute)[start:stop].tolist()
            else:
                out.append(float(getter()))
        return out

    def set_real(self, vrs, values):
        plan = self._plan(vrs) if self._writable.issuperset(vrs) else None
        if plan is None:
            return super().set_real(vrs, values)
        position = 0
        for attribute, start, stop, _ in plan:  # only array elements here (see _writable)
            getattr(self, attribute)[start:stop] = values[position:position + stop - start]
            position += stop - start

    def get_integer(self, vrs):
        if self._in_initialization:
            self._refresh_initial_outputs(vrs)
        return super().get_integer(vrs)

    def get_boolean(self, vrs):
        if self._in_initialization:
            self._refresh_initial_outputs(vrs)
        return super().get_boolean(vrs)

    def exit_initialization_mode(self):
        self._in_initialization = False  # before initialize(): this run is the real one
        self.fmi_status = OK
        try:
            self.initialize()
            self._check_outputs(lambda: "initialization")
            self._initialized = True
        except Exception as exc:  # noqa: BLE001 - nothing may escape a slave
            self._initialized = False
            self._fail("exitInitializationMode", exc)

    def do_step(self, current_time: float, step_size: float) -> bool:
        self.fmi_status = OK
        if not self._initialized:
            self._fail("doStep", SlaveError("the FMU was not initialised successfully; no step is possible"))
            return False
        mark = None
        try:
            self.check_inputs(current_time)
            mark = self.checkpoint()
            with np.errstate(all="ignore"):  # overflow is reported by _check_outputs instead
                self.advance(current_time, step_size)
            self._check_outputs(lambda: f"t = {current_time + step_size:g}")
            return True
        except Exception as exc:  # noqa: BLE001 - nothing may escape a slave
            if mark is not None:
                self.rollback(mark)  # a refused step changes nothing
            self._fail("doStep", exc)
            return False

    def _check_outputs(self, when: Callable[[], str]) -> None:
        self._check_finite(self._real_outputs, self._array_outputs, "output",
                           lambda: f"at {when()}: the model diverged; step refused")

    # --- FMU state -------------------------------------------------------------------------

    def _get_fmu_state(self) -> dict[str, Any]:
        self.fmi_status = OK
        try:
            state = {
                f"var:{v.name}": v.getter()
                for v in self.vars.values()
                if v.setter is not None and v.name != "fmi_status"
            }
            state.update({f"internal:{k}": np.array(v, copy=True) for k, v in self.internal_state().items()})
            state["initialized"] = self._initialized
            return state
        except Exception as exc:  # noqa: BLE001
            self._fail("getFMUstate", exc)
            return {}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        self.fmi_status = OK
        try:
            if not state:
                raise SlaveError("the FMU state is empty (it was not saved successfully)")
            by_name = {v.name: v for v in self.vars.values()}
            for key, value in state.items():
                if key.startswith("var:"):
                    by_name[key[4:]].setter(value.item() if isinstance(value, np.ndarray) else value)
            self._initialized = bool(state["initialized"])
            internal = {k[9:]: v for k, v in state.items() if k.startswith("internal:")}
            if internal:
                self.restore_internal_state(internal)
        except Exception as exc:  # noqa: BLE001
            self._fail("setFMUstate", exc)

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        # numpy's .npz keeps every float bit for bit and loads without pickle.
        buffer = io.BytesIO()
        np.savez(buffer, **{k: np.asarray(v) for k, v in state.items()})
        return buffer.getvalue()

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> dict[str, Any]:
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as npz:
                return {k: npz[k] for k in npz.files}
        except Exception:  # noqa: BLE001 - reported by _set_fmu_state as an empty state
            return {}

    # --- model description -----------------------------------------------------------------

    def to_xml(self, model_options: dict[str, str] = dict()) -> Element:  # noqa: B006 - pythonfmu's signature
        """pythonfmu's model description with an honest ModelStructure: output
        dependencies as declared, and the initial unknowns FMI 2 requires."""
        root = super().to_xml(model_options)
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
