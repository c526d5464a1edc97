"""A standard baseline beside the learning law: linear-quadratic state feedback (LQR) on
the controller's nominal modal model (the expanded plant of spec §3 with M_hat = s M).

With z = (z1, z2) = (eta, eta_dot) the nominal model is z' = A z + B u,

    A = [[0, I], [-M_hat^-1 G_hat, -M_hat^-1 C_hat]],   B = [[0], [g_hat]],

and the gain K (shape (K, 2N)) minimises the integral of z^T Q z + u^T R u with the
diagonal weights Q = diag(q_eta, q_eta_dot), R = diag(r_actuator): K = R^-1 B^T P with
P the stabilising solution of the continuous algebraic Riccati equation (scipy). Sampled
as the learning controller is: at each communication point u_n = -K z_n, clipped to
|u_k| <= u_max when u_max > 0, held over the step. Unlike the learning law it needs no
right inverse of g_hat, so K < N actuators is allowed when the pair (A, B) is stabilisable.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..plant.modes import modal_matrices
from ..plant.parameters import DUCT_VALUE_NAMES, DuctParameters, duct_parameters_from_values

STABILISABLE_MARGIN = 1e-9
"""How far from uncontrollable an eigenvalue with Re >= 0 must be: the smallest singular
value of [A - lambda I, B] relative to the norm of [A, B] (the PBH test)."""


@dataclass(frozen=True)
class LqrWeights:
    """Diagonal LQR weights (each entry finite and > 0: Q and R positive definite).

    Attributes:
        q_eta: weights of the modal amplitudes eta_j, shape (N,)
        q_eta_dot: weights of the modal rates d eta_j/dt, shape (N,)
        r_actuator: weights of the commands u_k, shape (K,)
    """

    q_eta: tuple[float, ...]
    q_eta_dot: tuple[float, ...]
    r_actuator: tuple[float, ...]

    def validate(self, n_modes: int, n_actuators: int) -> None:
        """Raise ValueError naming the first weight of the wrong size or not > 0."""
        for name, size in (("q_eta", n_modes), ("q_eta_dot", n_modes), ("r_actuator", n_actuators)):
            values = getattr(self, name)
            if len(values) != size:
                raise ValueError(f"{name} needs {size} values, got {len(values)}")
            for i, value in enumerate(values, start=1):
                if not (math.isfinite(value) and value > 0):
                    raise ValueError(f"{name}[{i}] = {value!r}: LQR weights must be finite and > 0 "
                                     "(Q and R positive definite)")


def default_weights(n_modes: int, n_actuators: int) -> LqrWeights:
    """Q = I, R = 1e-3 I: on the default duct's nominal model closed-loop poles at
    -1.58 +- 1.81i and -4.06 +- 5.62i, gains up to 27.6 (docs/controllers.md)."""
    return LqrWeights((1.0,) * n_modes, (1.0,) * n_modes, (1e-3,) * n_actuators)


def nominal_state_space(params: DuctParameters, mass_scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the nominal modal model z' = A z + B u, shapes (2N, 2N) and (2N, K)."""
    mats = modal_matrices(params, mass_scale)
    n = params.n_modes
    return mats.state_matrix(), np.vstack([np.zeros((n, params.n_actuators)), mats.input_matrix])


def check_stabilisable(a: np.ndarray, b: np.ndarray) -> None:
    """Raise ValueError if a mode of A with Re >= 0 cannot be moved by B (PBH test)."""
    scale = np.linalg.norm(np.hstack([a, b]), 2)
    for eigenvalue in np.linalg.eigvals(a):
        if eigenvalue.real < -STABILISABLE_MARGIN * scale:  # an undamped mode counts as not stable
            continue
        pencil = np.hstack([a - eigenvalue * np.eye(a.shape[0]), b])
        if np.linalg.svd(pencil, compute_uv=False)[-1] <= STABILISABLE_MARGIN * scale:
            raise ValueError(f"the nominal model is not stabilisable: its mode at {eigenvalue:.4g} (Re >= 0) "
                             "is moved by no actuator (x_actuator, and x_f, on a node of that mode, "
                             "with no damping zeta?)")


def lqr_gain(a: np.ndarray, b: np.ndarray, weights: LqrWeights) -> np.ndarray:
    """K = R^-1 B^T P, shape (K, 2N), for z' = A z + B u and u = -K z (weights validated
    and (A, B) checked stabilisable first: ValueError naming what is wrong)."""
    n_states, n_inputs = b.shape
    weights.validate(n_states // 2, n_inputs)
    check_stabilisable(a, b)
    q = np.diag(np.concatenate([weights.q_eta, weights.q_eta_dot]))
    r = np.diag(np.asarray(weights.r_actuator, dtype=float))
    try:
        import scipy.linalg  # here: the figures and the learning law import this module, not scipy

        p = scipy.linalg.solve_continuous_are(a, b, q, r)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(f"the Riccati equation of the nominal model has no stabilising solution: {exc}") from None
    return np.linalg.solve(r, b.T @ p)


class LqrController:
    """The sampled LQR: call :meth:`sample` (or :meth:`sample_feedback`) once per
    communication point; u_n = -K z_n, clipped to |u_k| <= u_max if u_max > 0.

    Args:
        gain: K, shape (K, 2N).
        u_max: actuator saturation (>= 0; 0 for none).
        feedback_map: F, shape (2N, R): :meth:`sample_feedback` takes y with z = F y
            (default the identity).
    """

    def __init__(self, gain: np.ndarray, u_max: float = 0.0, feedback_map: np.ndarray | None = None):
        if not (math.isfinite(u_max) and u_max >= 0):
            raise ValueError(f"u_max must be finite and >= 0, got {u_max!r}")
        self.gain = np.array(gain, dtype=float)
        self.u_max = float(u_max)
        states = self.gain.shape[1]
        self.feedback_map = np.eye(states) if feedback_map is None else np.array(feedback_map, dtype=float)
        if self.feedback_map.ndim != 2 or self.feedback_map.shape[0] != states:
            raise ValueError(f"feedback_map must have 2N = {states} rows, got shape {self.feedback_map.shape}")
        self._feedback_gain = -self.gain @ self.feedback_map  # u = -K F y as one product
        self.command = np.zeros(self.gain.shape[0])
        self.samples = 0

    def _clip(self, u: np.ndarray) -> np.ndarray:
        return np.clip(u, -self.u_max, self.u_max) if self.u_max > 0 else u

    def preview(self, z1: np.ndarray, z2: np.ndarray) -> np.ndarray:
        """The command for the modal state (z1, z2) without taking a sample, shape (K,)."""
        return self._clip(-self.gain.dot(np.concatenate((z1, z2))))

    def sample(self, t: float, z1: np.ndarray, z2: np.ndarray) -> np.ndarray:
        """Sample at time t from the modal state: u_n, held over the step, shape (K,)."""
        self.command = self.preview(z1, z2)
        self.samples += 1
        return self.command

    def sample_feedback(self, t: float, feedback: np.ndarray) -> np.ndarray:
        """:meth:`sample` from the feedback y, shape (R,), with z = F y."""
        self.command = self._clip(self._feedback_gain.dot(feedback))
        self.samples += 1
        return self.command

    def checkpoint(self) -> tuple:
        return self.command, self.samples

    def rollback(self, mark: tuple) -> None:
        self.command, self.samples = mark

    def get_state(self) -> dict[str, np.ndarray]:
        """Everything that determines the outputs (a static law: the held command)."""
        return {"command": self.command.copy(), "samples": np.array(self.samples)}

    def set_state(self, state: Mapping[str, np.ndarray]) -> None:
        self.command = np.array(state["command"], dtype=float)
        self.samples = int(state["samples"])


LQR_WEIGHT_NAMES = ("q_eta", "q_eta_dot", "r_actuator")

LQR_VALUE_NAMES = (*(n for n in DUCT_VALUE_NAMES if n != "heat_release"), "mass_scale", *LQR_WEIGHT_NAMES, "u_max")
"""The names (as the LqrController FMU names its parameters) that
:func:`lqr_controller_from_values` takes."""


def lqr_controller_from_values(n_modes: int, n_actuators: int, n_sensors: int, values: Mapping[str, Any],
                               feedback_map: np.ndarray | None = None) -> LqrController:
    """An LqrController from values named as the FMU's parameters; missing names keep the
    defaults (:func:`default_weights`, s = 1, no saturation). ValueError names a bad one."""
    unknown = sorted(set(values) - set(LQR_VALUE_NAMES))
    if unknown:
        raise ValueError(f"unknown LQR parameter(s) {', '.join(unknown)}")
    duct = duct_parameters_from_values(
        n_modes, n_actuators, n_sensors,
        {k: v for k, v in values.items() if k in DUCT_VALUE_NAMES} | {"heat_release": "expanded"})
    defaults = default_weights(n_modes, n_actuators)
    weights = LqrWeights(*(tuple(float(x) for x in np.atleast_1d(values.get(name, getattr(defaults, name))))
                           for name in LQR_WEIGHT_NAMES))
    a, b = nominal_state_space(duct, float(values.get("mass_scale", 1.0)))
    return LqrController(lqr_gain(a, b, weights), float(values.get("u_max", 0.0)), feedback_map)
