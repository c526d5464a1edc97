"""A pythonfmu slave whose variables are declared and served as this project's FMUs
need: scalars and array ports (``name[i]``, 1-based) with units and dependencies, start
values baked in at build time, Real gets and sets served from the array attributes, and
the model description completed (model_description.py). Every value access is guarded
(guard.py). :class:`GuardedSlave` (slave.py) adds the life cycle on top.
"""
from __future__ import annotations

from typing import Any, Callable, Sequence
from xml.etree.ElementTree import Element

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave
from pythonfmu.enums import Fmi2Status

from . import model_description
from .build_config import read_build_config
from .declarations import Declarations
from .guard import SlaveError, default_values, guarded
from .names import element_name, expand


class VariablesSlave(Fmi2Slave):
    """Declaring and serving variables (see the module docstring). The subclass lays
    out the ports' block (``_ports``, port_block.py) and ``_by_name`` once the model
    has declared its variables, and implements :meth:`initialize`."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._declared = Declarations()
        self._in_initialization = False

    def initialize(self) -> None:
        """Build the model from the parameters; raise SlaveError or ValueError to refuse."""
        raise NotImplementedError

    # --- declaring (called by the model's declare) ------------------------------------------

    def declare(self) -> None:
        """Register the model's variables (called once by ``__init__``)."""
        raise NotImplementedError

    def add_variable(self, name: str, kind: str, causality: str, description: str, getter: Callable[[], Any],
                     setter: Callable[[Any], None] | None = None, variability: str | None = None,
                     unit: str | None = None) -> None:
        """Register one scalar variable.

        kind: real | integer | boolean | string. causality: parameter | input | output |
        calculatedParameter | local. variability defaults to fixed for parameters,
        discrete for non-real variables and continuous otherwise (pythonfmu's own default
        for Integer/Boolean, continuous, is illegal). unit: a key of SI_UNITS
        (declarations.py); Real variables default to "1" (nondimensional).
        """
        var = self._declared.variable(name, kind, causality, description, getter, setter, variability, unit)
        self.register_variable(var, nested=False)

    def add_scalar(self, name: str, kind: str, causality: str, description: str, **options) -> None:
        """Register the attribute ``self.<name>`` as a scalar variable."""
        setter = None if causality in ("output", "calculatedParameter") else (lambda v: setattr(self, name, v))
        getter = lambda: getattr(self, name)  # noqa: E731
        self.add_variable(name, kind, causality, description, getter, setter, **options)

    def add_array(self, name: str, size: int, causality: str, description: Callable[[int], str],
                  attribute: str | None = None, in_place: bool = False, **options) -> list[str]:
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
            def getter(i=i):
                return float(getattr(self, attribute)[i])

            def setter(value, i=i):
                getattr(self, attribute)[i] = value

            names.append(element_name(name, i + 1))
            self.add_variable(names[-1], "real", causality, description(i + 1), getter,
                              setter if writable else None, **options)
            vrs.append(len(self.vars) - 1)
            self._declared.element(vrs[-1], attribute, i, writable)
        self._declared.array(name, attribute, vrs, causality, in_place)
        return names

    def port_view(self, *names: str) -> np.ndarray:
        """One writable view of the shared block over the array ports ``names``, which
        must lie there one after another in this order (value-reference order), so that
        a model can compute several outputs declared ``in_place`` with one product."""
        return self._ports.view(names)

    def declare_dependencies(self, outputs: Sequence[str], inputs: Sequence[str]) -> None:
        """State that ``outputs`` depend directly on ``inputs`` (FMI ModelStructure).
        Outputs not declared depend on no input directly."""
        self._declared.depends(outputs, inputs)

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

    # --- serving values ---------------------------------------------------------------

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

    @guarded("getReal", default_values(0.0))
    def get_real(self, vrs):
        if self._in_initialization:
            self._refresh_initial_outputs(vrs)
        plan = self._declared.plan(vrs, self.vars)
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

    @guarded("setReal")
    def set_real(self, vrs, values):
        plan = self._declared.plan(vrs, self.vars) if self._declared.writable.issuperset(vrs) else None
        if plan is None:
            return super().set_real(vrs, values)
        position = 0
        for attribute, start, stop, _ in plan:  # only array elements here (see Declarations.writable)
            getattr(self, attribute)[start:stop] = values[position:position + stop - start]
            position += stop - start

    @guarded("getInteger", default_values(0))
    def get_integer(self, vrs):
        if self._in_initialization:
            self._refresh_initial_outputs(vrs)
        return super().get_integer(vrs)

    @guarded("getBoolean", default_values(False))
    def get_boolean(self, vrs):
        if self._in_initialization:
            self._refresh_initial_outputs(vrs)
        return super().get_boolean(vrs)

    @guarded("getString", default_values(""))
    def get_string(self, vrs):
        return super().get_string(vrs)

    @guarded("setInteger")
    def set_integer(self, vrs, values):
        return super().set_integer(vrs, values)

    @guarded("setBoolean")
    def set_boolean(self, vrs, values):
        return super().set_boolean(vrs, values)

    @guarded("setString")
    def set_string(self, vrs, values):
        return super().set_string(vrs, values)

    # --- model description ---------------------------------------------------------------

    def to_xml(self, model_options: dict[str, str] = dict()) -> Element:  # noqa: B006 - pythonfmu's signature
        """pythonfmu's model description, completed (model_description.py)."""
        return model_description.complete(super().to_xml(model_options), list(self.vars.values()), self._declared)
