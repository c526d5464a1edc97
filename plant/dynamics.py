"""Right-hand side and time integration of the modal duct model (spec §3).

    eta'' = -Z eta' - Omega^2 eta - 2 (gamma - 1) M^-1 phi_f Q(t) + M^-1 B u + d

with Q(t) from :func:`plant.heat_release.heat_release`; u and d are held over each step
the caller asks for (the FMU's communication step).

Integration is exponential: the linear part is propagated exactly with matrix
exponentials (computed once per step size). The "expanded" variant is linear, so each
step is exact. For the delayed variants the heat release Q(t) = Q(v_f(t - tau)) is a
known function over a step no longer than tau, taken from the history of v_f; it is
interpolated by the cubic through four equally spaced values in the step and integrated
exactly against the exponential, which is fourth-order accurate. Where the wire's flow
reverses (1/3 + v_f(t - tau) = 0) King's law's Q behaves as sqrt|t - t*|, which no
polynomial follows: the steps near such a reversal integrate Q by Gauss-Legendre in
sigma = sqrt|t - t*| instead, still exact in the acoustics, which keeps the scheme of
fourth order through the reversals. The steps are equal
sub-steps no longer than ``max_step`` (and tau), and land on t0 + tau and t0 + 2 tau,
where the solution's derivatives jump (the usual breakpoints of a delay equation).
King's law without delay (tau = 0) is integrated by classical RK4 instead.

Each (sub-)step is one product: of [Phi, Gamma g, Gamma] with (z, u, d) for a linear
plant, of [Phi, Gamma g, Gamma, W] with (z, u, d, q) for a delayed one (stacked with the
rows that give v_f and v_f' for the history). The per-step products use ndarray.dot rather than @:
on arrays of a few elements it costs half as much, and a co-simulation calls them every
communication step.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import expm

from .delay import DelayHistory
from .heat_release import ONE_THIRD, delayed_heat_release, expanded_coefficients, heat_release, uses_true_delay
from .modes import modal_matrices
from .parameters import DUCT_VALUE_NAMES, DuctParameters, default_initial_eta, duct_parameters_from_values, validate
from .sensors import sensor_matrices, sensor_noise
from .shapes import mode_numbers

# Q at x = s/dt = 0, 1/3, 2/3, 1 -> coefficients of 1, x, x^2, x^3 of the cubic through them
_NODES = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0])
_VALUES_TO_POWERS = np.linalg.inv(np.vander(_NODES, 4, increasing=True))
_MAX_CACHED_STEPS = 16

DEFAULT_MAX_STEP = 0.01
REVERSAL_ZONE = (0.5, 0.5)
"""The steps from t* - 0.5 tau to t* + 0.5 tau around a reversal t* of the wire's flow
integrate the heat release in sigma = sqrt|t - t*| (DuctSimulation._reversal_step)."""
REVERSAL_GAUSS_POINTS = 4
"""Gauss-Legendre points in sigma on each side of a reversal that a step holds."""
_FLOAT64 = np.dtype(np.float64)  # compared as a dtype: a third of the cost of comparing with the type


def _vector(values, size: int, name: str, symbol: str) -> np.ndarray:
    """``values`` as a float array of shape (size,): as it is if it already is one (the
    co-simulation's case, every step), else converted; ValueError for another size."""
    if type(values) is np.ndarray and values.dtype == _FLOAT64 and values.shape == (size,):
        return values
    array = np.asarray(values, dtype=float).reshape(-1)
    if array.shape != (size,):
        raise ValueError(f"{name} must have {symbol} = {size} entries, got {array.size}")
    return array


def _remember(cache: dict, key: float, value):
    """Store ``value`` in a per-step-size cache of at most _MAX_CACHED_STEPS entries
    (the oldest goes first: a run uses one or two step sizes); returns ``value``."""
    if len(cache) >= _MAX_CACHED_STEPS:
        cache.pop(next(iter(cache)))
    cache[key] = value
    return value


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
        linear_matrix: A of z' = A z + ... for z = (eta, eta_dot), shape (2N, 2N): the
            whole model for "expanded" and for "linear_delay" with tau = 0, else the
            acoustics alone (the heat release enters as a forcing)
        heat_release_in_matrix: whether linear_matrix already contains the heat release
        output_matrix: (p, v) at the sensors = output_matrix @ z, shape (2S, 2N)
        energy_weights: acoustic energy = z . (energy_weights * z), shape (2N,)
        kings_constant: K of params (computed once: the heat release needs it every step)
    """

    params: DuctParameters
    zeta: np.ndarray
    omega_sq: np.ndarray
    heat_forcing: np.ndarray
    psi_f: np.ndarray
    input_matrix: np.ndarray
    velocity_matrix: np.ndarray
    pressure_matrix: np.ndarray
    linear_matrix: np.ndarray
    heat_release_in_matrix: bool
    output_matrix: np.ndarray
    energy_weights: np.ndarray
    kings_constant: float


def plant_model(p: DuctParameters) -> PlantModel:
    """Validate ``p`` and derive the arrays of the right-hand side."""
    validate(p)
    mats = modal_matrices(p)
    w = mode_numbers(p.n_modes)
    velocity, pressure = sensor_matrices(p.x_sensor, p.n_modes)
    n = p.n_modes
    zeta = np.asarray(p.zeta, dtype=float)
    heat_forcing = -2.0 * (p.constants.gamma - 1.0) * w * mats.phi_f
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-np.diag(w**2), -np.diag(zeta)]])
    linear = p.heat_release == "expanded" or (p.heat_release == "linear_delay" and p.tau == 0.0)
    if linear:  # Q = c_v v_f + c_vdot v_f' (for linear_delay with tau = 0: c_vdot = 0)
        c_v, c_vdot = expanded_coefficients(p.kings_constant, p.tau if p.heat_release == "expanded" else 0.0)
        a[n:, :n] += np.outer(heat_forcing, c_v * mats.psi_f)
        a[n:, n:] += np.outer(heat_forcing, c_vdot * mats.psi_f)
    return PlantModel(
        params=p,
        zeta=zeta,
        omega_sq=w**2,
        heat_forcing=heat_forcing,
        psi_f=mats.psi_f,
        input_matrix=mats.input_matrix,
        velocity_matrix=velocity,
        pressure_matrix=pressure,
        linear_matrix=a,
        heat_release_in_matrix=linear,
        output_matrix=np.block([[np.zeros_like(pressure), pressure], [velocity, np.zeros_like(velocity)]]),
        energy_weights=0.25 * np.concatenate([np.ones(n), 1.0 / w**2]),  # spec §1: E = 1/4 sum(eta^2 + eta'^2/(j pi)^2)
        kings_constant=p.kings_constant,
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
    v_f = float(model.psi_f.dot(eta))
    v_f_dot = float(model.psi_f.dot(eta_dot))
    q = heat_release(p.heat_release, model.kings_constant, p.tau, v_f, v_f_dot, v_f_delayed)
    return -model.zeta * eta_dot - model.omega_sq * eta + model.heat_forcing * q + actuation


def initial_values(name: str, value, n: int) -> np.ndarray:
    """An initial modal vector ``name`` of shape (N,): zeros if None, else checked."""
    arr = np.zeros(n) if value is None else np.array(value, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have N = {n} entries, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def augmented_matrix(model: PlantModel, n: int) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """The matrix whose exponential is the exact discretisation of a step (state z, the
    held input c = g u + d, and Q as a cubic in x = s/dt), shape (3N + 4, 3N + 4), and
    the index chain of the cubic's coefficients (see StepMatrices.discretisation)."""
    z_dim = 2 * n
    m = np.zeros((z_dim + n + 4, z_dim + n + 4))
    m[:z_dim, :z_dim] = model.linear_matrix
    m[n:z_dim, z_dim:z_dim + n] = np.eye(n)  # the held input c = g u + d
    m[n:z_dim, z_dim + n] = model.heat_forcing  # Q as a cubic in x = s/dt
    return m, (np.arange(z_dim + n, z_dim + n + 3), np.arange(z_dim + n + 1, z_dim + n + 4))


def delayed_step_input(n: int, k: int) -> tuple[np.ndarray, tuple[slice, slice, slice, slice]]:
    """A buffer for the input (z, u, d, q) of a delayed step's product, shape (3N + K + 4,),
    and the slices of its four parts: writing them in place costs less than concatenating
    four pieces (one of them a list) every step."""
    z_dim = 2 * n
    parts = (slice(0, z_dim), slice(z_dim, z_dim + k), slice(z_dim + k, z_dim + k + n), slice(z_dim + k + n, None))
    return np.empty(z_dim + k + n + 4), parts


_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(REVERSAL_GAUSS_POINTS)


@dataclass(frozen=True)
class ReversalSteps:
    """What the steps near a reversal of the wire's flow need (King's law): the zone
    about a reversal t*, (before, after) = REVERSAL_ZONE delays, and e^{A y} w, the state
    a unit of heat release at time t - y has become by t (A the acoustics, w = (0, heat
    forcing)), for many y at once: V diag(e^{lambda y}) V^-1 w."""

    before: float
    after: float
    eigenvalues: np.ndarray  # of A, shape (2N,)
    modes: np.ndarray  # V, shape (2N, 2N)
    forcing: np.ndarray  # V^-1 w, shape (2N,)

    @classmethod
    def of(cls, model: PlantModel) -> ReversalSteps:
        eigenvalues, modes = np.linalg.eig(model.linear_matrix)
        w = np.concatenate([np.zeros(model.params.n_modes), model.heat_forcing])
        tau = model.params.tau
        return cls(REVERSAL_ZONE[0] * tau, REVERSAL_ZONE[1] * tau, eigenvalues, modes, np.linalg.solve(modes, w))

    def near(self, history: DelayHistory, start: float, end: float) -> list[float]:
        """The reversals (in the history's time) whose zone meets a step's delayed window
        [start, end]; at a glance when the latest is long past (the usual step)."""
        crossings = history.crossings
        if not crossings or crossings[-1][1] < start - self.after:
            return []
        return history.crossings_between(start - self.after, end + self.before)

    def applied(self, delays: np.ndarray) -> np.ndarray:
        """e^{A y} w for each y of ``delays``, as columns: shape (2N, len(delays))."""
        return (self.modes @ (np.exp(np.outer(self.eigenvalues, delays)) * self.forcing[:, None])).real


def reversal_quadrature(a: float, b: float, reversal: float) -> tuple[list[float], np.ndarray]:
    """Nodes s_i in [a, b] (increasing) and weights W_i such that sum W_i f(s_i)
    integrates f(s) = F(sigma) over [a, b] to high order for F smooth in
    sigma = sqrt|s - reversal|: Gauss-Legendre in sigma, with ds = 2 sigma dsigma, on
    each side of the reversal that [a, b] covers.

    Where the wire's flow reverses at t*, King's law's Q = K (sqrt|1/3 + v_f(t - tau)|
    - sqrt(1/3)) behaves as sqrt|t - t*|: the cubic through four values of a regular
    step at a distance r from t* errs by about dt^5 r^-3.5, and the steps near t* would
    sum that to an error of order 1.5. As a function of sigma Q is smooth again."""
    pieces = [(a, reversal), (reversal, b)] if a < reversal < b else [(a, b)]
    nodes: list[float] = []
    weights = []
    for left, right in pieces:
        side = 1.0 if left >= reversal else -1.0
        s_left, s_right = math.sqrt(abs(left - reversal)), math.sqrt(abs(right - reversal))
        sigma = 0.5 * (s_left + s_right) + 0.5 * (s_right - s_left) * _GAUSS_NODES
        w = 0.5 * (s_right - s_left) * _GAUSS_WEIGHTS * 2.0 * side * sigma
        s = reversal + side * sigma * sigma
        order = np.argsort(s)
        nodes += s[order].tolist()
        weights.append(w[order])
    return nodes, np.concatenate(weights)


def rk4_step(model: PlantModel, z: np.ndarray, dt: float, held: np.ndarray) -> np.ndarray:
    """One classical RK4 step of the full right-hand side without delay (King's law at
    tau = 0): z (shape (2N,)) after dt with the input ``held`` (shape (N,))."""
    n = model.params.n_modes

    def f(z):
        return np.concatenate([z[n:], modal_acceleration(model, z[:n], z[n:], float(model.psi_f.dot(z[:n])), held)])

    k1 = f(z)
    k2 = f(z + 0.5 * dt * k1)
    k3 = f(z + 0.5 * dt * k2)
    k4 = f(z + dt * k3)
    return z + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


class StepMatrices:
    """A plant's step of each size dt as one product, from the exact discretisation,
    made when first asked for and kept (at most _MAX_CACHED_STEPS of each kind).

    The products give, stacked, the noise-free readings (p, v) at the sensors, the state
    z, and for the delayed variants v_f and v_f' at the heater (the delay history's next
    sample): so a step's outputs come from its own product, not from a second one.

    Args:
        model: the plant's arrays (its output matrix gives the readings' rows)."""

    def __init__(self, model: PlantModel):
        self.model = model
        self.augmented, self.chain = augmented_matrix(model, model.params.n_modes)
        self._discretisations: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.linear_steps: dict[float, np.ndarray] = {}
        self.delayed_steps: dict[float, np.ndarray] = {}

    def discretisation(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Phi, Gamma, W) for a step dt: z(t + dt) = Phi z + Gamma c + W q, with c the held
        input and q the heat release at s = t + dt (0, 1/3, 2/3, 1).

        One matrix exponential of the augmented system [z; c; Q-chain] (Van Loan). The
        chain's states are x^j / j! in the step's own time x = s/dt (which keeps every
        entry of order one, however small dt), so its columns are the integrals of the
        exponential against x^j / j!; they are then mapped to the four values."""
        cached = self._discretisations.get(dt)
        if cached is None:
            n = self.model.params.n_modes
            z_dim = 2 * n
            m = self.augmented * dt
            m[self.chain] = 1.0  # d(x^j/j!)/d(s/dt) = x^(j-1)/(j-1)!
            e = expm(m)
            phi, gamma = e[:z_dim, :z_dim], e[:z_dim, z_dim:z_dim + n]
            powers = e[:z_dim, z_dim + n:] * np.array([1.0, 1.0, 2.0, 6.0])  # j! (x^j/j!) = x^j
            cached = _remember(self._discretisations, dt, (phi, gamma, powers @ _VALUES_TO_POWERS))
        return cached

    def linear(self, dt: float) -> np.ndarray:
        """A linear plant's step dt: (p, v, z(t + dt)) = this @ (z, u, d), with
        z(t + dt) = [Phi, Gamma g, Gamma] (z, u, d); shape (2S + 2N, 2N + K + N)."""
        stacked = self.linear_steps.get(dt)
        if stacked is None:
            phi, gamma, _ = self.discretisation(dt)
            state = np.hstack([phi, gamma @ self.model.input_matrix, gamma])
            stacked = _remember(self.linear_steps, dt, np.vstack([self.model.output_matrix @ state, state]))
        return stacked

    def delayed(self, dt: float) -> np.ndarray:
        """A delayed plant's step dt: (p, v, z(t + dt), v_f(t + dt), v_f'(t + dt)) = this @
        (z, u, d, q), with q the heat release at the step's four nodes; shape
        (2S + 2N + 2, 2N + K + N + 4). The last two rows are psi_f applied to the state's."""
        stacked = self.delayed_steps.get(dt)
        if stacked is None:
            phi, gamma, w = self.discretisation(dt)
            state = np.hstack([phi, gamma @ self.model.input_matrix, gamma, w])
            n = self.model.params.n_modes
            heater = np.zeros((2, 2 * n))
            heater[0, :n] = heater[1, n:] = self.model.psi_f
            stacked = _remember(self.delayed_steps, dt, np.vstack([self.model.output_matrix @ state, state,
                                                                   heater @ state]))
        return stacked


class DuctSimulation:
    """The duct's state and its integration in time.

    Args:
        params: the duct; validated here.
        eta_start, eta_dot_start: initial modal state, shape (N,) each.
        start_time: t0.
        max_step: the longest internal step (> 0); the "expanded" variant is exact at
            any step and takes one internal step per call.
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
        self._tau = params.tau  # every delayed step needs it
        n = params.n_modes
        self._n_modes, self._n_actuators, self._n_sensors = n, params.n_actuators, params.n_sensors
        self._no_disturbance = np.zeros(n)
        self._no_disturbance.flags.writeable = False
        self.max_step = float(max_step)
        delayed = uses_true_delay(params.heat_release)
        if params.tau > 0 and delayed:
            self.max_step = min(self.max_step, params.tau)
        self.time = float(start_time)
        self.start_time = self.time
        self._z_start = 2 * params.n_sensors  # the state's place in a step's outputs (p, v, z)
        self._matrices = StepMatrices(self.model)
        self._delayed_steps = self._matrices.delayed_steps  # looked up in the step itself
        self._set_state_vector(np.concatenate([initial_values("eta_start", eta_start, n),
                                               initial_values("eta_dot_start", eta_dot_start, n)]))
        # the delayed heat release, when it is a forcing over the step (not in the matrix)
        self._forcing = delayed and params.tau > 0
        self._rk4_only = params.heat_release == "kings_law" and params.tau == 0.0
        self.history: DelayHistory | None = None
        kings = self._forcing and params.heat_release == "kings_law"  # the wire's flow may reverse
        self._reversals = ReversalSteps.of(self.model) if kings else None
        if self._forcing:
            self.history = DelayHistory(self.time, *self._heater_velocity(), level=-ONE_THIRD if kings else None)
            self._delayed_q = delayed_heat_release(params.heat_release, self.model.kings_constant)
            self._delayed_input, self._delayed_input_parts = delayed_step_input(n, params.n_actuators)
        # after the last breakpoint (t0 + 2 tau) no step needs to look for one
        self._last_breakpoint = self.time + 2 * params.tau if self._forcing else -math.inf
        self._pending: float | None = None  # delayed v_f at the next step's start

    @property
    def params(self) -> DuctParameters:
        return self.model.params

    def _set_state_vector(self, z: np.ndarray) -> None:
        """z, shape (2N,), with its noise-free readings C z before it (as a step's product
        gives both: StepMatrices): the outputs (p, v, z) in one array, z a view of it."""
        self._outputs = np.concatenate((self.model.output_matrix.dot(z), z))
        self.z = self._outputs[self._z_start:]

    @property
    def eta(self) -> np.ndarray:
        """Modal amplitudes, shape (N,) (a view of the state; do not modify)."""
        return self.z[: self._n_modes]

    @property
    def eta_dot(self) -> np.ndarray:
        """Modal rates, shape (N,) (a view of the state; do not modify)."""
        return self.z[self._n_modes:]

    def _heater_velocity(self) -> tuple[float, float]:
        return float(self.model.psi_f.dot(self.eta)), float(self.model.psi_f.dot(self.eta_dot))

    def _breakpoints(self, t_end: float) -> list[float]:
        if self.time >= self._last_breakpoint:
            return []
        tau = self.params.tau
        return [b for b in (self.start_time + tau, self.start_time + 2 * tau) if self.time < b < t_end]

    def step(self, h: float, actuator, disturbance=None) -> None:
        """Advance by h with actuator signals u (shape (K,)) and modal disturbance
        accelerations d (shape (N,)) held constant."""
        if not (math.isfinite(h) and h > 0):
            raise ValueError(f"step size must be finite and > 0, got {h!r}")
        u = _vector(actuator, self._n_actuators, "actuator", "K")
        d = self._no_disturbance if disturbance is None else _vector(disturbance, self._n_modes, "disturbance", "N")
        self.advance(h, u, d)

    def advance(self, h: float, u: np.ndarray, d: np.ndarray) -> None:
        """:meth:`step` without its checks, for a caller that guarantees them: h finite
        and > 0, u and d float arrays of shapes (K,) and (N,) (a plant FMU: its binary
        checks h, its inputs are such arrays, and the checks would be a noticeable part of
        a co-simulated step)."""
        t_end = self.time + h
        if not (self._forcing or self._rk4_only):  # linear: exact in one step
            self._outputs = outputs = self._matrices.linear(h).dot(np.concatenate((self.z, u, d)))
            self.z = outputs[self._z_start:]
            self.time = t_end
            self.steps += 1
            return
        if self._forcing and self.time >= self._last_breakpoint and (t_end - self.time) / self.max_step - 1e-9 <= 1:
            self._exponential_step(t_end, u, d)  # the usual case: one sub-step, no breakpoint ahead
        else:
            self._sub_steps(t_end, u, d)
        self.time = t_end
        self.steps += 1

    def _sub_steps(self, t_end: float, u: np.ndarray, d: np.ndarray) -> None:
        """Equal sub-steps no longer than max_step between the breakpoints up to t_end."""
        held = self.model.input_matrix.dot(u) + d if self._rk4_only else None  # RK4's forcing
        edges = [self.time, *self._breakpoints(t_end), t_end]
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            n_sub = max(1, math.ceil((b - a) / self.max_step - 1e-9))
            dt = (b - a) / n_sub
            for i in range(n_sub):
                t_next = b if i == n_sub - 1 else a + (i + 1) * dt
                if held is not None:  # RK4 only
                    self._rk4(t_next - self.time, held)
                else:
                    self._exponential_step(t_next, u, d)
                self.time = t_next

    def _exponential_step(self, t_next: float, u: np.ndarray, d: np.ndarray) -> None:
        tau, dt = self._tau, t_next - self.time
        s0, history = self.time - tau, self.history
        assert history is not None  # the delayed variants keep one
        if self._reversals is not None:  # near a reversal of the wire's flow Q behaves as sqrt|t - t*|
            reversals = self._reversals.near(history, s0, t_next - tau)
            if reversals:
                self._reversal_step(t_next, [r + tau for r in reversals], u, d)
                return
        # v_f at the four delayed nodes, as Python floats (for four values numpy only adds
        # overhead); the first is where the last step ended, the last where the next starts
        v = history.values((s0 + dt / 3.0, s0 + 2.0 * dt / 3.0, t_next - tau))
        v.insert(0, history.value(s0) if self._pending is None else self._pending)
        x, (z_part, u_part, d_part, q_part) = self._delayed_input, self._delayed_input_parts
        x[z_part], x[u_part], x[d_part], x[q_part] = self.z, u, d, self._delayed_q(v)
        stacked = self._delayed_steps.get(dt)  # the cache looked up here: this runs every step
        after = (self._matrices.delayed(dt) if stacked is None else stacked).dot(x)
        end = self._z_start + 2 * self._n_modes
        self._outputs, self.z = after[:end], after[self._z_start:end]
        self._pending = v[3]  # where the next step starts
        history.append(t_next, *after[end:].tolist())  # v_f, v_f' at t_next
        history.discard_before(t_next - tau)

    def _reversal_step(self, t_next: float, reversals: list[float], u: np.ndarray, d: np.ndarray) -> None:
        """A step near reversals t* of the wire's flow (ReversalSteps): exact in the
        acoustics, Phi z + Gamma (g u + d) + the integral of e^{A (t + dt - s)} w Q(s) ds
        by :func:`reversal_quadrature` about the nearest t*."""
        history, tau, start = self.history, self._tau, self.time
        assert history is not None and self._reversals is not None
        phi, gamma, _ = self._matrices.discretisation(t_next - start)
        nearest = min(reversals, key=lambda r: abs(r - 0.5 * (start + t_next)))
        times, weights = reversal_quadrature(start, t_next, nearest)
        q = np.array(self._delayed_q(history.values([s - tau for s in times])))
        z = (phi.dot(self.z) + gamma.dot(self.model.input_matrix.dot(u) + d)
             + self._reversals.applied(t_next - np.array(times)).dot(weights * q))
        self._set_state_vector(z)
        history.append(t_next, *self._heater_velocity())
        self._pending = None  # the next step reads its first node from the history
        history.discard_before(t_next - tau)

    def _rk4(self, dt: float, held: np.ndarray) -> None:
        """Classical RK4 on the full right-hand side (King's law without delay)."""
        self._set_state_vector(rk4_step(self.model, self.z, dt, held))

    # --- outputs -----------------------------------------------------------------------

    def velocities(self) -> np.ndarray:
        """v at the sensors, noise-free, shape (S,) (a copy)."""
        return self._outputs[self._n_sensors:self._z_start].copy()

    def pressures(self) -> np.ndarray:
        """p at the sensors, noise-free, shape (S,) (a copy)."""
        return self._outputs[:self._n_sensors].copy()

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        """(pressure, velocity) at the sensors with the configured noise, each shape (S,)."""
        readings = np.empty(2 * self._n_sensors)
        self.measure_into(readings)
        return readings[:self._n_sensors], readings[self._n_sensors:]

    def measure_into(self, out: np.ndarray) -> None:
        """:meth:`measure` written into ``out``, shape (2S,): pressure, then velocity."""
        out[:] = self._outputs[:self._z_start]  # C z, made with z by the step's product
        if self.noise_std != 0.0:
            self._add_noise(out)

    def outputs_into(self, out: np.ndarray) -> None:
        """The array outputs of PLANT_OUTPUTS written into ``out``, shape (2S + 2N,):
        :meth:`measure`'s pressure and velocity, then eta and eta_dot (a plant FMU's
        output ports, every step: one copy)."""
        out[:] = self._outputs
        if self.noise_std != 0.0:
            self._add_noise(out[:self._z_start])

    def _add_noise(self, readings: np.ndarray) -> None:
        noise_p, noise_v = sensor_noise(self.noise_seed, self.steps, self._n_sensors, self.noise_std)
        readings += np.concatenate([noise_p, noise_v])

    def acoustic_energy(self) -> float:
        """E = 1/4 sum_j (eta_j^2 + eta_dot_j^2 / (j pi)^2) (see plant.modes.acoustic_energy)."""
        return float(self.z.dot(self.model.energy_weights * self.z))

    # --- state (for FMI get/set state and refused steps) ---------------------------------

    def checkpoint(self) -> tuple:
        """A cheap marker of the current state for :meth:`rollback` (no copies)."""
        return (self.time, self.steps, self._outputs, self._pending,
                None if self.history is None else self.history.checkpoint())

    def rollback(self, mark: tuple) -> None:
        """Return to the state of :meth:`checkpoint` (after steps that must not count)."""
        self.time, self.steps, outputs, self._pending, history = mark
        self._outputs, self.z = outputs, outputs[self._z_start:]
        if history is not None and self.history is not None:
            self.history.rollback(history)

    def get_state(self) -> dict[str, np.ndarray]:
        """Everything that determines the future, and the readings as the last step made
        them (C z to round-off): a dict of numpy arrays (copies)."""
        state = {"time": np.array(self.time), "steps": np.array(self.steps), "z": self.z.copy(),
                 "readings": self._outputs[:self._z_start].copy(),
                 "pending": np.array([] if self._pending is None else [self._pending], dtype=float)}
        if self.history is not None:
            state.update({f"history_{k}": v for k, v in self.history.to_arrays().items()})
        return state

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore a state from :meth:`get_state`, bit for bit."""
        self.time = float(state["time"])
        self.steps = int(state["steps"])
        self._outputs = np.concatenate((np.array(state["readings"], dtype=float), np.array(state["z"], dtype=float)))
        self.z = self._outputs[self._z_start:]
        pending = np.asarray(state["pending"], dtype=float)
        self._pending = float(pending[0]) if pending.size else None
        if self.history is not None:
            self.history = DelayHistory.from_arrays(
                {k: state[f"history_{k}"] for k in ("t", "v", "dv", "start_time", "crossings")}, self.history.level
            )


PLANT_OUTPUTS = ("pressure", "velocity", "eta", "eta_dot", "acoustic_energy")
"""The plant's outputs, in the order its FMU declares them (plant/fmu.py loops over
this): pressure[i], velocity[i] (i = 1..S), eta[j], eta_dot[j] (j = 1..N), acoustic_energy."""


def plant_outputs(sim: DuctSimulation) -> dict[str, Any]:
    """The values of :data:`PLANT_OUTPUTS` now: arrays of shape (S,) or (N,), one float."""
    pressure, velocity = sim.measure()
    return {"pressure": pressure, "velocity": velocity, "eta": sim.eta, "eta_dot": sim.eta_dot,
            "acoustic_energy": sim.acoustic_energy()}


SIMULATION_VALUE_NAMES = DUCT_VALUE_NAMES + (
    "eta_start",
    "eta_dot_start",
    "max_internal_step",
    "noise_std",
    "noise_seed",
)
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
