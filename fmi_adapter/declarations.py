"""The variables a model declares, beyond what pythonfmu's registry keeps: each Real's
unit, which value references are elements of which array attribute, which are writable,
which output arrays the model writes in place, and the outputs' direct dependencies.
Also how a get or set of Real value references is served from the array attributes."""
from __future__ import annotations

from typing import Any, Callable, Sequence

from pythonfmu import Fmi2Causality, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial
from pythonfmu.variables import Boolean

KINDS = {"real": Real, "integer": Integer, "boolean": Boolean, "string": String}
_CAUSALITY = {c.name: c for c in Fmi2Causality}
_VARIABILITY = {v.name: v for v in Fmi2Variability}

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


class Declarations:
    """What :class:`GuardedSlave` records as a model declares its variables.

    Attributes:
        units: Real variable name -> unit (a key of :data:`SI_UNITS`).
        elements: value reference -> (array attribute, index) of array elements.
        writable: the value references of input and parameter array elements.
        arrays: array port name -> (attribute, value references, causality).
        in_place: output arrays the model writes in the shared block itself.
        output_dependencies: output name -> the inputs it depends on directly.
    """

    def __init__(self) -> None:
        self.units: dict[str, str] = {}
        self.elements: dict[int, tuple[str, int]] = {}
        self.writable: set[int] = set()
        self.arrays: dict[str, tuple[str, list[int], str]] = {}
        self.in_place: set[str] = set()
        self.output_dependencies: dict[str, list[str]] = {}
        self._plans: dict[tuple, tuple] = {}

    def variable(self, name: str, kind: str, causality: str, description: str, getter: Callable[[], Any],
                 setter: Callable[[Any], None] | None = None, variability: str | None = None,
                 unit: str | None = None):
        """A pythonfmu variable (see :meth:`GuardedSlave.add_variable` for the arguments)."""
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
        initial = Fmi2Initial.calculated if causality == "calculatedParameter" else None
        return KINDS[kind](name, causality=_CAUSALITY[causality], variability=_VARIABILITY[variability],
                           description=description, initial=initial, getter=getter, setter=setter)

    def element(self, vr: int, attribute: str, index: int, writable: bool) -> None:
        """Value reference ``vr`` is element ``index`` of the array attribute ``attribute``."""
        self.elements[vr] = (attribute, index)
        if writable:
            self.writable.add(vr)

    def array(self, name: str, attribute: str, vrs: list[int], causality: str, in_place: bool) -> None:
        self.arrays[name] = (attribute, vrs, causality)
        if in_place:
            self.in_place.add(name)

    def depends(self, outputs: Sequence[str], inputs: Sequence[str]) -> None:
        for out in outputs:
            self.output_dependencies[out] = list(inputs)

    def plan(self, vrs, variables: dict) -> tuple | None:
        """How to serve a request for Real value references: runs of consecutive
        elements of one array, (attribute, start, stop, None), and scalars,
        (None, 0, 0, getter), in the order asked. Cached per request; None if a
        reference is not a Real variable (pythonfmu then reports it)."""
        key = tuple(vrs)
        plan = self._plans.get(key)
        if plan is None:
            runs: list[tuple] = []
            for vr in key:
                if vr in self.elements:
                    attribute, index = self.elements[vr]
                    if runs and runs[-1][0] == attribute and runs[-1][2] == index:
                        runs[-1] = (attribute, runs[-1][1], index + 1, None)
                    else:
                        runs.append((attribute, index, index + 1, None))
                elif vr in variables and isinstance(variables[vr], Real):
                    runs.append((None, 0, 0, variables[vr].getter))
                else:
                    return None
            plan = tuple(runs)
            if len(self._plans) < _PLAN_CACHE:
                self._plans[key] = plan
        return plan
