"""Declaring and serving variables as this project's FMUs need: scalars and array ports
with units and dependencies, start values baked in at build time, Real gets and sets
served from the array attributes. No FMI version here: the glue of a version (fmi2.py,
fmi3.py) turns each declared variable into its library's variable (an FMI 2.0 array is
one scalar per element, ``name[i]``, 1-based; an FMI 3.0 array is one variable) and
calls :meth:`VariablesModel._get_reals` / :meth:`_set_reals` from its get/set entry
points. :class:`GuardedSlave` (slave.py) adds the life cycle on top.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .build_config import read_build_config
from .declarations import Declarations
from .guard import SlaveError
from .names import element_index, element_name, is_element_of


class VariablesModel:
    """Declaring and serving variables (see the module docstring). The subclass lays
    out the ports' block (``_ports``, port_block.py) and ``_by_name`` once the model
    has declared its variables, and implements :meth:`initialize`. The FMI glue comes
    after it in the class's bases (so it defines nothing the glue provides) and gives
    ``vars``, ``log``, ``resources``, ``STATUS`` (the version's status enumeration),
    ``elementwise_arrays`` (an array is one scalar variable per element, FMI 2.0, or
    one array variable, FMI 3.0), ``_register(spec) -> value reference``,
    ``DEFAULT_EXPERIMENT`` (the library's class) and ``BINARY_FOLDER`` (where its FMUs
    keep the Linux binary)."""

    if TYPE_CHECKING:  # what the glue and the subclass provide (see above), for the type checker
        from .port_block import PortBlock

        vars: dict[int, Any]
        resources: str | None
        log_queue: list[Any]
        STATUS: Any
        elementwise_arrays: bool
        DEFAULT_EXPERIMENT: Any
        BINARY_FOLDER: str
        _ports: PortBlock
        _by_name: dict[str, Any]

        def log(self, msg: str, status: Any = ..., category: str | None = ..., debug: bool = ...) -> None: ...

        def _register(self, spec: Any) -> int: ...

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
                     unit: str | None = None, size: int = 0) -> int:
        """Register one variable; returns its value reference.

        kind: real | integer | boolean | string. causality: parameter | input | output |
        calculatedParameter | local. variability defaults to fixed for parameters,
        discrete for non-real variables and continuous otherwise (pythonfmu's own default
        for Integer/Boolean, continuous, is illegal). unit: a key of SI_UNITS
        (declarations.py); Real variables default to "1" (nondimensional). size: 0 for
        a scalar, else the length of a Real array variable (FMI 3.0 only), whose getter
        returns a list and whose setter takes one.
        """
        spec = self._declared.variable(name, kind, causality, description, getter, setter, variability, unit, size)
        vr = self._register(spec)
        self._declared.registered(vr, spec)
        return vr

    def add_scalar(self, name: str, kind: str, causality: str, description: str, **options) -> None:
        """Register the attribute ``self.<name>`` as a scalar variable."""
        setter = None if causality in ("output", "calculatedParameter") else (lambda v: setattr(self, name, v))
        getter = lambda: getattr(self, name)  # noqa: E731
        self.add_variable(name, kind, causality, description, getter, setter, **options)

    def add_array(self, name: str, size: int, causality: str, description: Callable[[int], str],
                  attribute: str | None = None, in_place: bool = False, **options) -> list[str]:
        """Register ``self.<attribute>`` (a float array of ``size``) as the array port ``name``:
        ``name[1]..name[size]`` in FMI 2.0, one variable ``name`` of that size in FMI 3.0.

        ``description(i)`` gives the text of element i (1-based; an FMI 3.0 array's
        description is ``description("i")``, the element's text with its index written i). Outputs and parameters are
        looked up at every access, so the model may replace those arrays; an input array
        becomes a view into the shared block and must be written in place. ``in_place``
        makes an output array such a view too: the model writes it in place (see
        :meth:`port_view`), so publishing has nothing to copy; the model must then not
        keep the array as a rollback mark (the next step overwrites it).
        Returns the element names (``name[i]``: how the master and results name them in
        both versions).
        """
        if in_place and causality != "output":
            raise ValueError(f"{name}: in_place is for output arrays ({causality} arrays are never copied)")
        attribute = attribute or name
        writable = causality not in ("output", "calculatedParameter")
        if self.elementwise_arrays:
            vrs = [self._add_element(name, attribute, i, causality, description(i + 1), writable, options)
                   for i in range(size)]
        else:
            vrs = [self._add_whole_array(name, attribute, size, causality, description, writable, options)]
        self._declared.array(name, attribute, vrs, causality, size, in_place)
        return [element_name(name, i) for i in range(1, size + 1)]

    def _add_element(self, name: str, attribute: str, i: int, causality: str, text: str, writable: bool,
                     options: dict) -> int:
        def getter():
            return float(getattr(self, attribute)[i])

        def setter(value):
            getattr(self, attribute)[i] = value

        vr = self.add_variable(element_name(name, i + 1), "real", causality, text, getter,
                               setter if writable else None, **options)
        self._declared.element(vr, attribute, i, i + 1, writable)
        return vr

    def _add_whole_array(self, name: str, attribute: str, size: int, causality: str,
                         description: Callable[[int], str], writable: bool, options: dict) -> int:
        def getter():
            return getattr(self, attribute).tolist()

        def setter(values):
            if len(values) != size:
                raise SlaveError(f"{name} takes {size} values, got {len(values)}")
            getattr(self, attribute)[:] = values  # in place: input arrays are views into the block

        text = description("i")  # type: ignore[arg-type]  # the texts only format the index
        vr = self.add_variable(name, "real", causality, text, getter, setter if writable else None,
                               size=size, **options)
        self._declared.element(vr, attribute, 0, size, writable)
        return vr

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
        for name, value in read_build_config(self.resources).get("defaults", {}).items():
            self._apply_build_default(name, value)

    def _apply_build_default(self, name: str, value: Any) -> None:
        target = self._array_target(name)
        if target is not None:  # an array port, or one element of it
            attribute, start, stop, port = target
            values = value if isinstance(value, list) else [value] * (stop - start)
            if len(values) != stop - start:
                raise SlaveError(f"build default {name!r} needs {stop - start} values, got {len(values)}")
            if port.causality != "parameter":
                raise SlaveError(f"build default {name!r} is not a parameter")
            getattr(self, attribute)[start:stop] = values
            return
        var = self._by_name.get(name)
        if var is None:
            raise SlaveError(f"build default {name!r} is not a variable of this FMU")
        if var.setter is None or var.causality.name != "parameter" or isinstance(value, list):
            raise SlaveError(f"build default {name!r} is not a scalar parameter")
        var.setter(value)

    def _array_target(self, name: str) -> tuple | None:
        """(attribute, start, stop, port) if ``name`` is an array port or its element ``port[i]``."""
        index = element_index(name)
        for port_name, port in self._declared.arrays.items():
            if name == port_name:
                return port.attribute, 0, port.size, port
            if 0 < index <= port.size and is_element_of(name, port_name):
                return port.attribute, index - 1, index, port
        return None

    def warn(self, message: str) -> None:
        """Log a warning through the FMI logger."""
        self.log(message, self.STATUS.warning)

    # --- serving values (called by the glue's get/set entry points, which guard them) ----

    def _refresh_initial_outputs(self, vrs) -> None:
        """In initialisation mode, outputs follow the parameters and inputs set so far
        (FMI: a master may read them before exitInitializationMode). A failure here is
        reported by exitInitializationMode."""
        if self._in_initialization and any(
                self.vars[vr].causality.name in ("output", "calculatedParameter") for vr in vrs if vr in self.vars):
            try:
                with np.errstate(all="ignore"):
                    self.initialize()
            except Exception:  # noqa: BLE001 - reported at exitInitializationMode
                pass

    def _get_reals(self, vrs) -> list[float] | None:
        """The values of Real value references, or None if one is not Real (the library
        then reports it)."""
        self._refresh_initial_outputs(vrs)
        plan = self._declared.plan(vrs, self.vars)
        if plan is None:
            return None
        # slices of whole runs and plain lists: far cheaper than numpy fancy indexing
        out: list[float] = []
        for attribute, start, stop, getter in plan:
            if getter is None:
                out += getattr(self, attribute)[start:stop].tolist()
            else:
                out.append(float(getter()))
        return out

    def _set_reals(self, vrs, values) -> bool:
        """Write array elements; False if a reference is not an array element (the library
        then sets it)."""
        plan = self._declared.plan(vrs, self.vars) if self._declared.writable.issuperset(vrs) else None
        if plan is None:
            return False
        needed = sum(stop - start for _, start, stop, _ in plan)
        if len(values) != needed:
            raise SlaveError(f"{needed} values needed for these value references, got {len(values)}")
        position = 0
        for attribute, start, stop, _ in plan:  # only array elements here (see Declarations.writable)
            getattr(self, attribute)[start:stop] = values[position:position + stop - start]
            position += stop - start
        return True
