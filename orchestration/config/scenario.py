"""Scenario files (TOML) -> a validated :class:`Scenario`.

A scenario names its components (a built-in model, built on demand, or any FMU file),
the values they share (written once: N, K, S and any parameter both have), their own
parameters, the connections, the experiment (times, step, algorithm), timed events and,
optionally, several runs that differ in a few values (paper Case 3: s = 1.25 and 0.75).
See ``orchestration/scenarios/*.toml`` and the README.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any, TypedDict

from ..cosim.errors import CosimError, StructureError
from ..cosim.structure import check_order
from .choices import (
    ADAPTIVE,
    ALGORITHM_NAMES,
    BUILD_KEYS,
    CONTROLLER_MODELS,
    DEFAULT_TOLERANCE,
    EVENT_ALIGNMENTS,
    FMI_VERSIONS,
    MODEL_NAMES,
    PLANT_VARIANT_PARAMETER,
)
from .schema import SchemaError, check
from .timing import on_grid


class BuildSizes(TypedDict):
    """What sizes a built-in FMU: N modes, K actuators, S sensors."""

    modes: int
    actuators: int
    sensors: int


class ScenarioError(CosimError, ValueError):
    """A scenario that cannot run; the message names the offending entry."""


@dataclass(frozen=True)
class ComponentSpec:
    """One FMU instance: ``model`` (built-in) or ``fmu`` (a file), its parameters, and the
    inputs that may stay unconnected at their start values."""

    name: str
    model: str | None = None
    fmu: Path | None = None
    parameters: dict[str, Any] = field(default_factory=dict)
    free_inputs: tuple[str, ...] = ()
    fmi_version: str | None = None
    """The FMI version of a built-in model's FMU, "2.0" if not given (an ``fmu`` file says its own)."""


@dataclass(frozen=True)
class Event:
    """Set ``target`` (component.variable; arrays element-wise) to ``value`` at ``time``;
    with ``until``, restore the value it had before at ``until`` (interval [time, until))."""

    time: float
    target: str
    value: Any
    until: float | None = None


@dataclass(frozen=True)
class Experiment:
    start_time: float = 0.0
    stop_time: float = 50.0
    step: float = 0.01
    output_interval: float | None = None  # default: every step
    algorithm: str = "gauss-seidel"
    order: tuple[str, ...] | None = None
    max_state_norm: float = 1e6  # divergence guard on ||eta|| of the plant role
    initial_exchange: bool = True  # False: inputs keep start values until the first step (fmpy's SSP runner)
    # an event between communication points acts at the next one (warned), or "exact": refused
    event_alignment: str = "next"
    tolerance: float | None = None  # the adaptive algorithm's (default DEFAULT_TOLERANCE); no other takes one

    @property
    def adaptive(self) -> bool:
        """True if the steps are chosen by their error (``algorithm = "adaptive"``): then
        ``step`` is the largest step and the first one tried, and events act at their times."""
        return self.algorithm == ADAPTIVE

    @property
    def coupling(self) -> str:
        """The algorithm of each communication step (an adaptive run's steps are Gauss-Seidel's)."""
        return "gauss-seidel" if self.adaptive else self.algorithm

    @property
    def step_tolerance(self) -> float:
        """The adaptive algorithm's tolerance (its default if the scenario gives none)."""
        return DEFAULT_TOLERANCE if self.tolerance is None else self.tolerance

    @property
    def n_steps(self) -> int:
        return int(round((self.stop_time - self.start_time) / self.step))

    @property
    def output_every(self) -> int:
        """Output interval in communication steps."""
        return int(round((self.output_interval or self.step) / self.step))


@dataclass(frozen=True)
class RunSpec:
    """One run of a scenario: a name and values that differ from the scenario's."""

    name: str
    sets: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    experiment: Experiment
    shared: dict[str, Any]
    components: dict[str, ComponentSpec]
    connections: tuple[dict[str, Any], ...]
    events: tuple[Event, ...] = ()
    roles: dict[str, str] = field(default_factory=dict)
    runs: tuple[RunSpec, ...] = ()
    outputs: tuple[str, ...] | None = None  # default: every output of every component
    source: Path | None = None

    @property
    def where(self) -> str:
        """How a message names the scenario: the file the user gave, or ``scenario NAME``
        for a shipped one (or one made in Python)."""
        if self.source is None or Path(self.source).resolve().parent == scenario_dir().resolve():
            return f"scenario {self.name}"
        return str(self.source)

    @property
    def build_options(self) -> BuildSizes:
        n = int(self.shared.get("modes", 2))
        return {
            "modes": n,
            "actuators": int(self.shared.get("actuators", n)),
            "sensors": int(self.shared.get("sensors", 4)),
        }

    def shared_parameters(self) -> dict[str, Any]:
        return {k: v for k, v in self.shared.items() if k not in BUILD_KEYS}

    def with_overrides(
        self,
        step: float | None = None,
        stop_time: float | None = None,
        algorithm: str | None = None,
        plant_variant: str | None = None,
        controller_model: str | None = None,
        sets: dict[str, Any] | None = None,
        fmi_version: str | None = None,
        output_interval: float | None = None,
        tolerance: float | None = None,
    ) -> Scenario:
        """A copy with command-line overrides applied and validated.

        ``sets`` maps 'component.variable' (or 'shared.name') to a value; ``fmi_version``
        is given to every built-in model's component; ``output_interval`` records every
        k-th communication point (a whole multiple of the step); ``controller_model`` is
        the built-in model of the controller role (config/choices.py's CONTROLLER_MODELS);
        ``tolerance`` is the adaptive algorithm's.
        """
        experiment = self.experiment
        if step is not None:
            output = experiment.output_interval
            # an output interval equal to the old step follows the new step
            if output is not None and math.isclose(output, experiment.step):
                output = None
            experiment = replace(experiment, step=float(step), output_interval=output)
        if stop_time is not None:
            experiment = replace(experiment, stop_time=float(stop_time))
        if algorithm is not None:
            experiment = replace(experiment, algorithm=algorithm)
        if tolerance is not None:
            experiment = replace(experiment, tolerance=tolerance)
        if output_interval is not None:
            experiment = replace(experiment, output_interval=float(output_interval))
        scenario = replace(self, experiment=experiment)
        if controller_model is not None:
            scenario = scenario._with_controller(controller_model)
        if fmi_version is not None:
            scenario = replace(scenario, components={
                name: replace(c, fmi_version=fmi_version) if c.model is not None else c
                for name, c in scenario.components.items()})
        all_sets = dict(sets or {})
        if plant_variant is not None:
            plant = self.roles.get("plant")
            if plant is None:
                raise ScenarioError(f"scenario {self.name} has no plant role; --plant-variant cannot apply")
            all_sets[f"{plant}.{PLANT_VARIANT_PARAMETER}"] = plant_variant
        scenario = scenario.with_values(all_sets)
        validate(scenario)
        return scenario

    def _with_controller(self, model: str) -> Scenario:
        """A copy whose controller role is the built-in ``model`` (same ports, so the
        connections stay); its parameters stay, and one the model lacks is refused when
        the run starts, naming it."""
        if model not in CONTROLLER_MODELS:
            raise ScenarioError(f"{self.where}: unknown controller {model!r}; the controllers: "
                                f"{', '.join(CONTROLLER_MODELS)}")
        controller = self.roles.get("controller")
        if controller is None:
            raise ScenarioError(f"{self.where} has no controller role; a controller model cannot apply")
        component = replace(self.components[controller], model=model, fmu=None)
        return replace(self, components={**self.components, controller: component})

    def with_values(self, sets: dict[str, Any]) -> Scenario:
        """A copy with 'component.variable' or 'shared.name' values set."""
        shared = dict(self.shared)
        components = {k: replace(v, parameters=dict(v.parameters)) for k, v in self.components.items()}
        for key, value in sets.items():
            target, _, name = key.partition(".")
            if not name:
                raise ScenarioError(
                    f"--set {key}: write component.variable=value (components: {', '.join(self.components)})"
                )
            if target == "shared":
                shared[name] = value
            elif target in components:
                components[target].parameters[name] = value
            else:
                raise ScenarioError(f"--set {key}: unknown component {target!r} "
                                    f"(components: {', '.join(self.components)}, or shared)")
        return replace(self, shared=shared, components=components)

    def run_specs(self) -> tuple[RunSpec, ...]:
        return self.runs or (RunSpec(self.name),)

    def one_run(self, run: str | None = None) -> RunSpec:
        """The run named ``run``, or the only one; ScenarioError if the scenario has
        several and none is named, or none of that name (for exports of one run)."""
        specs = {spec.name: spec for spec in self.run_specs()}
        if run is None:
            if len(specs) > 1:
                raise ScenarioError(f"scenario {self.name} has {len(specs)} runs ({', '.join(specs)}); "
                                    "export one with --run NAME")
            return next(iter(specs.values()))
        if run not in specs:
            raise ScenarioError(f"scenario {self.name} has no run {run!r}; its runs: {', '.join(specs)}")
        return specs[run]


def _positive_finite(name: str, value: Any) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ScenarioError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise ScenarioError(f"{name} must be finite and > 0, got {value!r}")
    return value


def validate(s: Scenario) -> None:
    """Raise ScenarioError for anything that cannot run (checked before any FMU loads)."""
    _validate_experiment(s.experiment)
    _validate_components(s)
    _validate_events(s)
    _validate_connections(s)


def _validate_experiment(e: Experiment) -> None:
    if not (math.isfinite(e.start_time)):
        raise ScenarioError(f"start_time must be finite, got {e.start_time!r}")
    step = _positive_finite("step", e.step)
    horizon = e.stop_time - e.start_time
    if not (math.isfinite(e.stop_time) and horizon > 0):
        raise ScenarioError(f"stop_time must be finite and after start_time = {e.start_time}, got {e.stop_time!r}")
    if step > horizon:
        raise ScenarioError(f"step = {step} is larger than the horizon stop_time - start_time = {horizon}")
    if e.adaptive or e.tolerance is not None:
        _validate_adaptive(e)
    elif abs(horizon / step - round(horizon / step)) > 1e-6:
        raise ScenarioError(f"step = {step} does not divide the horizon {horizon} into whole steps")
    if e.output_interval is not None:
        interval = _positive_finite("output_interval", e.output_interval)
        if interval > horizon:
            raise ScenarioError(f"experiment.output_interval = {interval} is longer than the horizon {horizon}: "
                                "the run would record its start only")
        ratio = interval / step
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise ScenarioError(f"output_interval = {interval} must be a whole multiple of step = {step}")
    if e.algorithm not in ALGORITHM_NAMES:
        raise ScenarioError(f"algorithm must be one of {', '.join(ALGORITHM_NAMES)}; got {e.algorithm!r}")
    _positive_finite("max_state_norm", e.max_state_norm)
    if e.event_alignment not in EVENT_ALIGNMENTS:
        raise ScenarioError(f"experiment.event_alignment must be {' or '.join(EVENT_ALIGNMENTS)}, "
                            f"got {e.event_alignment!r}")


def _validate_adaptive(e: Experiment) -> None:
    """An adaptive experiment's own keys; its step need not divide the horizon (the
    last step ends at stop_time), and it records every step it takes."""
    if not e.adaptive:
        raise ScenarioError(f"experiment.tolerance = {e.tolerance!r} is the adaptive algorithm's; algorithm = "
                            f"{e.algorithm!r} takes none (give algorithm = \"{ADAPTIVE}\" or leave tolerance out)")
    if e.tolerance is not None:
        _positive_finite("experiment.tolerance", e.tolerance)
    if e.output_interval is not None:
        raise ScenarioError(f"experiment.output_interval = {e.output_interval:g}: the adaptive algorithm records "
                            "every step it takes, whose times it chooses; leave output_interval out")


def _validate_components(s: Scenario) -> None:
    if s.experiment.order is not None:
        try:
            check_order(s.experiment.order, s.components)
        except StructureError as exc:
            raise ScenarioError(str(exc)) from None
    for key in BUILD_KEYS:
        if key in s.shared and (not isinstance(s.shared[key], int) or s.shared[key] < 1):
            raise ScenarioError(f"shared.{key} must be an integer >= 1, got {s.shared[key]!r}")
    if not s.components:
        raise ScenarioError("a scenario needs at least one component")
    for c in s.components.values():
        if (c.model is None) == (c.fmu is None):
            raise ScenarioError(f"component {c.name}: give exactly one of model = ... or fmu = ...")
        if c.model is not None and c.model not in MODEL_NAMES:
            raise ScenarioError(f"component {c.name}: unknown model {c.model!r}; built-in: {', '.join(MODEL_NAMES)}")
        if c.fmi_version is not None and c.fmi_version not in FMI_VERSIONS:
            raise ScenarioError(
                f"component {c.name}: fmi_version {c.fmi_version!r} is not one of {', '.join(FMI_VERSIONS)}"
            )
        if c.fmu is not None and c.fmi_version is not None:
            raise ScenarioError(f"component {c.name}: fmi_version is for built-in models; an fmu file says its own")
    for role, comp in s.roles.items():
        if comp not in s.components:
            raise ScenarioError(f"role {role} = {comp!r} is not a component")


def _validate_events(s: Scenario) -> None:
    e = s.experiment
    for i, ev in enumerate(s.events):
        where = f"events[{i}] ({ev.target})"
        if ev.target.partition(".")[0] not in s.components:
            raise ScenarioError(f"events[{i}].set: unknown component in {ev.target!r}")
        if not e.start_time <= ev.time < e.stop_time:
            raise ScenarioError(f"{where}: time = {ev.time} lies outside the run [{e.start_time}, {e.stop_time})")
        if ev.until is not None and not ev.time < ev.until <= e.stop_time:
            raise ScenarioError(f"{where}: until = {ev.until} must lie after time = {ev.time} and "
                                f"no later than stop_time = {e.stop_time}")
        if e.event_alignment == "exact" and not e.adaptive:  # an adaptive run's events act at their times
            for label, t in (("time", ev.time), ("until", ev.until)):
                if t is not None and not on_grid(t, e.start_time, e.step):
                    raise ScenarioError(f"{where}: {label} = {t} is no communication point of step = {e.step} "
                                        "(event_alignment = \"exact\"; use \"next\" to act at the next one)")


def _validate_connections(s: Scenario) -> None:
    for c in s.connections:
        for end in ("from", "to"):
            if end in c and c[end].partition(".")[0] not in s.components:
                raise ScenarioError(f"connection {c}: unknown component in {c[end]!r}")
        for comp in c.get("by_name", ()):
            if comp not in s.components:
                raise ScenarioError(f"connection by_name {c['by_name']}: unknown component {comp!r}")


def parse_scenario(data: dict[str, Any], source: Path | None = None) -> Scenario:
    """A validated Scenario from TOML-like data (what a scenario file holds; the schema
    is schema.py)."""
    try:
        f = check(data, source)
    except SchemaError as exc:
        raise ScenarioError(str(exc)) from None
    experiment = f.experiment.model_dump()
    if experiment["order"] is not None:
        experiment["order"] = tuple(experiment["order"])
    components = {}
    for comp_name, spec in f.components.items():
        fmu = None if spec.fmu is None else Path(spec.fmu)
        if fmu is not None and not fmu.is_absolute() and source is not None:
            fmu = source.parent / fmu
        components[comp_name] = ComponentSpec(comp_name, spec.model, fmu, dict(spec.parameters),
                                              tuple(spec.free_inputs), spec.fmi_version)
    connections = []
    for i, c in enumerate(f.connections):
        if c.by_name is not None and c.from_ is None and c.to is None:
            connections.append({"by_name": list(c.by_name)})
        elif c.by_name is None and c.from_ is not None and c.to is not None:
            connections.append({"from": c.from_, "to": c.to})
        else:
            raise ScenarioError(f"{source}: connections[{i}] needs by_name = [a, b], or from and to")
    scenario = Scenario(
        name=f.name,
        description=f.description,
        experiment=Experiment(**experiment),
        shared=dict(f.shared),
        components=components,
        connections=tuple(connections),
        events=tuple(Event(ev.time, ev.set, ev.value, ev.until) for ev in f.events),
        roles=dict(f.roles),
        runs=tuple(RunSpec(r.name, dict(r.set)) for r in f.runs),
        outputs=None if f.outputs is None else tuple(f.outputs),
        source=source,
    )
    try:
        validate(scenario)
    except ScenarioError as exc:
        raise ScenarioError(f"{source}: {exc}" if source else str(exc)) from None
    return scenario


def scenario_dir() -> Path:
    return Path(str(resources.files(__package__.rpartition(".")[0]) / "scenarios"))


def available_scenarios() -> dict[str, Path]:
    """Shipped scenarios by name."""
    return {p.stem: p for p in sorted(scenario_dir().glob("*.toml"))}


def read_toml(path: Path, error: type[Exception]) -> dict[str, Any]:
    """The TOML data of ``path``; ``error`` names the file for anything that is not
    readable TOML text (a missing or unreadable file, bytes that are not UTF-8, bad TOML)."""
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: {exc}") from None
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise error(f"{path}: cannot read it ({exc.strerror or exc})") from None


def _merge(base: dict, override: dict) -> dict:
    """``override`` on top of ``base``: tables merge key by key, everything else replaces."""
    merged = dict(base)
    for key, value in override.items():
        merged[key] = _merge(base[key], value) if isinstance(value, dict) and isinstance(base.get(key), dict) else value
    return merged


def _read(path: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The TOML data of ``path`` with its ``extends = "other"`` chain merged in."""
    path = path.resolve()
    if path in seen:
        raise ScenarioError(f"{path}: 'extends' loops back to {seen[0].name}")
    data = read_toml(path, ScenarioError)
    base = data.pop("extends", None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise ScenarioError(f"{path}: extends must be a scenario name or a .toml path, got {base!r}")
    if "name" not in data:  # else it would take its base's name, and its results folder
        raise ScenarioError(f"{path}: name is required: a scenario that extends {base} needs a name of its own")
    try:
        base_path = _locate(base, path.parent)
    except ScenarioError as exc:
        raise ScenarioError(f"{path}: extends: {exc}") from None
    base_data = _read(base_path, seen + (path,))
    base_data.pop("runs", None)  # runs and events belong to the scenario that names them
    base_data.pop("events", None)
    return _merge(_without_replaced_sources(base_data, data), data)


def _without_replaced_sources(base: dict, override: dict) -> dict:
    """``base`` without what a component of ``override`` replaces: its ``fmu`` replaces
    an inherited ``model`` (and its ``fmi_version``), its ``model`` an inherited ``fmu``."""
    base = dict(base)
    components = dict(base.get("components") or {})
    for name, spec in (override.get("components") or {}).items():
        inherited = components.get(name)
        if isinstance(spec, dict) and isinstance(inherited, dict):
            drop = {"model", "fmi_version"} if "fmu" in spec else {"fmu"} if "model" in spec else set()
            components[name] = {k: v for k, v in inherited.items() if k not in drop}
    if components:
        base["components"] = components
    return base


def _locate(name_or_path: str | Path, relative_to: Path | None = None) -> Path:
    path = Path(name_or_path)
    if relative_to is not None and not path.is_absolute():
        candidate = relative_to / path
        if candidate.suffix == ".toml" and candidate.exists():
            return candidate
    if path.suffix == ".toml" and path.exists():
        return path
    shipped = available_scenarios()
    if str(name_or_path) not in shipped:
        raise ScenarioError(f"unknown scenario {str(name_or_path)!r}; shipped: {', '.join(shipped)} "
                            "(or give the path of a .toml file)")
    return shipped[str(name_or_path)]


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A shipped scenario by name (see ``rijke-cosim list``), or a TOML file by path."""
    path = _locate(name_or_path)
    return parse_scenario(_read(path), path)


def parse_value(text: str) -> Any:
    """A --set value: TOML syntax (1.25, true, [0.2, 0.5], "expanded"), else a plain string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
