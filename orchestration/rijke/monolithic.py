"""The monolithic reference: the plant and controller library code in one loop, no FMI
(controller/closed_loop.py), run by the co-simulation's own loop (cosim/execution.py) with the same
observers (recorder, divergence guard, progress) and the same event schedule.

At the same step it reproduces the co-simulation to rounding, so the co-simulation's
only difference from it is FMI; at a much smaller step it is the reference for the
coupling error. Its result has the co-simulation's columns and timing: a controller
output at t_n is the one its FMU shows after the step that ends at t_n.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ...controller.closed_loop import ClosedLoop
from ...controller.learning import (
    CONTROLLER_OUTPUTS,
    CONTROLLER_VALUE_NAMES,
    LEARNING_RATES,
    learning_controller_from_values,
)
from ...fmi_adapter.names import element_names
from ...plant.dynamics import PLANT_OUTPUTS, SIMULATION_VALUE_NAMES, duct_simulation_from_values, plant_outputs
from ..config.scenario import RunSpec, Scenario
from ..config.timing import event_step, event_timing
from ..cosim.execution import COMPLETE, Execution, run_to_end
from ..cosim.manipulators import Action, EventSchedule
from ..cosim.observers import STREAM_BLOCK, DivergenceGuard, Progress, Recorder
from ..cosim.result import RunResult
from .roles import state_columns


def _library_values(scenario: Scenario, role: str, names: tuple[str, ...], ignore: tuple[str, ...] = ()) -> dict:
    component = scenario.roles[role]
    values = {k: v for k, v in scenario.shared_parameters().items() if k in names}
    for key, value in scenario.components[component].parameters.items():
        if key in ignore:
            continue
        if key not in names:
            raise ValueError(f"monolithic mode: {component}.{key} has no counterpart in the library")
        values[key] = value
    return values


class _PlantInputs:
    """The plant's disturbance input, as the event schedule sets FMU inputs."""

    def __init__(self, loop: ClosedLoop):
        self.loop = loop

    def get_value(self, name: str) -> np.ndarray:
        return self.loop.disturbance

    def set_value(self, name: str, value: Any) -> None:
        self.loop.disturbance = np.broadcast_to(np.asarray(value, dtype=float), self.loop.disturbance.shape).copy()


def _disturbance_actions(scenario: Scenario) -> list[Action]:
    """The scenario's events as actions on the plant's disturbance (the only input the
    library loop has), at the steps the co-simulation acts on them."""
    e, plant = scenario.experiment, scenario.roles["plant"]
    actions = []
    for ev in scenario.events:
        if ev.target != f"{plant}.disturbance":
            raise ValueError(f"monolithic mode supports disturbance events only, not {ev.target}")
        actions.append(Action(event_step(ev.time, e.start_time, e.step), plant, "disturbance", ev.value))
        if ev.until is not None:
            actions.append(Action(event_step(ev.until, e.start_time, e.step), plant, "disturbance", None, True))
    return sorted(actions, key=lambda a: a.step)


def _recorder(loop: ClosedLoop, scenario: Scenario, capacity: int, interval: int) -> Recorder:
    """The co-simulation's columns, in its order (components as the scenario lists them,
    each's outputs as its FMU declares them: PLANT_OUTPUTS, CONTROLLER_OUTPUTS)."""
    n, s = loop.plant.params.n_modes, loop.plant.params.n_sensors
    sizes = {"pressure": s, "velocity": s, "eta": n, "eta_dot": n, "actuator": loop.plant.params.n_actuators,
             "d_hat": n}
    kinds = {"stability_condition_met": np.bool_, "held_commands": np.int32}
    outputs = {scenario.roles["plant"]: PLANT_OUTPUTS, scenario.roles["controller"]: CONTROLLER_OUTPUTS}
    columns = [(f"{component}.{element}", kinds.get(name, np.float64))
               for component in scenario.components for name in outputs[component]
               for element in (element_names(name, sizes[name]) if name in sizes else [name])]
    ctl = loop.controller
    stability = float(ctl.stability_condition_met)

    def controller_outputs() -> dict:
        learning = ctl.learning
        return {"actuator": loop.command, "k1": learning.k1, "k2": learning.k2, "d_hat": learning.d_hat,
                "cost": ctl.last_cost, "stability_condition_met": stability, "held_commands": 0.0}

    def read() -> list[float]:
        values = {scenario.roles["plant"]: plant_outputs(loop.plant),
                  scenario.roles["controller"]: controller_outputs()}
        return [x for component in scenario.components for name in outputs[component]
                for x in np.atleast_1d(values[component][name]).tolist()]

    return Recorder(columns, [(read, 0, len(columns))], capacity, interval)


def _fixed_rates(scenario: Scenario, values: dict) -> dict:
    """The learning rates a controller model fixes: none for the LearningController, 0
    for the FixedGainController (which has no such parameters to set); the library has
    no monolithic counterpart of any other controller."""
    component = scenario.components[scenario.roles["controller"]]
    if component.model == "FixedGainController":
        given = [name for name in LEARNING_RATES if name in values]
        if given:
            raise ValueError(f"monolithic mode: {component.name}.{given[0]}: the FixedGainController has no "
                             "learning rates to set")
        return dict.fromkeys(LEARNING_RATES, 0.0)
    if component.model != "LearningController":
        raise ValueError(f"monolithic mode runs the learning law (LearningController, FixedGainController); "
                         f"{component.name} is {component.model or component.fmu}")
    return {}


def run_monolithic(scenario: Scenario, spec: RunSpec | None = None, progress: bool = False,
                   stream: Callable[[Recorder, int], Any] | None = None) -> RunResult:
    """One run of a plant + controller scenario with the library code, no FMI. ``stream``,
    given the recorder (of a block of STREAM_BLOCK rows) and the rows the run will record,
    attaches a sink to it (the co-simulation's results.ResultStream)."""
    spec = spec or scenario.run_specs()[0]
    scenario = scenario.with_values(spec.sets)
    if set(scenario.roles) != {"plant", "controller"}:
        raise ValueError("monolithic mode needs a scenario with a plant and a controller role")
    e = scenario.experiment
    if e.adaptive:
        raise ValueError("monolithic mode steps at a fixed step; the adaptive algorithm is a co-simulation's")
    n, k, s = (scenario.build_options[key] for key in ("modes", "actuators", "sensors"))
    plant_values = _library_values(scenario, "plant", SIMULATION_VALUE_NAMES)
    ctl_values = _library_values(scenario, "controller", CONTROLLER_VALUE_NAMES, ignore=("feedback", "on_bad_input"))
    feedback = scenario.components[scenario.roles["controller"]].parameters.get("feedback", "sensors")
    plant = duct_simulation_from_values(n, k, s, plant_values, e.start_time)
    ctl = learning_controller_from_values(n, k, s, ctl_values | _fixed_rates(scenario, ctl_values))
    loop = ClosedLoop(plant, ctl, feedback, delay_steps=1 if e.algorithm == "jacobi" else 0)

    capacity = e.n_steps // e.output_every + 1
    recorder = _recorder(loop, scenario, capacity if stream is None else min(capacity, STREAM_BLOCK), e.output_every)
    if stream is not None:
        stream(recorder, capacity)
    state, label = state_columns(scenario.roles, recorder.fields)
    bar = Progress(e.n_steps, spec.name, progress)
    events = EventSchedule(_disturbance_actions(scenario), {scenario.roles["plant"]: _PlantInputs(loop)})
    execution = Execution(loop, e.start_time, e.step, e.n_steps,
                          [recorder, DivergenceGuard(recorder, state, e.max_state_norm, label), bar], [events])
    status = None
    try:
        with np.errstate(all="ignore"):  # a diverging loop is reported by the guard
            status, error, wall = run_to_end(execution, lambda: recorder.last_time)
    finally:
        bar.close()
        rows, figures, csv = recorder.finish(status == COMPLETE)
    settings = {"step": e.step, "output_interval": e.output_interval or e.step, "stop_time": e.stop_time,
                "algorithm": e.algorithm, "max_state_norm": e.max_state_norm, "mode": "monolithic",
                "plant_variant": plant.params.heat_release,
                "models": {name: c.model for name, c in scenario.components.items()},
                "events": event_timing(scenario.events, e.start_time, e.step)}
    return RunResult(spec.name, scenario.name, rows, status, error, wall, execution.steps, settings,
                     dict(scenario.roles), figures, csv)
