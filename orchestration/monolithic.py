"""The monolithic reference: plant and controller library code in one Python loop, no FMI.

It performs exactly the master's Gauss-Seidel exchange (the command at t_n uses the
measurement at t_n and is held over [t_n, t_n + h)), so the co-simulation's only
difference from it is FMI itself; with ``delay_steps = 1`` it performs the Jacobi
exchange (the plant uses the command of the previous communication point).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..controller.estimation import modal_estimator
from ..controller.learning import LearningController
from ..plant.dynamics import DuctSimulation


@dataclass
class ClosedLoopResult:
    """Samples at every communication point t_0..t_M.

    Attributes (shapes, M + 1 rows):
        time (M+1,), eta (M+1, N), eta_dot (M+1, N), actuator (M+1, K): the command
        applied from that time on, command (M+1, K): the command computed at that time
        (the same as actuator but for the Jacobi delay), k1 (M+1,), k2 (M+1,),
        d_hat (M+1, N), cost (M+1,)
    """

    time: np.ndarray
    eta: np.ndarray
    eta_dot: np.ndarray
    actuator: np.ndarray
    command: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    d_hat: np.ndarray
    cost: np.ndarray

    @property
    def eta_norm(self) -> np.ndarray:
        return np.linalg.norm(self.eta, axis=1)


def closed_loop(
    plant: DuctSimulation,
    controller: LearningController,
    step: float,
    stop_time: float,
    disturbance: Callable[[float], np.ndarray] | None = None,
    feedback: str = "sensors",
    delay_steps: int = 0,
) -> ClosedLoopResult:
    """Run plant and controller from plant.time to stop_time with communication step ``step``.

    ``disturbance(t)`` gives the modal disturbance held over [t, t + step) (default 0).
    ``feedback`` is "sensors" (least-squares reconstruction from the plant's sensors)
    or "modal" (eta, eta_dot directly). ``delay_steps`` is 0 (Gauss-Seidel) or 1 (Jacobi).
    """
    if delay_steps not in (0, 1):
        raise ValueError(f"delay_steps must be 0 or 1, got {delay_steps!r}")
    n_steps = int(round((stop_time - plant.time) / step))
    p = plant.params
    estimator = modal_estimator(p.x_sensor, p.n_modes) if feedback == "sensors" else None
    rows = {k: [] for k in ("time", "eta", "eta_dot", "actuator", "command", "k1", "k2", "d_hat", "cost")}
    t0 = plant.time
    held = controller.preview(*_feedback(plant, estimator))  # the command after initialisation
    for n in range(n_steps + 1):
        t = t0 + n * step
        z1, z2 = _feedback(plant, estimator)
        command = controller.sample(t, z1, z2).copy()
        applied = command if delay_steps == 0 else held
        for key, value in (("time", t), ("eta", plant.eta.copy()), ("eta_dot", plant.eta_dot.copy()),
                           ("actuator", applied), ("command", command), ("k1", controller.learning.k1), ("k2", controller.learning.k2),
                           ("d_hat", controller.learning.d_hat.copy()), ("cost", controller.last_cost)):
            rows[key].append(value)
        if n == n_steps:
            break
        d = np.zeros(p.n_modes) if disturbance is None else disturbance(t)
        plant.step(step, applied, d)
        held = command
    return ClosedLoopResult(**{k: np.array(v) for k, v in rows.items()})


def _feedback(plant: DuctSimulation, estimator) -> tuple[np.ndarray, np.ndarray]:
    if estimator is None:
        return plant.eta.copy(), plant.eta_dot.copy()
    pressure, velocity = plant.measure()
    return estimator.estimate(pressure, velocity)


def _library_values(scenario, role: str, names: tuple[str, ...], ignore: tuple[str, ...] = ()) -> dict:
    component = scenario.roles[role]
    values = {k: v for k, v in scenario.shared_parameters().items() if k in names}
    for key, value in scenario.components[component].parameters.items():
        if key in ignore:
            continue
        if key not in names:
            raise ValueError(f"monolithic mode: {component}.{key} has no counterpart in the library")
        values[key] = value
    return values


def run_monolithic(scenario, spec=None):
    """One run of a plant + controller scenario with the library code, no FMI. The
    result has the co-simulation's columns and timing (a controller output at t_n is
    the one its FMU shows after the step that ends at t_n)."""
    from ..controller.learning import CONTROLLER_VALUE_NAMES, learning_controller_from_values
    from ..plant.dynamics import SIMULATION_VALUE_NAMES, duct_simulation_from_values

    from .results import COMPLETE, DIVERGED, RunResult

    spec = spec or scenario.run_specs()[0]
    scenario = scenario.with_values(spec.sets)
    if set(scenario.roles) != {"plant", "controller"}:
        raise ValueError("monolithic mode needs a scenario with a plant and a controller role")
    e = scenario.experiment
    n, k, s = (scenario.build_options[key] for key in ("modes", "actuators", "sensors"))
    plant_values = _library_values(scenario, "plant", SIMULATION_VALUE_NAMES)
    ctl_values = _library_values(scenario, "controller", CONTROLLER_VALUE_NAMES, ignore=("feedback", "on_bad_input"))
    feedback = scenario.components[scenario.roles["controller"]].parameters.get("feedback", "sensors")
    plant = duct_simulation_from_values(n, k, s, plant_values, e.start_time)
    ctl = learning_controller_from_values(n, k, s, ctl_values)
    stability = ctl.stability_condition_met
    initial = {"actuator": ctl.preview(*_feedback(plant, modal_estimator(plant.params.x_sensor, n)
                                                  if feedback == "sensors" else None)),
               "k1": ctl.learning.k1, "k2": ctl.learning.k2, "d_hat": ctl.learning.d_hat.copy(), "cost": 0.0}

    pulses = []
    for ev in scenario.events:
        if ev.target != f"{scenario.roles['plant']}.disturbance":
            raise ValueError(f"monolithic mode supports disturbance events only, not {ev.target}")
        value = np.broadcast_to(np.asarray(ev.value, dtype=float), (n,))
        pulses.append((ev.time, ev.until if ev.until is not None else np.inf, value))

    def disturbance(t):
        d = np.zeros(n)
        for start, end, value in pulses:
            if start - 1e-9 * e.step <= t < end - 1e-9 * e.step:
                d = d + value
        return d

    wall = time.perf_counter()
    with np.errstate(all="ignore"):
        loop = closed_loop(plant, ctl, e.step, e.stop_time, disturbance, feedback,
                           delay_steps=1 if e.algorithm == "jacobi" else 0)
    wall = time.perf_counter() - wall
    p_name, c_name = scenario.roles["plant"], scenario.roles["controller"]
    columns = {"time": loop.time}
    for j in range(n):
        columns[f"{p_name}.eta[{j + 1}]"] = loop.eta[:, j]
        columns[f"{p_name}.eta_dot[{j + 1}]"] = loop.eta_dot[:, j]

    def shifted(key, values):  # controller outputs lag one sample in the FMI view
        return np.concatenate([np.asarray(initial[key])[None, ...], values[:-1]])

    for i in range(k):
        columns[f"{c_name}.actuator[{i + 1}]"] = shifted("actuator", loop.command)[:, i]
    columns[f"{c_name}.k1"] = shifted("k1", loop.k1)
    columns[f"{c_name}.k2"] = shifted("k2", loop.k2)
    for j in range(n):
        columns[f"{c_name}.d_hat[{j + 1}]"] = shifted("d_hat", loop.d_hat)[:, j]
    columns[f"{c_name}.cost"] = shifted("cost", loop.cost)
    columns[f"{c_name}.stability_condition_met"] = np.full(len(loop.time), stability)
    rows = np.zeros(len(loop.time), dtype=[(c, np.bool_ if c.endswith("_met") else np.float64) for c in columns])
    for c, v in columns.items():
        rows[c] = v
    rows = rows[:: e.output_every]
    norm = np.linalg.norm(loop.eta, axis=1)
    status, error = COMPLETE, ""
    bad = np.nonzero(~(norm <= e.max_state_norm))[0]
    if bad.size:
        rows = rows[rows["time"] <= loop.time[bad[0]]]
        status = DIVERGED
        error = f"diverged: ||{p_name}.eta|| exceeds max_state_norm = {e.max_state_norm:g} at t = {loop.time[bad[0]]:g}"
    settings = {"step": e.step, "stop_time": e.stop_time, "algorithm": e.algorithm, "mode": "monolithic",
                "plant_variant": plant.params.heat_release}
    return RunResult(spec.name, scenario.name, rows, status, error, wall, len(loop.time) - 1, settings,
                     dict(scenario.roles))
