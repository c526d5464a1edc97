"""The schema of scenario and study files (pydantic v2): every key, its type and its range, checked
strictly before anything runs. Unknown keys are errors, numbers are numbers (``"0.01"``
is not), and names are names, not paths.

:func:`check` turns the data of a scenario file (its ``extends`` chain merged) into a
:class:`ScenarioFile`, or raises :class:`SchemaError` naming the file, the key path
(``experiment.step``, ``events[2].value``) and what is allowed.
"""
from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, model_validator

from ..cosim.errors import CosimError
from .choices import ALGORITHM_NAMES, EVENT_ALIGNMENTS, FMI_VERSIONS, MODEL_NAMES, ROLE_NAMES

NAME_PATTERN = r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$"
"""Scenario, run and component names: letters, digits, _ - . (not first), no separators."""


class SchemaError(CosimError, ValueError):
    """A scenario file that does not fit the schema; the message names file and key."""


def _safe_name(value: str) -> str:
    if value in (".", "..") or not re.fullmatch(NAME_PATTERN, value):
        raise ValueError(f"must be a name matching {NAME_PATTERN} (letters, digits, _ - .; no path), got {value!r}")
    return value


def _number(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"must be a number, got {value!r}")
    return float(value)


def _finite(value: float) -> float:
    if not math.isfinite(value):
        raise ValueError(f"must be finite, got {value!r}")
    return value


def _positive(value: float) -> float:
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"must be finite and > 0, got {value!r}")
    return value


Name = Annotated[str, Field(strict=True), AfterValidator(_safe_name)]
Number = Annotated[float, BeforeValidator(_number), AfterValidator(_finite)]
PositiveNumber = Annotated[float, BeforeValidator(_number), AfterValidator(_positive)]
Text = Annotated[str, Field(strict=True)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


# The choices are computed at import (choices.py), which a static Literal cannot say;
# pydantic reads them from these aliases at run time.
AlgorithmName = Literal[ALGORITHM_NAMES]  # type: ignore[valid-type]
EventAlignment = Literal[EVENT_ALIGNMENTS]  # type: ignore[valid-type]
ModelName = Literal[MODEL_NAMES]  # type: ignore[valid-type]
FmiVersion = Literal[FMI_VERSIONS]  # type: ignore[valid-type]
RoleName = Literal[ROLE_NAMES]  # type: ignore[valid-type]


class ExperimentFile(_Strict):
    start_time: Number = 0.0
    stop_time: Number = 50.0
    step: PositiveNumber = 0.01
    output_interval: PositiveNumber | None = None
    algorithm: AlgorithmName = "gauss-seidel"
    order: list[Name] | None = None
    max_state_norm: PositiveNumber = 1e6
    initial_exchange: bool = True
    event_alignment: EventAlignment = "next"
    tolerance: PositiveNumber | None = None


class ComponentFile(_Strict):
    model: ModelName | None = None
    fmi_version: FmiVersion | None = None
    fmu: Text | None = None
    parameters: dict[Text, Any] = {}
    free_inputs: list[Text] = []


class ConnectionFile(_Strict):
    by_name: Annotated[list[Name], Field(min_length=2, max_length=2)] | None = None
    from_: Text | None = Field(None, alias="from")
    to: Text | None = None


class EventFile(_Strict):
    time: Number
    set: Text
    value: Any
    until: Number | None = None


class RunFile(_Strict):
    name: Name
    set: dict[Text, Any] = {}


class ScenarioFile(_Strict):
    name: Name
    description: Text = ""
    experiment: ExperimentFile = ExperimentFile()
    shared: dict[Text, Any] = {}
    components: dict[Name, ComponentFile] = {}
    connections: list[ConnectionFile] = []
    events: list[EventFile] = []
    roles: dict[RoleName, Name] = {}
    runs: list[RunFile] = []
    outputs: list[Text] | None = None


class DistributionFile(_Strict):
    """Exactly one law per drawn variable."""

    uniform: Annotated[list[Number], Field(min_length=2, max_length=2)] | None = None
    normal: Annotated[list[Number], Field(min_length=2, max_length=2)] | None = None
    choice: Annotated[list[Any], Field(min_length=1)] | None = None

    @model_validator(mode="after")
    def _one_law(self) -> DistributionFile:
        laws = [name for name in ("uniform", "normal", "choice") if getattr(self, name) is not None]
        if len(laws) != 1:
            raise ValueError("needs exactly one of uniform = [low, high], normal = [mean, std], choice = [...]")
        if self.uniform is not None and not self.uniform[0] <= self.uniform[1]:
            raise ValueError(f"uniform = {self.uniform} needs low <= high")
        if self.normal is not None and not self.normal[1] >= 0:
            raise ValueError(f"normal = {self.normal} needs std >= 0")
        return self


class MonteCarloFile(_Strict):
    samples: Annotated[int, Field(ge=1)]
    seed: int
    parameters: Annotated[dict[Text, DistributionFile], Field(min_length=1)]


class PlotFile(_Strict):
    kind: Literal["map", "histogram"]
    value: Text
    x: Text | None = None
    y: Text | None = None
    facet: Text | None = None

    @model_validator(mode="after")
    def _axes(self) -> PlotFile:
        if self.kind == "map" and (self.x is None or self.y is None):
            raise ValueError("a map needs x and y")
        return self


class ComparisonFile(_Strict):
    group: Text
    by: list[Text] = []
    largest_step: bool = True


class StudyFile(_Strict):
    name: Name
    description: Text = ""
    scenario: Text
    set: dict[Text, Any] = {}
    grid: dict[Text, Annotated[list[Any], Field(min_length=1)]] | None = None
    monte_carlo: MonteCarloFile | None = None
    plots: list[PlotFile] = []
    comparison: ComparisonFile | None = None
    stability: bool = False

    @model_validator(mode="after")
    def _a_design(self) -> StudyFile:
        if self.grid is None and self.monte_carlo is None:
            raise ValueError("give [grid], [monte_carlo] or both (every grid point with every draw)")
        return self


def _key_path(location: tuple) -> str:
    """('events', 2, 'value') -> 'events[2].value'; a bad table key -> 'components key '../x''."""
    path = ""
    for i, part in enumerate(location):
        if isinstance(part, int):
            path += f"[{part}]"
        elif part == "[key]":
            path = path[: -len(str(location[i - 1])) - 1] + f" key {location[i - 1]!r}"
        else:
            part = "from" if part == "from_" else part
            path += f".{part}" if path else str(part)
    return path


def _message(error: Any) -> str:
    """What is allowed, in one phrase ending with what was given."""
    kind, given = error["type"], error.get("input")
    if kind == "extra_forbidden":
        return "is not a known key"
    if kind == "missing":
        return "is required"
    if kind in ("dict_type", "model_type", "model_attributes_type"):
        return f"must be a table (a [section] or {{ key = value }}), got {given!r}"
    text = error["msg"].removeprefix("Value error, ").replace("Input should be", "must be")
    text = text[0].lower() + text[1:]
    return text if "got " in text else f"{text}, got {given!r}"


def check(data: dict[str, Any], source: Path | str | None, model: type[BaseModel] | None = None) -> Any:
    """The data of one scenario file (or, with ``model=StudyFile``, a study file),
    checked against the schema (see the module docstring)."""
    try:
        return (model or ScenarioFile).model_validate(data)
    except ValidationError as exc:
        errors = exc.errors()
        first = errors[0]
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        where = " ".join(part for part in (_key_path(first["loc"]), _message(first)) if part)
        raise SchemaError(f"{source or '<file>'}: {where}{more}") from None
