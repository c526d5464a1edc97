"""A scenario resolved against its FMUs' model descriptions, in one pass: the variables of
every component, the system structure (scalar connections, stepping order), the start
values, the event schedule and what to record. The co-simulation, the SSP export, the
single-FMU export and the tests' C host script all start from one :class:`System`.
Nothing here builds or instantiates an FMU: the FMU files are given.
"""
from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..cosim.errors import ComponentError, RunError, StructureError
from ..cosim.manipulators import Action
from ..cosim.observers import RECORDED_TYPES
from ..cosim.structure import Connection, SystemStructure, connect, connect_by_name
from ..cosim.variables import ModelVariables
from .scenario import RunSpec, Scenario, ScenarioError
from .timing import event_step, event_timing

log = logging.getLogger("rijke_cosim.config")


@dataclass
class System:
    """One run of a scenario, resolved (see the module docstring).

    Attributes:
        scenario: the scenario with the run's values applied.
        fmus: component -> FMU file.
        models: component -> :class:`ModelVariables`.
        structure: the checked connections and the stepping order.
        values: component -> {scalar variable: start value}.
        actions: the event schedule, in step order.
        recorded: (column "component.variable", component, variable) of every recorded output.
        event_timing: per event, asked and actual times (see :func:`event_timing`).
    """

    scenario: Scenario
    fmus: dict[str, Path]
    models: dict[str, ModelVariables]
    structure: SystemStructure
    values: dict[str, dict[str, Any]]
    actions: list[Action]
    recorded: list[tuple[str, str, str]]
    event_timing: list[dict[str, Any]]

    @property
    def connections(self) -> list[Connection]:
        return self.structure.connections


def resolve(scenario: Scenario, fmus: Mapping[str, Path], spec: RunSpec | None = None) -> System:
    """The System of one run of ``scenario`` (default: its first run), its components
    given as FMU files (``fmus``: component -> .fmu). RunError names what does not fit."""
    spec = spec or scenario.run_specs()[0]
    scenario = scenario.with_values(spec.sets)
    e = scenario.experiment
    try:
        models = {name: ModelVariables(name, Path(fmus[name])) for name in scenario.components}
        structure = SystemStructure(models, scenario_connections(scenario, models),
                                    list(e.order) if e.order else None)
        values = component_values(scenario, models)
        _warn_one_sided(scenario, models)
        actions = event_actions(scenario, models)
        _check_inputs(scenario, models, structure.connections, values, actions)
        recorded = recorded_outputs(scenario, models)
    except (ComponentError, StructureError, ScenarioError) as exc:
        raise RunError(f"{scenario.where}: {exc}") from exc
    timing = event_timing(scenario.events, e.start_time, None if e.adaptive else e.step)
    return System(scenario, dict(fmus), models, structure, values, actions, recorded, timing)


def require_fmu_state(system: System, what: str) -> None:
    """Refuse (RunError, naming the component) a system with a component that cannot save
    and restore its FMU state, for a ``what`` that rolls the components back."""
    for name, model in system.models.items():
        cs = model.model_description.coSimulation
        if not (getattr(cs, "canGetAndSetFMUstate", False) or getattr(cs, "canGetAndSetFMUState", False)):
            raise RunError(f"{what} needs canGetAndSetFMUstate, which component {name} ({system.fmus[name].name}) "
                           "does not declare (stability and the adaptive algorithm roll components back through "
                           "their FMU state)")


def require_fixed_steps(scenario: Scenario, what: str) -> None:
    """Refuse (ScenarioError) a scenario of the adaptive algorithm for a ``what`` that
    works at a fixed communication step."""
    if scenario.experiment.adaptive:
        raise ScenarioError(f"{what}: {scenario.where} uses the adaptive algorithm, which chooses its own steps; "
                            f"{what} works at fixed steps (algorithm = \"gauss-seidel\" or \"jacobi\")")


def require_fmi2(system: System, what: str, why: str) -> None:
    """Refuse (ScenarioError, naming the component) a system with an FMI 3.0 component,
    for a ``what`` that ``why`` says cannot take one."""
    fmi3 = [name for name, model in system.models.items() if model.fmi_version != "2.0"]
    if fmi3:
        raise ScenarioError(f"{what}: component {fmi3[0]} is an FMI 3.0 FMU; {why}. Use the FMI 2.0 build "
                            "of the built-in models (fmi_version = \"2.0\", the default) for it")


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


def _warn_one_sided(scenario: Scenario, models: dict[str, ModelVariables]) -> None:
    """One warning line per parameter given to one component only (its parameters, a
    --set) that another component has too and keeps at its own value: a plant and a
    controller that disagree may be what a robustness study wants, but should be said."""
    for name, spec in scenario.components.items():
        for key, value in spec.parameters.items():
            others = [other for other, model in models.items()
                      if other != name and model.has(key) and key not in scenario.components[other].parameters
                      and all(model.variable(v).causality == "parameter" for v in model.expand(key))]
            for other in others:  # ``one_sided``: what a study that sets it on purpose filters out
                log.warning("%s.%s = %r is given to %s only; %s keeps its own %s (shared.%s sets both)",
                            name, key, value, name, other, key, key, extra={"one_sided": f"{name}.{key}"})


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
            actions.append(Action(event_step(ev.time, e.start_time, e.step), comp_name, name, value, time=ev.time))
            if ev.until is not None:
                actions.append(Action(event_step(ev.until, e.start_time, e.step), comp_name, name, None, restore=True,
                                      time=ev.until))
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
            if (
                (name, var) not in connected
                and (name, var) not in evented
                and var not in values[name]
                and var not in free
            ):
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
