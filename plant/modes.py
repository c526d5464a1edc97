"""Galerkin modes of the duct and the modal matrices of spec §1 and §3.

    v(x, t) =  sum_j cos(j pi x) eta_j(t)
    p(x, t) = -sum_j sin(j pi x)/(j pi) eta_dot_j(t)

Matrix form (spec §3): M eta'' + C eta' + G eta + w = B u, with M = diag(1/(j pi)),
D_d = M Z, W = M Omega^2, a = (gamma - 1) sqrt(3) K, and

    C = D_d - a tau phi_f psi_f^T,   G = W + a phi_f psi_f^T,   B = -2 gamma Phi_a diag(alpha).

The controller's nominal model calls :func:`modal_matrices` with ``mass_scale = s``
(M_hat = s M, spec §5); there is no second copy of these formulas.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .parameters import DuctParameters
from .shapes import actuator_matrix, mode_numbers


def heat_coupling(x_f: float, n_modes: int) -> tuple[np.ndarray, np.ndarray]:
    """(phi_f, psi_f) = (sin(j pi x_f), cos(j pi x_f)), each shape (N,)."""
    w = mode_numbers(n_modes)
    return np.sin(w * x_f), np.cos(w * x_f)


@dataclass(frozen=True)
class ModalMatrices:
    """Matrices of M eta'' + C eta' + G eta = B u (spec §3); N modes, K actuators.

    Attributes:
        M: diag(s/(j pi)), shape (N, N)
        C: D_d - a tau phi_f psi_f^T, shape (N, N)
        G: W + a phi_f psi_f^T, shape (N, N)
        B: -2 gamma Phi_a diag(alpha), shape (N, K)
        phi_f: sin(j pi x_f), shape (N,)
        psi_f: cos(j pi x_f), shape (N,)
        a: (gamma - 1) sqrt(3) K, the heat-release gain
    """

    M: np.ndarray
    C: np.ndarray
    G: np.ndarray
    B: np.ndarray
    phi_f: np.ndarray
    psi_f: np.ndarray
    a: float

    @property
    def f_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """(M^-1 G, M^-1 C): f(z) = -(M^-1 G z1 + M^-1 C z2), each shape (N, N)."""
        m_inv = np.diag(1.0 / np.diag(self.M))
        return m_inv @ self.G, m_inv @ self.C

    @property
    def input_matrix(self) -> np.ndarray:
        """g = M^-1 B, shape (N, K): eta'' = f(z) + g u + d."""
        return np.diag(1.0 / np.diag(self.M)) @ self.B

    def state_matrix(self) -> np.ndarray:
        """A of z' = A z for z = (eta, eta_dot), shape (2N, 2N)."""
        n = self.M.shape[0]
        mg, mc = self.f_matrices
        return np.block([[np.zeros((n, n)), np.eye(n)], [-mg, -mc]])


def heat_release_gain(p: DuctParameters) -> float:
    """a = (gamma - 1) sqrt(3) K (spec §3)."""
    return (p.constants.gamma - 1.0) * np.sqrt(3.0) * p.kings_constant


def modal_matrices(p: DuctParameters, mass_scale: float = 1.0) -> ModalMatrices:
    """The matrices of spec §3 for parameters ``p``.

    ``mass_scale`` is s of the Case 3 reading (spec §5): M_hat = s M and everything that
    depends on M is recomputed with it (D_d = M_hat Z, W = M_hat Omega^2); B is unchanged.
    s = 1 gives the plant's own matrices.
    """
    if not (np.isfinite(mass_scale) and mass_scale > 0):
        raise ValueError(f"mass_scale must be finite and > 0, got {mass_scale!r}")
    n = p.n_modes
    w = mode_numbers(n)
    a = heat_release_gain(p)
    phi_f, psi_f = heat_coupling(p.x_f, n)
    coupling = np.outer(phi_f, psi_f)
    m = np.diag(mass_scale / w)
    d_d = m @ np.diag(p.zeta)
    w_mat = m @ np.diag(w**2)
    b = -2.0 * p.constants.gamma * actuator_matrix(p.x_actuator, n) * np.asarray(p.alpha_actuator)
    return ModalMatrices(
        M=m,
        C=d_d - a * p.tau * coupling,
        G=w_mat + a * coupling,
        B=b,
        phi_f=phi_f,
        psi_f=psi_f,
        a=a,
    )


def acoustic_energy(eta: np.ndarray, eta_dot: np.ndarray) -> float:
    """E = integral_0^1 (p^2 + v^2)/2 dx = 1/4 sum_j (eta_j^2 + eta_dot_j^2/(j pi)^2)."""
    w = mode_numbers(len(eta))
    return 0.25 * float(np.sum(eta**2 + (eta_dot / w) ** 2))
