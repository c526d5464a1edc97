"""The learning-enabled robust controller of Reyhanoglu & Jafari (spec §5).

With the nominal model f_hat(z) = -M_hat^-1 (G_hat z1 + C_hat z2), g_hat = M_hat^-1 B_hat
(from :func:`plant.modes.modal_matrices`, with M_hat = s M):

    u = g_hat^-1 ( -f_hat(z) - k1 z1 - k2 z2 - d_hat )          (pseudo-inverse for K > N)

The gains k1, k2 and the disturbance estimate d_hat descend the gradient of
C = c^T c / 2, c = z2' + k2d z2 + k1d z1 (the target error dynamics):

    k1' = a1 c^T z1,   k2' = a2 c^T z2,   d_hat' = a_d c

Sampled with period h: at sample n >= 1, z2' is estimated by the backward difference of
the reconstructed eta_dot, the learning state is advanced by explicit Euler over h, and
then u_n is computed with the updated values and held on [t_n, t_n + h). Sample 0 only
computes u_0.

The per-step products use ndarray.dot rather than @: on arrays of a few elements it
costs half as much, and a co-simulation calls them every communication step.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from ..plant.memo import read_only, remembered
from ..plant.modes import modal_matrices
from ..plant.parameters import DUCT_VALUE_NAMES, DuctParameters, duct_parameters_from_values


@dataclass(frozen=True, eq=False)  # compared and hashed as an object: a cache key (_remembered_parts)
class NominalModel:
    """The controller's model of the plant: z2' = f_hat(z) + g_hat u (N modes, K actuators).

    Attributes:
        stiffness: M_hat^-1 G_hat, shape (N, N)
        damping: M_hat^-1 C_hat, shape (N, N)
        input_matrix: g_hat = M_hat^-1 B_hat, shape (N, K)
        input_inverse: g_hat^-1 (K = N) or its Moore-Penrose pseudo-inverse (K > N), shape (K, N)
        mass_scale: s of M_hat = s M
        linearising_gain: g_hat^-1 [M_hat^-1 G_hat, M_hat^-1 C_hat], shape (K, 2N): the
            command -g_hat^-1 f_hat(z) as one product with z = (z1, z2), precomputed
    """

    stiffness: np.ndarray
    damping: np.ndarray
    input_matrix: np.ndarray
    input_inverse: np.ndarray
    mass_scale: float
    linearising_gain: np.ndarray

    def drift(self, z1: np.ndarray, z2: np.ndarray) -> np.ndarray:
        """f_hat(z) = -(M_hat^-1 G_hat z1 + M_hat^-1 C_hat z2), shape (N,)."""
        return -(self.stiffness.dot(z1) + self.damping.dot(z2))


@remembered(maxsize=16)
def nominal_model(params: DuctParameters, mass_scale: float = 1.0) -> NominalModel:
    """The nominal model from the plant's parameters and the mass factor s (spec §5).

    Raises ValueError for K < N (the law cannot place N accelerations with fewer
    actuators) and for a g_hat that is singular or numerically so (condition > 1e12).
    Made once per (params, s) (a controller FMU makes one at each initialisation), with
    read-only arrays.
    """
    n, k = params.n_modes, params.n_actuators
    if k < n:
        raise ValueError(f"the controller needs K >= N actuators (K = {k}, N = {n}): g_hat has no right inverse")
    mats = modal_matrices(params, mass_scale)
    stiffness, damping = mats.f_matrices
    g = mats.input_matrix
    singular_values = np.linalg.svd(g, compute_uv=False)
    if singular_values[-1] <= 1e-12 * singular_values[0]:
        raise ValueError(
            f"the nominal input matrix g_hat is singular for x_actuator = {params.x_actuator} "
            "(an actuator on a node of some mode, or two actuators coupled alike to all modes)"
        )
    inverse = np.linalg.inv(g) if k == n else np.linalg.pinv(g)
    linearising_gain = inverse @ np.hstack([stiffness, damping])
    read_only(stiffness, damping, g, inverse, linearising_gain)
    return NominalModel(stiffness, damping, g, inverse, float(mass_scale), linearising_gain)


@dataclass(frozen=True)
class LearningSettings:
    """Target gains and learning rates (spec §6 defaults).

    Attributes:
        k1d, k2d: target closed-loop gains of c = z2' + k2d z2 + k1d z1
        alpha1, alpha2, alpha_d: learning rates of k1, k2, d_hat (>= 0; all 0 gives the
            fixed-gain feedback-linearising controller)
        u_max: actuator saturation |u_k| <= u_max; 0 means no saturation
    """

    k1d: float = 1.1
    k2d: float = 1.5
    alpha1: float = 1.5
    alpha2: float = 1.2
    alpha_d: float = 1.5
    u_max: float = 0.0

    def validate(self) -> None:
        """Raise ValueError naming the first setting out of range."""
        for name in ("k1d", "k2d"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")
        for name in ("alpha1", "alpha2", "alpha_d", "u_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")

    def fixed_gain(self) -> LearningSettings:
        """The same settings with learning off (alpha = 0): the baseline controller."""
        return replace(self, **dict.fromkeys(LEARNING_RATES, 0.0))


LEARNING_RATES = {"alpha1": "k1", "alpha2": "k2", "alpha_d": "d_hat"}
"""LearningSettings' learning rates, each with what it learns: the settings that are 0 in
the fixed-gain controller (fixed_gain, FixedGainController)."""


@dataclass
class LearningState:
    """What the controller learns: the gains k1, k2 and the disturbance estimate d_hat (N,)."""

    k1: float = 1.0
    k2: float = 1.0
    d_hat: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def copy(self) -> LearningState:
        return LearningState(self.k1, self.k2, self.d_hat.copy())


def stability_condition(k1: float, k2: float, settings: LearningSettings) -> bool:
    """Paper eq. (30): (k2 + a_d)(k1 + a_d k2d) > k1d a_d. Necessary, not sufficient."""
    a_d = settings.alpha_d
    return (k2 + a_d) * (k1 + a_d * settings.k2d) > settings.k1d * a_d


def target_error(z1: np.ndarray, z2: np.ndarray, z2_dot: np.ndarray, settings: LearningSettings) -> np.ndarray:
    """c = z2' + k2d z2 + k1d z1, shape (N,)."""
    return z2_dot + settings.k2d * z2 + settings.k1d * z1


def cost(c: np.ndarray) -> float:
    """C = c^T c / 2."""
    return 0.5 * float(c.dot(c))


def cost_gradient(c: np.ndarray, z1: np.ndarray, z2: np.ndarray) -> tuple[float, float, np.ndarray]:
    """(dC/dk1, dC/dk2, dC/dd_hat) with dc/dk_i = -z_i and dc/dd_hat = -I (spec §5)."""
    return -float(c.dot(z1)), -float(c.dot(z2)), -c


def gain_update(k1: float, k2: float, c_z1: float, c_z2: float, h: float, settings: LearningSettings
                ) -> tuple[float, float]:
    """The gains after one explicit-Euler step of gradient descent over h, from c^T z1 and
    c^T z2: k <- k - h alpha dC/dk with dC/dk_i = -c^T z_i (:func:`cost_gradient`),
    written k + h alpha c^T z_i (the same numbers to the last bit: negation is exact)."""
    return k1 + h * settings.alpha1 * c_z1, k2 + h * settings.alpha2 * c_z2


def estimate_update(d_hat: np.ndarray, c: np.ndarray, h: float, settings: LearningSettings) -> np.ndarray:
    """d_hat after one explicit-Euler step over h: d_hat - h alpha_d dC/dd_hat = d_hat + h alpha_d c."""
    return d_hat + h * settings.alpha_d * c


def learning_update(
    state: LearningState, c: np.ndarray, z1: np.ndarray, z2: np.ndarray, h: float, settings: LearningSettings
) -> LearningState:
    """One explicit-Euler step of gradient descent over h: theta <- theta - h alpha dC/dtheta
    (:func:`gain_update`, :func:`estimate_update`)."""
    k1, k2 = gain_update(state.k1, state.k2, float(c.dot(z1)), float(c.dot(z2)), h, settings)
    return LearningState(k1, k2, estimate_update(state.d_hat, c, h, settings))


def control_law(
    model: NominalModel, state: LearningState, z1: np.ndarray, z2: np.ndarray, u_max: float = 0.0
) -> np.ndarray:
    """u = g_hat^-1 (-f_hat(z) - k1 z1 - k2 z2 - d_hat), clipped to |u_k| <= u_max if u_max > 0; shape (K,).

    Computed as linearising_gain @ (z1, z2) - g_hat^-1 (k1 z1 + k2 z2 + d_hat): the
    same law in fewer operations on small arrays (the controller runs every step)."""
    u = (model.linearising_gain.dot(np.concatenate((z1, z2)))
         - model.input_inverse.dot(state.k1 * z1 + state.k2 * z2 + state.d_hat))
    return np.clip(u, -u_max, u_max) if u_max > 0 else u


def linear_map(function, n_in: int) -> np.ndarray:
    """The matrix of a linear ``function`` of a vector of ``n_in`` values: its columns are
    the function's values at the unit vectors, all taken in one call on the identity
    (``function`` acts on a matrix column by column, as numpy's products and sums do;
    a controller makes four such matrices each time it is initialised)."""
    return function(np.eye(n_in))


def sample_matrix(model: NominalModel, settings: LearningSettings, h: float) -> np.ndarray:
    """What a sample over the interval ``h`` computes linearly, as one matrix built from
    the equations above (:func:`target_error`, :func:`estimate_update`,
    :func:`control_law`): from v = (z1, z2, z2 of the previous sample, d_hat), shape
    (4N,), its product gives, stacked: z1, z2, c with z2' by the backward difference
    (N each), the updated d_hat = d_hat + h alpha_d c (N), the command for k1 = k2 = 0
    with that d_hat, and the command's change per unit of k1 and of k2 (K each) — so
    that with the updated gains u = (1, k1, k2) . those three K-blocks, and
    (c^T z1, c^T z2, c^T c) is one product of the first three N-blocks with c.
    Shape (4N + 3K, 4N)."""
    return linear_map(_sample_rows(model, settings, 1.0 / h, h), 4 * model.stiffness.shape[0])


def _sample_rows(model: NominalModel, settings: LearningSettings, inverse_h: float, h: float):
    """The function v -> a sample's stacked rows (:func:`sample_matrix`), with the
    backward difference's 1/h and the Euler step's h as two numbers."""
    n = model.stiffness.shape[0]

    def command(k1: float, k2: float, z1, z2, d_hat):
        return control_law(model, LearningState(k1, k2, d_hat), z1, z2)

    def rows(v: np.ndarray) -> np.ndarray:
        z1, z2, z2_before, d_hat = v[:n], v[n:2 * n], v[2 * n:3 * n], v[3 * n:]
        c, zero = target_error(z1, z2, (z2 - z2_before) * inverse_h, settings), np.zeros_like(z1)
        d_hat_after = estimate_update(d_hat, c, h, settings)
        return np.concatenate((z1, z2, c, d_hat_after, command(0.0, 0.0, z1, z2, d_hat_after),
                               command(1.0, 0.0, z1, z2, zero) - command(0.0, 0.0, z1, z2, zero),
                               command(0.0, 1.0, z1, z2, zero) - command(0.0, 0.0, z1, z2, zero)))

    return rows


def sample_matrix_parts(model: NominalModel, settings: LearningSettings) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) such that sample_matrix(model, settings, h) = A + B / h + C h for every
    h > 0, so that the matrix of a new interval costs three array operations instead of
    4N evaluations of the law (a variable step makes one at every step). A sample's rows are
    bilinear in the backward difference's p = 1/h and the Euler step's q = h:
    F(p, q) = F00 + p Fp + q Fq + p q Fpq, with p q = 1; the four matrices from F at
    p, q in {0, 1}, where nothing is scaled and so nothing rounds more than F itself."""
    n = model.stiffness.shape[0]
    f = {(p, q): linear_map(_sample_rows(model, settings, p, q), 4 * n) for p in (0.0, 1.0) for q in (0.0, 1.0)}
    f_p, f_q = f[1.0, 0.0] - f[0.0, 0.0], f[0.0, 1.0] - f[0.0, 0.0]
    f_pq = f[1.0, 1.0] - f[1.0, 0.0] - f[0.0, 1.0] + f[0.0, 0.0]
    return f[0.0, 0.0] + f_pq, f_p, f_q


def fold_feedback(parts: tuple[np.ndarray, ...], feedback_map: np.ndarray) -> tuple[np.ndarray, ...]:
    """The parts of :func:`sample_matrix_parts` for a sample that takes, instead of the
    modal state z = (z1, z2), a feedback y with z = F y (``feedback_map``, shape (2N, R)):
    each part's first 2N columns (those of z1, z2) times F, so that the estimate and the
    sample are one product. Each part's shape (4N + 3K, 4N) becomes (4N + 3K, R + 2N)."""
    z_dim = feedback_map.shape[0]
    return tuple(np.hstack([part[:, :z_dim] @ feedback_map, part[:, z_dim:]]) for part in parts)


@remembered(maxsize=16)
def _remembered_parts(model: NominalModel, settings: LearningSettings) -> tuple[np.ndarray, ...]:
    """sample_matrix_parts(model, settings), made once per model object (nominal_model
    makes one per parameters) and settings, read-only."""
    parts = sample_matrix_parts(model, settings)
    read_only(*parts)
    return parts


_SAMPLE_MATRICES_KEPT = 64
"""Sample matrices a controller keeps, one per interval between samples: a master's
t_n = t_0 + n h gives intervals that differ from h by round-off (14 distinct ones in
case1's 5000 steps, 25 in 10^7 steps of 0.01)."""


class LearningController:
    """The sampled controller: call :meth:`sample` (or :meth:`sample_feedback`) once per
    communication point.

    Args:
        model: the nominal model.
        settings: target gains and learning rates (validated).
        k1_start, k2_start: initial gains; d_hat_start: initial d_hat, shape (N,) (default 0).
        feedback_map: F, shape (2N, R): what :meth:`sample_feedback` takes is a feedback y
            of R values with (z1, z2) = F y (a ModalEstimator's readings_map over the
            readings (p, v), say); default the identity, y = (z1, z2).
    """

    def __init__(self, model: NominalModel, settings: LearningSettings = LearningSettings(),
                 k1_start: float = 1.0, k2_start: float = 1.0, d_hat_start=None, feedback_map=None):
        settings.validate()
        n = model.stiffness.shape[0]
        for name, value in (("k1_start", k1_start), ("k2_start", k2_start)):
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")
        d_hat = np.zeros(n) if d_hat_start is None else np.array(d_hat_start, dtype=float).reshape(-1)
        if d_hat.shape != (n,) or not np.all(np.isfinite(d_hat)):
            raise ValueError(f"d_hat_start must be {n} finite values, got {d_hat.tolist()}")
        self.model = model
        self.settings = settings
        self.learning = LearningState(float(k1_start), float(k2_start), d_hat)
        self.samples = 0
        self.last_time = math.nan
        self.last_z2 = np.zeros(n)
        self.last_cost = 0.0
        self.command = np.zeros(model.input_matrix.shape[1])
        self.feedback_map = np.eye(2 * n) if feedback_map is None else np.array(feedback_map, dtype=float)
        shape = self.feedback_map.shape
        if len(shape) != 2 or shape[0] != 2 * n or not np.all(np.isfinite(self.feedback_map)):
            raise ValueError(f"feedback_map must be a finite matrix of 2N = {2 * n} rows, "
                             f"got shape {shape}")
        # a sample's linear part as one product with a matrix for its interval, made from
        # these parts (sample_matrix_parts; folded with F for a feedback) and kept
        # (_SAMPLE_MATRICES_KEPT); no state. Keyed by what the sample takes: without a
        # map, a feedback is the modal state, and both share the parts and the matrices.
        parts = _remembered_parts(model, settings)
        modal: dict[float, np.ndarray] = {}
        self._sample_parts = {"modal": parts, "feedback": parts if feedback_map is None
                              else fold_feedback(parts, self.feedback_map)}
        self._sample_matrices = {"modal": modal, "feedback": modal if feedback_map is None else {}}
        self._n, self._k = n, model.input_matrix.shape[1]
        self._gains = np.ones(3)

    @property
    def stability_condition_met(self) -> bool:
        return stability_condition(self.learning.k1, self.learning.k2, self.settings)

    def preview(self, z1: np.ndarray, z2: np.ndarray) -> np.ndarray:
        """The command for the current gains without taking a sample (for initial outputs)."""
        return control_law(self.model, self.learning, z1, z2, self.settings.u_max)

    def sample(self, t: float, z1: np.ndarray, z2: np.ndarray) -> np.ndarray:
        """Take sample n at time t from the modal state (z1, z2) = (eta, eta_dot): update
        the learning state (n >= 1), then return and hold u_n, shape (K,)."""
        return self._take(t, (z1, z2), "modal")

    def sample_feedback(self, t: float, feedback: np.ndarray) -> np.ndarray:
        """:meth:`sample` from the feedback y, shape (R,), with (z1, z2) = F y
        (``feedback_map``): the estimate and the sample in one product (an FMU's sensor
        readings, every step)."""
        return self._take(t, (feedback,), "feedback")

    def _take(self, t: float, inputs: tuple[np.ndarray, ...], basis: str) -> np.ndarray:
        if self.samples == 0:
            z = np.concatenate(inputs, dtype=float) if basis == "modal" else self.feedback_map.dot(inputs[0])
            n = self._n
            self.command = control_law(self.model, self.learning, z[:n], z[n:], self.settings.u_max)
            self.last_z2 = z[n:]
        else:
            self.command = self._learn_and_command(t, inputs, basis)  # sets last_z2
        self.last_time = float(t)
        self.samples += 1
        return self.command

    def _learn_and_command(self, t: float, inputs: tuple[np.ndarray, ...], basis: str) -> np.ndarray:
        """Sample n >= 1: the learning update over h = t - t_(n-1), then u_n; every linear
        part in one product with the matrix for h (sample_matrix, made from its parts,
        for the ``basis`` the ``inputs`` are in), the rest on floats."""
        h = t - self.last_time
        if not h > 0:
            raise ValueError(f"sample at t = {t!r} is not after the previous one at t = {self.last_time!r}")
        matrices = self._sample_matrices[basis]
        matrix = matrices.get(h)
        if matrix is None:
            if len(matrices) >= _SAMPLE_MATRICES_KEPT:  # the oldest goes first
                del matrices[next(iter(matrices))]
            constant, per_inverse_h, per_h = self._sample_parts[basis]
            matrix = matrices[h] = constant + per_inverse_h * (1.0 / h) + per_h * h
        n, settings, learning = self._n, self.settings, self.learning
        r = matrix.dot(np.concatenate((*inputs, self.last_z2, learning.d_hat)))
        c_z1, c_z2, c_c = r[:3 * n].reshape(3, n).dot(r[2 * n:3 * n]).tolist()
        self.last_cost = 0.5 * c_c  # C = c^T c / 2 (cost)
        k1, k2 = gain_update(learning.k1, learning.k2, c_z1, c_z2, h, settings)
        self.learning = LearningState(k1, k2, r[3 * n:4 * n])
        self.last_z2 = r[n:2 * n]  # z2 itself: its rows of the matrix are z2's (unit rows, or F's)
        gains = self._gains  # (1, k1, k2), written here only (cheaper than a new array)
        gains[1], gains[2] = k1, k2
        u = gains.dot(r[4 * n:].reshape(3, self._k))
        return np.clip(u, -settings.u_max, settings.u_max) if settings.u_max > 0 else u

    def checkpoint(self) -> tuple:
        """A cheap marker for :meth:`rollback`: sample() replaces, never mutates, its state."""
        return (self.learning, self.samples, self.last_time, self.last_z2, self.last_cost, self.command)

    def rollback(self, mark: tuple) -> None:
        self.learning, self.samples, self.last_time, self.last_z2, self.last_cost, self.command = mark

    def get_state(self) -> dict[str, np.ndarray]:
        """Everything that determines the future, as numpy arrays (copies)."""
        return {
            "k1": np.array(self.learning.k1), "k2": np.array(self.learning.k2),
            "d_hat": self.learning.d_hat.copy(), "samples": np.array(self.samples),
            "last_time": np.array(self.last_time), "last_z2": self.last_z2.copy(),
            "last_cost": np.array(self.last_cost), "command": self.command.copy(),
        }

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        self.learning = LearningState(float(state["k1"]), float(state["k2"]), np.array(state["d_hat"], dtype=float))
        self.samples = int(state["samples"])
        self.last_time = float(state["last_time"])
        self.last_z2 = np.array(state["last_z2"], dtype=float)
        self.last_cost = float(state["last_cost"])
        self.command = np.array(state["command"], dtype=float)


CONTROLLER_OUTPUTS = ("actuator", "k1", "k2", "d_hat", "cost", "stability_condition_met", "held_commands")
"""The controller's outputs, in the order its FMU declares them (controller/fmu.py loops
over this): actuator[k] (k = 1..K), k1, k2, d_hat[j] (j = 1..N), cost, the stability
condition (Boolean) and the count of held commands (Integer)."""

START_DEFAULTS = {"mass_scale": 1.0, "k1_start": 1.0, "k2_start": 1.0}
"""The controller's values beside its LearningSettings when none is given: the nominal
model's mass factor s and the initial gains (the FMU's defaults, the figures' captions)."""

CONTROLLER_VALUE_NAMES = (
    *(n for n in DUCT_VALUE_NAMES if n != "heat_release"),
    "mass_scale", *(f.name for f in fields(LearningSettings)), "k1_start", "k2_start", "d_hat_start",
)
"""The names (as the controller FMU names its parameters) that
:func:`learning_controller_from_values` takes."""


def learning_controller_from_values(
    n_modes: int, n_actuators: int, n_sensors: int, values: Mapping[str, Any], feedback_map=None
) -> LearningController:
    """A LearningController from values named as the controller FMU's parameters; missing
    names keep the spec defaults. The nominal model is the expanded one (spec §5).
    ``feedback_map``: see LearningController."""
    unknown = sorted(set(values) - set(CONTROLLER_VALUE_NAMES))
    if unknown:
        raise ValueError(f"unknown controller parameter(s) {', '.join(unknown)}")
    duct = duct_parameters_from_values(
        n_modes, n_actuators, n_sensors,
        {k: v for k, v in values.items() if k in DUCT_VALUE_NAMES} | {"heat_release": "expanded"},
    )
    settings = LearningSettings(**{f.name: float(values[f.name]) for f in fields(LearningSettings) if f.name in values})
    return LearningController(
        nominal_model(duct, float(values.get("mass_scale", START_DEFAULTS["mass_scale"]))), settings,
        float(values.get("k1_start", START_DEFAULTS["k1_start"])),
        float(values.get("k2_start", START_DEFAULTS["k2_start"])), values.get("d_hat_start"),
        feedback_map,
    )
