"""Plant and controller library code joined in one loop, no FMI: the closed loop of the
paper, sampled with a zero-order hold.

:class:`ClosedLoop` exchanges exactly as the co-simulation master does: with
``delay_steps = 0`` (Gauss-Seidel) the command of t_n uses the measurement of t_n and
is held over [t_n, t_n + h); with ``delay_steps = 1`` (Jacobi) the plant applies the
command of the previous communication point. The co-simulation's only difference from
it is therefore FMI itself (orchestration/rijke/monolithic.py runs it as the reference).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..plant.dynamics import DuctSimulation
from .estimation import modal_estimator
from .learning import LearningController


class ClosedLoop:
    """A plant and a sampled controller (see the module docstring).

    Attributes:
        disturbance: the modal disturbance (N,) applied over the next step; set it between steps.
        command: the controller's latest command (K,): its preview after construction,
            then the command of the last :meth:`sample`.
        applied: the command the plant applies over the next step (K,).
    """

    def __init__(self, plant: DuctSimulation, controller: LearningController, feedback: str = "sensors",
                 delay_steps: int = 0):
        if feedback not in ("sensors", "modal"):
            raise ValueError(f"feedback must be sensors or modal, got {feedback!r}")
        if delay_steps not in (0, 1):
            raise ValueError(f"delay_steps must be 0 or 1, got {delay_steps!r}")
        self.plant, self.controller, self.delay_steps = plant, controller, delay_steps
        p = plant.params
        self.estimator = modal_estimator(p.x_sensor, p.n_modes) if feedback == "sensors" else None
        self.disturbance = np.zeros(p.n_modes)
        self.command = controller.preview(*self.feedback())  # the command after initialisation
        self.applied = self.command

    def feedback(self) -> tuple[np.ndarray, np.ndarray]:
        """(eta, eta_dot) as the controller sees them: reconstructed from the sensors, or modal."""
        if self.estimator is None:
            return self.plant.eta.copy(), self.plant.eta_dot.copy()
        return self.estimator.estimate(*self.plant.measure())

    def sample(self, t: float) -> None:
        """The controller's sample at t (learning update, then the command)."""
        held = self.command
        self.command = self.controller.sample(t, *self.feedback()).copy()
        self.applied = self.command if self.delay_steps == 0 else held

    def advance(self, h: float) -> None:
        """The plant over [t, t + h) with the applied command and the disturbance."""
        self.plant.step(h, self.applied, self.disturbance)

    def step(self, t: float, h: float) -> None:
        """One communication step: sample at t, then advance the plant to t + h."""
        self.sample(t)
        self.advance(h)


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
    """Run plant and controller from plant.time to stop_time with communication step ``step``,
    sampling the controller at every communication point (the last one included).

    ``disturbance(t)`` gives the modal disturbance held over [t, t + step) (default 0).
    ``feedback`` is "sensors" (least-squares reconstruction from the plant's sensors)
    or "modal" (eta, eta_dot directly). ``delay_steps`` is 0 (Gauss-Seidel) or 1 (Jacobi).
    """
    loop = ClosedLoop(plant, controller, feedback, delay_steps)
    n_steps = int(round((stop_time - plant.time) / step))
    names = ("time", "eta", "eta_dot", "actuator", "command", "k1", "k2", "d_hat", "cost")
    rows: dict[str, list] = {k: [] for k in names}
    t0 = plant.time
    for n in range(n_steps + 1):
        t = t0 + n * step
        loop.sample(t)
        learning = controller.learning
        for key, value in (("time", t), ("eta", plant.eta.copy()), ("eta_dot", plant.eta_dot.copy()),
                           ("actuator", loop.applied), ("command", loop.command), ("k1", learning.k1),
                           ("k2", learning.k2), ("d_hat", learning.d_hat.copy()), ("cost", controller.last_cost)):
            rows[key].append(value)
        if n == n_steps:
            break
        if disturbance is not None:
            loop.disturbance = disturbance(t)
        loop.advance(step)
    return ClosedLoopResult(**{k: np.array(v) for k, v in rows.items()})
