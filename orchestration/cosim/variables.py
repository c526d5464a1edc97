"""What the master knows of a component before it exists: its variables, read from the
FMU's model description (no FMU is instantiated here), and the folder each FMU file is
extracted to (once per process and file version).

FMI 2.0 and FMI 3.0 FMUs alike: an FMI 3.0 array variable ``x`` of size n is known here
by its elements ``x[1]`` .. ``x[n]`` (fmi_adapter.names), as an FMI 2.0 FMU names its
scalars, so that connections, events and results treat both versions alike; the FMI
3.0 types Float64 and Int32 are the master's Real and Integer."""
from __future__ import annotations

import atexit
import functools
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fmpy import extract, read_model_description

from ...fmi_adapter.names import element_name, expand
from .errors import ComponentError

FMI_TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String"}
"""FMI 3.0 types as the master's (FMI 2.0) types; others keep their FMI 3.0 name (they
are neither connected nor recorded)."""

_extracted: dict[tuple[str, float], str] = {}


def _cleanup_extracted() -> None:
    for folder in _extracted.values():
        shutil.rmtree(folder, ignore_errors=True)


atexit.register(_cleanup_extracted)


@functools.lru_cache(maxsize=64)
def _model_description(path: str, mtime_ns: int, size: int):
    """fmpy's model description of the FMU at ``path``, read once per file version (a
    sweep opens the same FMUs at every run; nothing here changes what fmpy returns)."""
    return read_model_description(path)


@functools.lru_cache(maxsize=64)
def _variables_of(md) -> tuple[dict[str, Variable], dict[str, set | None], list[str]]:
    """(variables by name, feedthrough, Real outputs) of a model description, made once
    per description (_model_description keeps one per file version)."""
    variables = {v.name: v for variable in md.modelVariables for v in _known_as(variable)}
    elements = {v.name: [e.name for e in _known_as(v)] for v in md.modelVariables}
    feedthrough = {
        out: None if unknown.dependencies is None
        else {e for d in unknown.dependencies if d.causality == "input" for e in elements[d.name]}
        for unknown in md.outputs for out in elements[unknown.variable.name]
    }
    return variables, feedthrough, [v.name for v in variables.values() if v.causality == "output" and v.type == "Real"]


def extracted(path: Path) -> str:
    """The folder the FMU at ``path`` is extracted to (once per process and file version)."""
    path = Path(path).resolve()
    key = (str(path), path.stat().st_mtime)
    if key not in _extracted:
        _extracted[key] = extract(str(path))
    return _extracted[key]


@dataclass(frozen=True)
class Variable:
    """What the master needs of one model variable."""

    name: str
    value_reference: int
    type: str  # Real | Integer | Boolean | String | Enumeration (FMI 3.0: see FMI_TYPES)
    causality: str
    variability: str
    start: object
    element: int = -1
    """The index (0-based) of this element in its FMI 3.0 array variable, or -1."""
    size: int = 1
    """The number of values of the FMI variable behind it (an FMI 3.0 array's length)."""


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
            stat = self.path.stat()
            md = _model_description(str(self.path.resolve()), stat.st_mtime_ns, stat.st_size)
        except Exception as exc:  # fmpy raises plain exceptions for unreadable FMUs
            raise ComponentError(f"{name}: cannot read {self.path}: {exc}") from exc
        if md.fmiVersion not in ("2.0", "3.0") or md.coSimulation is None:
            raise ComponentError(f"{name}: {self.path} is not an FMI 2.0 or 3.0 co-simulation FMU")
        self.model_description = md
        self.fmi_version = md.fmiVersion
        variables, self.feedthrough, real_outputs = _variables_of(md)
        self.variables, self.real_outputs = dict(variables), list(real_outputs)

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
        """{'x': [..]} -> {'x[1]': .., ...}; a scalar for an array is broadcast.
        ``label`` says where the values come from, in messages."""
        out: dict[str, Any] = {}
        for name, value in values.items():
            if not self.has(name):
                raise ComponentError(f"{label}: {self.name} has no variable {name!r}")
            names = self.expand(name)
            if isinstance(value, (list, tuple)):
                if len(value) != len(names):
                    raise ComponentError(f"{label}: {self.name}.{name} has {len(names)} elements, "
                                         f"got {len(value)} values")
                out.update(zip(names, value, strict=True))
            else:
                out.update({n: value for n in names})
        return out


def value_text(kind: str, value: Any) -> str:
    """A start value as text for a file another tool reads (SSP, an FMU container):
    Booleans as true/false, Reals exactly (repr), Integers and Enumerations as integers.
    ``kind`` is the variable's FMI type."""
    if kind == "Boolean":
        return "true" if value else "false"
    if kind == "Real":
        return repr(float(value))
    if kind in ("Integer", "Enumeration"):
        return str(int(value))
    return str(value)


def _array_size(variable) -> int:
    size = 1
    for dimension in variable.dimensions or []:
        if dimension.start is None:
            raise ComponentError(f"{variable.name}: an array sized by a structural parameter is not supported")
        size *= int(dimension.start)
    return size


def _known_as(variable) -> list[Variable]:
    """A model-description variable as the master knows it: itself, or (an FMI 3.0 array)
    its elements, each with its start value."""
    kind = FMI_TYPES.get(variable.type, variable.type) if hasattr(variable, "dimensions") else variable.type
    dimensions = getattr(variable, "dimensions", None)
    if not dimensions:
        start = variable.start
        if kind == "Real" and isinstance(start, str):
            start = float(start)
        return [Variable(variable.name, variable.valueReference, kind, variable.causality, variable.variability, start)]
    size = _array_size(variable)
    starts = str(variable.start).split() if variable.start is not None else [None] * size
    convert = float if kind == "Real" else (lambda text: text)
    return [Variable(element_name(variable.name, i + 1), variable.valueReference, kind, variable.causality,
                     variable.variability, None if text is None else convert(text), i, size)
            for i, text in enumerate(starts)]
