"""The monolithic reference: plant and controller library code in one Python loop, no FMI.

It performs exactly the master's Gauss-Seidel exchange (the command at t_n uses the
measurement at t_n and is held over [t_n, t_n + h)), so the co-simulation's only
difference from it is FMI itself; with ``delay_steps = 1`` it performs the Jacobi
exchange (the plant uses the command of the previous communication point).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from controller.estimation import modal_estimator
from controller.learning import LearningController
from plant.dynamics import DuctSimulation


@dataclass
class ClosedLoopResult:
    """Samples at every communication point t_0..t_M.

    Attributes (shapes, M + 1 rows):
        time (M+1,), eta (M+1, N), eta_dot (M+1, N), actuator (M+1, K): the command
        applied from that time on, k1 (M+1,), k2 (M+1,), d_hat (M+1, N), cost (M+1,)
    """

    time: np.ndarray
    eta: np.ndarray
    eta_dot: np.ndarray
    actuator: np.ndarray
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
    rows = {k: [] for k in ("time", "eta", "eta_dot", "actuator", "k1", "k2", "d_hat", "cost")}
    t0 = plant.time
    held = controller.preview(*_feedback(plant, estimator))  # the command after initialisation
    for n in range(n_steps + 1):
        t = t0 + n * step
        z1, z2 = _feedback(plant, estimator)
        command = controller.sample(t, z1, z2).copy()
        applied = command if delay_steps == 0 else held
        for key, value in (("time", t), ("eta", plant.eta.copy()), ("eta_dot", plant.eta_dot.copy()),
                           ("actuator", applied), ("k1", controller.learning.k1), ("k2", controller.learning.k2),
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
