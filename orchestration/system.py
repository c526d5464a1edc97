"""A scenario resolved against its FMUs' model descriptions, once: the variables of every
component, the scalar connections, the start values, the event schedule and what to
record. The co-simulation, the SSP export and the tests' C host script all start from
one :class:`System`; nothing here instantiates an FMU.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .build import BuildOptions, default_fmu_dir, ensure_fmu
from .components import ComponentError, ModelVariables
from .master import Connection, MasterError, connect, connect_by_name
from .scenario import RunSpec, Scenario, ScenarioError, on_grid

log = logging.getLogger("rijke_cosim.events")

RECORDED_TYPES = ("Real", "Integer", "Boolean")


class RunError(RuntimeError):
    """A run could not start (bad variable, unconnected input, FMU that will not load)."""


@dataclass(frozen=True)
class Action:
    """At communication step ``step`` (before it), set ``component.variable`` to
    ``value``, or back to what it was before the event (``value`` None, ``restore``)."""

    step: int
    component: str
    variable: str
    value: Any
    restore: bool = False


@dataclass
class System:
    """One run of a scenario, resolved (see the module docstring).

    Attributes:
        scenario: the scenario with the run's values applied.
        fmus: component -> FMU file.
        models: component -> :class:`ModelVariables`.
        connections: scalar connections.
        values: component -> {scalar variable: start value}.
        actions: the event schedule, in step order.
        recorded: (column "component.variable", component, variable) of every recorded output.
        event_timing: per event, asked and actual times (see :func:`event_timing`).
    """

    scenario: Scenario
    fmus: dict[str, Path]
    models: dict[str, ModelVariables]
    connections: list[Connection]
    values: dict[str, dict[str, Any]]
    actions: list[Action]
    recorded: list[tuple[str, str, str]]
    event_timing: list[dict[str, Any]]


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


def fmu_paths(scenario: Scenario, fmu_dir: Path | None = None) -> dict[str, Path]:
    """Component -> FMU file; built-in models are built on demand when missing or stale."""
    fmu_dir = Path(fmu_dir) if fmu_dir is not None else default_fmu_dir()
    options = BuildOptions(**scenario.build_options)
    suffix = "" if options == BuildOptions() else f"_N{options.modes}_K{options.actuators}_S{options.sensors}"
    paths = {}
    for name, spec in scenario.components.items():
        if spec.fmu is not None:
            paths[name] = Path(spec.fmu)
        else:
            paths[name] = ensure_fmu(spec.model, options, fmu_dir / f"{spec.model}{suffix}.fmu")
    return paths


def resolve(scenario: Scenario, spec: RunSpec | None = None, fmu_dir: Path | None = None) -> System:
    """The System of one run of ``scenario`` (default: its first run)."""
    spec = spec or scenario.run_specs()[0]
    scenario = scenario.with_values(spec.sets)
    fmus = fmu_paths(scenario, fmu_dir)
    try:
        models = {name: ModelVariables(name, path) for name, path in fmus.items()}
        connections = scenario_connections(scenario, models)
        values = component_values(scenario, models)
        actions = event_actions(scenario, models)
        _check_inputs(scenario, models, connections, values, actions)
        recorded = recorded_outputs(scenario, models)
    except (ComponentError, MasterError, ScenarioError) as exc:
        raise RunError(str(exc)) from exc
    return System(scenario, fmus, models, connections, values, actions, recorded, event_timing(scenario))


def component_values(scenario: Scenario, models: dict[str, ModelVariables]) -> dict[str, dict[str, Any]]:
    """Start values per component: the shared values (for every component that has the
    variable) and then the component's own parameters."""
    values: dict[str, dict[str, Any]] = {name: {} for name in models}
    for key, value in scenario.shared_parameters().items():
        holders = [n for n, m in models.items() if m.has(key)]
        if not holders:
            raise RunError(f"shared value {key!r} is a variable of no component")
        for n in holders:
            values[n].update(models[n].scalar_values({key: value}, "shared"))
    for name, spec in scenario.components.items():
        values[name].update(models[name].scalar_values(spec.parameters, f"component {name}"))
    for name, vals in values.items():
        for var in vals:
            causality = models[name].variables[var].causality
            if causality not in ("parameter", "input"):
                raise RunError(f"{name}.{var} is an {causality}; only parameters and inputs can be given values")
    return values


def scenario_connections(scenario: Scenario, models: dict[str, ModelVariables]) -> list[Connection]:
    conns = []
    try:
        for c in scenario.connections:
            if "by_name" in c:
                a, b = c["by_name"]
                conns += connect_by_name(a, b, models)
            else:
                conns += connect(c["from"], c["to"], models)
    except KeyError as exc:
        raise ScenarioError(f"a connection needs by_name = [a, b] or from/to; missing {exc}") from None
    return conns


def event_step(time: float, start_time: float, step: float) -> int:
    """The communication step from which an event at ``time`` acts: the first
    communication point at or after it."""
    return math.ceil((time - start_time) / step - 1e-9)


def event_timing(scenario: Scenario) -> list[dict[str, Any]]:
    """Per event, the times it was asked for and the communication points at which it
    acts (``acts_at``, ``ends_at``): they differ when the step does not divide them, and
    each such event is logged as a warning once (the run's JSON summary lists them all)."""
    e = scenario.experiment
    timing = []
    for ev in scenario.events:
        acts_at = e.start_time + event_step(ev.time, e.start_time, e.step) * e.step
        ends_at = None if ev.until is None else e.start_time + event_step(ev.until, e.start_time, e.step) * e.step
        timing.append({"set": ev.target, "value": _json_safe(ev.value), "time": ev.time, "acts_at": acts_at,
                       "until": ev.until, "ends_at": ends_at})
        if not on_grid(ev.time, e.start_time, e.step) or (ev.until is not None and not on_grid(ev.until, e.start_time, e.step)):
            asked = f"[{ev.time:g}, {ev.until:g})" if ev.until is not None else f"at t = {ev.time:g}"
            actual = f"[{acts_at:g}, {ends_at:g})" if ends_at is not None else f"at t = {acts_at:g}"
            log.warning("event on %s asked for %s acts %s, at communication points of step = %g "
                        "(event_alignment = \"exact\" refuses such a step)", ev.target, asked, actual, e.step)
    return timing


def _json_safe(value: Any) -> Any:
    """A value for the JSON summary: a non-finite float as its text ("nan", "inf")."""
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    return repr(value) if isinstance(value, float) and not math.isfinite(value) else value


def event_actions(scenario: Scenario, models: dict[str, ModelVariables]) -> list[Action]:
    """Every scalar action of the scenario's events, in step order."""
    e = scenario.experiment
    actions = []
    for ev in scenario.events:
        comp_name, _, var = ev.target.partition(".")
        if comp_name not in models:
            raise RunError(f"event {ev.target}: unknown component {comp_name!r}")
        model = models[comp_name]
        for name, value in model.scalar_values({var: ev.value}, f"event {ev.target}").items():
            v = model.variables[name]
            if not (v.causality == "input" or v.variability == "tunable"):
                raise RunError(f"event {ev.target}: {comp_name}.{name} is neither an input nor a tunable parameter")
            actions.append(Action(event_step(ev.time, e.start_time, e.step), comp_name, name, value))
            if ev.until is not None:
                actions.append(Action(event_step(ev.until, e.start_time, e.step), comp_name, name, None, restore=True))
    return sorted(actions, key=lambda a: a.step)


def _check_inputs(scenario: Scenario, models, connections: list[Connection], values, actions: list[Action]) -> None:
    connected = {(c.target, c.input) for c in connections}
    evented = {(a.component, a.variable) for a in actions}
    for target, var in sorted(evented & connected):
        raise RunError(f"event on {target}.{var}: the input is driven by a connection")
    for name, model in models.items():
        free = set()
        for prefix in scenario.components[name].free_inputs:
            free.update(model.scalar_values({prefix: 0}, f"component {name} free_inputs"))
        for var in model.names("input"):
            if (name, var) not in connected and (name, var) not in evented and var not in values[name] and var not in free:
                raise RunError(f"unconnected input {name}.{var}: connect it, give it a value, "
                                   f"or list it in free_inputs of component {name}")


def recorded_outputs(scenario: Scenario, models: dict[str, ModelVariables]) -> list[tuple[str, str, str]]:
    """(column, component, variable) of the outputs to record (default: every output)."""
    if scenario.outputs is None:
        wanted = [(n, v) for n, m in models.items() for v in m.names("output")]
    else:
        wanted = []
        for q in scenario.outputs:
            comp, _, var = q.partition(".")
            if comp not in models:
                raise RunError(f"outputs: unknown component in {q!r}")
            wanted += [(comp, v) for v in models[comp].scalar_values({var: 0}, "outputs")]
    return [(f"{n}.{v}", n, v) for n, v in wanted if models[n].variables[v].type in RECORDED_TYPES]
