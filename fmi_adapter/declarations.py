"""The variables a model declares, beyond what the FMI library's registry keeps: each
variable's kind and size, each Real's unit, which value references hold which part of
which array attribute, which are writable, which output arrays the model writes in
place, and the outputs' direct dependencies. Also how a get or set of Real value
references is served from the array attributes. No FMI version here: the same for the
FMI 2.0 glue (an array is one scalar variable per element) and the FMI 3.0 glue (an
array is one variable)."""
from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

KINDS = ("real", "integer", "boolean", "string")
"""The kinds of variable a model declares (FMI 2.0 Real/Integer/Boolean/String, FMI 3.0
Float64/Int32/Boolean/String)."""

KIND_OF_TYPE = {"Real": "real", "Float64": "real", "Integer": "integer", "Int32": "integer",
                "Boolean": "boolean", "String": "string"}
"""A model description's type name (FMI 2.0 or 3.0) -> the kind it declares."""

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

_PLAN_CACHE = 256
"""How many distinct get/set requests keep their plan (a master asks for the same few)."""


class VariableSpec(NamedTuple):
    """One variable as a model declares it, for the FMI glue to register (size 0: a scalar)."""

    name: str
    kind: str
    causality: str
    variability: str
    description: str
    getter: Callable[[], Any]
    setter: Callable[[Any], None] | None
    unit: str | None
    size: int


class ArrayPort(NamedTuple):
    """An array the model declared: its attribute, its value references (one per element
    in FMI 2.0, one in all in FMI 3.0), its causality and its number of elements."""

    attribute: str
    vrs: list[int]
    causality: str
    size: int


class Declarations:
    """What :class:`GuardedSlave` records as a model declares its variables.

    Attributes:
        units: Real variable name -> unit (a key of :data:`SI_UNITS`).
        kinds, sizes: value reference -> kind (:data:`KINDS`), number of values (1 for scalars).
        elements: value reference -> (array attribute, start, stop) of what it holds of an array.
        writable: the value references of input and parameter array elements.
        arrays: array port name -> :class:`ArrayPort`.
        in_place: output arrays the model writes in the shared block itself.
        output_dependencies: output name -> the inputs it depends on directly.
    """

    def __init__(self) -> None:
        self.units: dict[str, str] = {}
        self.kinds: dict[int, str] = {}
        self.sizes: dict[int, int] = {}
        self.elements: dict[int, tuple[str, int, int]] = {}
        self.writable: set[int] = set()
        self.arrays: dict[str, ArrayPort] = {}
        self.in_place: set[str] = set()
        self.output_dependencies: dict[str, list[str]] = {}
        self._plans: dict[tuple, tuple] = {}

    def variable(self, name: str, kind: str, causality: str, description: str, getter: Callable[[], Any],
                 setter: Callable[[Any], None] | None = None, variability: str | None = None,
                 unit: str | None = None, size: int = 0) -> VariableSpec:
        """A variable with its defaults filled in (see :meth:`VariablesModel.add_variable`)."""
        if kind not in KINDS:
            raise ValueError(f"kind {kind!r} of {name} is not one of {', '.join(KINDS)}")
        if variability is None:
            if causality in ("parameter", "calculatedParameter"):
                variability = "fixed"
            else:
                variability = "continuous" if kind == "real" else "discrete"
        if kind == "real":
            unit = unit or "1"
            if unit not in SI_UNITS:
                raise ValueError(f"unit {unit!r} of {name} is not one of {', '.join(SI_UNITS)}")
            self.units[name] = unit
        return VariableSpec(name, kind, causality, variability, description, getter, setter, unit, size)

    def registered(self, vr: int, spec: VariableSpec) -> None:
        """The glue registered ``spec`` under value reference ``vr``."""
        self.kinds[vr] = spec.kind
        self.sizes[vr] = max(spec.size, 1)

    def element(self, vr: int, attribute: str, start: int, stop: int, writable: bool) -> None:
        """Value reference ``vr`` holds elements ``start:stop`` of the array attribute ``attribute``."""
        self.elements[vr] = (attribute, start, stop)
        if writable:
            self.writable.add(vr)

    def array(self, name: str, attribute: str, vrs: list[int], causality: str, size: int, in_place: bool) -> None:
        self.arrays[name] = ArrayPort(attribute, vrs, causality, size)
        if in_place:
            self.in_place.add(name)

    def depends(self, outputs: Sequence[str], inputs: Sequence[str]) -> None:
        for out in outputs:
            self.output_dependencies[out] = list(inputs)

    def plan(self, vrs, variables: dict) -> tuple | None:
        """How to serve a request for Real value references: runs of consecutive
        elements of one array, (attribute, start, stop, None), and scalars,
        (None, 0, 0, getter), in the order asked. Cached per request; None if a
        reference is not a Real variable (the FMI library then reports it)."""
        key = tuple(vrs)
        plan = self._plans.get(key)
        if plan is None:
            runs: list[tuple] = []
            for vr in key:
                if vr in self.elements:
                    attribute, start, stop = self.elements[vr]
                    if runs and runs[-1][0] == attribute and runs[-1][2] == start:
                        runs[-1] = (attribute, runs[-1][1], stop, None)
                    else:
                        runs.append((attribute, start, stop, None))
                elif self.kinds.get(vr) == "real":
                    runs.append((None, 0, 0, variables[vr].getter))
                else:
                    return None
            plan = tuple(runs)
            if len(self._plans) < _PLAN_CACHE:
                self._plans[key] = plan
        return plan
