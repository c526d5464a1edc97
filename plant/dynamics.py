"""Right-hand side and time integration of the modal duct model (spec §3).

    eta'' = -Z eta' - Omega^2 eta - 2 (gamma - 1) M^-1 phi_f Q(t) + M^-1 B u + d

with Q(t) from :func:`plant.heat_release.heat_release`. Integration is classical RK4
with equal sub-steps no longer than ``max_step`` inside each step the caller asks for
(the FMU's communication step); u and d are held over that step. For the delayed
variants the step is also no longer than tau, so every delayed value needed comes from
the history already computed, and the steps land on t0 + tau and t0 + 2 tau, where the
solution's derivatives jump (the usual breakpoints of a delay equation), keeping RK4's
fourth order.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .delay import DelayHistory
from .heat_release import heat_release, uses_true_delay
from .modes import acoustic_energy, mode_numbers, modal_matrices
from .parameters import DUCT_VALUE_NAMES, DuctParameters, default_initial_eta, duct_parameters_from_values, validate
from .sensors import sensor_matrices, sensor_noise

DEFAULT_MAX_STEP = 0.005


@dataclass(frozen=True)
class PlantModel:
    """Arrays derived once from DuctParameters for the right-hand side (N modes, K actuators).

    Attributes:
        params: the parameters this model was built from
        zeta: Z, shape (N,)
        omega_sq: (j pi)^2, shape (N,)
        heat_forcing: -2 (gamma - 1) M^-1 phi_f, shape (N,); times Q gives the forcing
        psi_f: cos(j pi x_f), shape (N,); v_f = psi_f . eta
        input_matrix: g = M^-1 B, shape (N, K)
        velocity_matrix, pressure_matrix: sensor matrices, shape (S, N)
    """

    params: DuctParameters
    zeta: np.ndarray
    omega_sq: np.ndarray
    heat_forcing: np.ndarray
    psi_f: np.ndarray
    input_matrix: np.ndarray
    velocity_matrix: np.ndarray
    pressure_matrix: np.ndarray


def plant_model(p: DuctParameters) -> PlantModel:
    """Validate ``p`` and derive the arrays of the right-hand side."""
    validate(p)
    mats = modal_matrices(p)
    w = mode_numbers(p.n_modes)
    velocity, pressure = sensor_matrices(p.x_sensor, p.n_modes)
    return PlantModel(
        params=p,
        zeta=np.asarray(p.zeta, dtype=float),
        omega_sq=w**2,
        heat_forcing=-2.0 * (p.constants.gamma - 1.0) * w * mats.phi_f,
        psi_f=mats.psi_f,
        input_matrix=mats.input_matrix,
        velocity_matrix=velocity,
        pressure_matrix=pressure,
    )


def modal_acceleration(
    model: PlantModel,
    eta: np.ndarray,
    eta_dot: np.ndarray,
    v_f_delayed: float,
    actuation: np.ndarray,
) -> np.ndarray:
    """eta'' for state (eta, eta_dot), shape (N,).

    ``actuation`` is g u + d, shape (N,), held over the step; ``v_f_delayed`` is
    v_f(t - tau), used by the delayed variants only.
    """
    p = model.params
    v_f = float(model.psi_f @ eta)
    v_f_dot = float(model.psi_f @ eta_dot)
    q = heat_release(p.heat_release, p.kings_constant, p.tau, v_f, v_f_dot, v_f_delayed)
    return -model.zeta * eta_dot - model.omega_sq * eta + model.heat_forcing * q + actuation


class DuctSimulation:
    """The duct's state and its integration in time.

    Args:
        params: the duct; validated here.
        eta_start, eta_dot_start: initial modal state, shape (N,) each.
        start_time: t0.
        max_step: the longest internal RK4 step (> 0).
        noise_std, noise_seed: Gaussian noise on every sensor reading (std >= 0; 0 = off);
            the noise of a reading is a function of (seed, number of steps taken).
    """

    def __init__(
        self,
        params: DuctParameters,
        eta_start=None,
        eta_dot_start=None,
        start_time: float = 0.0,
        max_step: float = DEFAULT_MAX_STEP,
        noise_std: float = 0.0,
        noise_seed: int = 0,
    ):
        if not (math.isfinite(max_step) and max_step > 0):
            raise ValueError(f"max_internal_step must be finite and > 0, got {max_step!r}")
        if not (math.isfinite(noise_std) and noise_std >= 0):
            raise ValueError(f"noise_std must be finite and >= 0, got {noise_std!r}")
        self.noise_std, self.noise_seed = float(noise_std), int(noise_seed)
        self.steps = 0
        self.model = plant_model(params)
        n = params.n_modes
        self.max_step = float(max_step)
        if params.tau > 0 and uses_true_delay(params.heat_release):
            self.max_step = min(self.max_step, params.tau)
        self.time = float(start_time)
        self.eta = self._initial("eta_start", eta_start, n)
        self.eta_dot = self._initial("eta_dot_start", eta_dot_start, n)
        self.start_time = self.time
        self.history: DelayHistory | None = None
        if uses_true_delay(params.heat_release):
            self.history = DelayHistory(self.time, *self._heater_velocity())

    @staticmethod
    def _initial(name: str, value, n: int) -> np.ndarray:
        arr = np.zeros(n) if value is None else np.array(value, dtype=float).reshape(-1)
        if arr.shape != (n,):
            raise ValueError(f"{name} must have N = {n} entries, got {arr.size}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be finite, got {arr.tolist()}")
        return arr

    @property
    def params(self) -> DuctParameters:
        return self.model.params

    def _heater_velocity(self) -> tuple[float, float]:
        return float(self.model.psi_f @ self.eta), float(self.model.psi_f @ self.eta_dot)

    def _breakpoints(self, t_end: float) -> list[float]:
        if self.history is None:
            return []
        tau = self.params.tau
        return [b for b in (self.start_time + tau, self.start_time + 2 * tau) if self.time < b < t_end]

    def step(self, h: float, actuator, disturbance=None) -> None:
        """Advance by h with actuator signals u (shape (K,)) and modal disturbance
        accelerations d (shape (N,)) held constant."""
        if not (math.isfinite(h) and h > 0):
            raise ValueError(f"step size must be finite and > 0, got {h!r}")
        u = np.asarray(actuator, dtype=float).reshape(-1)
        d = np.zeros(self.params.n_modes) if disturbance is None else np.asarray(disturbance, dtype=float).reshape(-1)
        if u.shape != (self.params.n_actuators,):
            raise ValueError(f"actuator must have K = {self.params.n_actuators} entries, got {u.size}")
        if d.shape != (self.params.n_modes,):
            raise ValueError(f"disturbance must have N = {self.params.n_modes} entries, got {d.size}")
        actuation = self.model.input_matrix @ u + d
        t_end = self.time + h
        edges = [self.time, *self._breakpoints(t_end), t_end]
        for a, b in zip(edges[:-1], edges[1:]):
            n_sub = max(1, math.ceil((b - a) / self.max_step - 1e-9))
            dt = (b - a) / n_sub
            for i in range(n_sub):
                t_next = b if i == n_sub - 1 else a + (i + 1) * dt
                self._rk4(t_next - self.time, actuation)
                self.time = t_next
                if self.history is not None:
                    self.history.append(self.time, *self._heater_velocity())
                    self.history.discard_before(self.time - self.params.tau)
        self.steps += 1

    def _delayed(self, t: float) -> float:
        if self.history is None:
            return 0.0  # "expanded" does not use the delayed value
        return self.history.value(t - self.params.tau)

    def _rk4(self, dt: float, actuation: np.ndarray) -> None:
        m, t = self.model, self.time
        eta, eta_dot = self.eta, self.eta_dot
        no_delay = self.history is not None and self.params.tau == 0.0

        def acc(e, ed, ts):
            # tau = 0: the "delayed" value is the current one
            vd = float(m.psi_f @ e) if no_delay else self._delayed(ts)
            return modal_acceleration(m, e, ed, vd, actuation)

        k1x, k1v = eta_dot, acc(eta, eta_dot, t)
        e2, v2 = eta + 0.5 * dt * k1x, eta_dot + 0.5 * dt * k1v
        k2x, k2v = v2, acc(e2, v2, t + 0.5 * dt)
        e3, v3 = eta + 0.5 * dt * k2x, eta_dot + 0.5 * dt * k2v
        k3x, k3v = v3, acc(e3, v3, t + 0.5 * dt)
        e4, v4 = eta + dt * k3x, eta_dot + dt * k3v
        k4x, k4v = v4, acc(e4, v4, t + dt)
        self.eta = eta + dt / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
        self.eta_dot = eta_dot + dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)

    # --- outputs -----------------------------------------------------------------------

    def velocities(self) -> np.ndarray:
        """v at the sensors, noise-free, shape (S,)."""
        return self.model.velocity_matrix @ self.eta

    def pressures(self) -> np.ndarray:
        """p at the sensors, noise-free, shape (S,)."""
        return self.model.pressure_matrix @ self.eta_dot

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        """(pressure, velocity) at the sensors with the configured noise, each shape (S,)."""
        noise_p, noise_v = sensor_noise(self.noise_seed, self.steps, self.params.n_sensors, self.noise_std)
        return self.pressures() + noise_p, self.velocities() + noise_v

    def acoustic_energy(self) -> float:
        return acoustic_energy(self.eta, self.eta_dot)

    # --- state (for FMI get/set state) ---------------------------------------------------

    def get_state(self) -> dict[str, np.ndarray]:
        """Everything that determines the future: a dict of numpy arrays (copies)."""
        state = {"time": np.array(self.time), "steps": np.array(self.steps),
                 "eta": self.eta.copy(), "eta_dot": self.eta_dot.copy()}
        if self.history is not None:
            state.update({f"history_{k}": v for k, v in self.history.to_arrays().items()})
        return state

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore a state from :meth:`get_state`, bit for bit."""
        self.time = float(state["time"])
        self.steps = int(state["steps"])
        self.eta = np.array(state["eta"], dtype=float)
        self.eta_dot = np.array(state["eta_dot"], dtype=float)
        if self.history is not None:
            self.history = DelayHistory.from_arrays(
                {k: state[f"history_{k}"] for k in ("t", "v", "dv", "start_time")}
            )


SIMULATION_VALUE_NAMES = DUCT_VALUE_NAMES + ("eta_start", "eta_dot_start", "max_internal_step", "noise_std", "noise_seed")
"""The names (as the plant FMU names its parameters) that :func:`duct_simulation_from_values` takes."""


def duct_simulation_from_values(
    n_modes: int, n_actuators: int, n_sensors: int, values: Mapping[str, Any], start_time: float = 0.0
) -> DuctSimulation:
    """A DuctSimulation from values named as the plant FMU's parameters; missing names
    keep their defaults (eta_start = spec §6, eta_dot_start = 0)."""
    values = dict(values)
    options = {k: values.pop(k) for k in SIMULATION_VALUE_NAMES[len(DUCT_VALUE_NAMES):] if k in values}
    params = duct_parameters_from_values(n_modes, n_actuators, n_sensors, values)
    return DuctSimulation(
        params,
        options.get("eta_start", default_initial_eta(n_modes)),
        options.get("eta_dot_start"),
        start_time,
        float(options.get("max_internal_step", DEFAULT_MAX_STEP)),
        float(options.get("noise_std", 0.0)),
        int(options.get("noise_seed", 0)),
    )
