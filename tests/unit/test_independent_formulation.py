"""The plant against the Rijke Galerkin formulation of MagriLab's adjoint_esn
(rijke_galerkin/solver.py), rewritten here from its equations (not copied), at small
scale: docs/model.md, "An independent comparison", gives the mapping and the full-size
numbers. Their formulation, with u = sum eta_j cos(j pi x), p = -sum mu_j sin(j pi x):

    eta_j' = j pi mu_j,   mu_j' = -j pi eta_j - zeta_j mu_j - 2 q sin(j pi x_f),
    q = beta (sqrt|1 + u_f(t - tau)| - 1),

the delay carried by an advection line v_t = -(1/tau) v_X on X in [0, 1] with
v(0, t) = u_f(t), discretised on Chebyshev points. Ours maps to it by eta -> 3 eta and
beta = sqrt(3) (gamma - 1) K (both zeta_j = 0.04 j^2 + 0.004 sqrt(j))."""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from rijke_cosim.plant import DuctSimulation, default_initial_eta, duct_parameters


def chebyshev(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Points x_k = cos(k pi / n), k = 0..n, and the differentiation matrix on them
    (Trefethen, Spectral Methods in MATLAB, ch. 6)."""
    x = np.cos(np.pi * np.arange(n + 1) / n)
    c = np.where((np.arange(n + 1) == 0) | (np.arange(n + 1) == n), 2.0, 1.0) * (-1.0) ** np.arange(n + 1)
    d = np.outer(c, 1.0 / c) / (x[:, None] - x[None, :] + np.eye(n + 1))
    return x, d - np.diag(d.sum(axis=1))


def delay_line_solution(beta: float, x_f: float, tau: float, zeta: np.ndarray, eta0: np.ndarray, stop: float,
                        points: int = 40):
    """Their formulation from eta(0) = eta0, mu(0) = 0, a line at rest at u_f(0); dense output."""
    n = len(eta0)
    jpi = np.pi * np.arange(1, n + 1)
    cos_f, sin_f = np.cos(jpi * x_f), np.sin(jpi * x_f)
    _, d = chebyshev(points)
    d_dx = -2.0 * d  # X = (1 - x) / 2: X = 0 at the first point, where the line is fed

    def rate(t: float, y: np.ndarray) -> np.ndarray:
        eta, mu, v = y[:n], y[n:2 * n], y[2 * n:]
        line = np.concatenate([[eta @ cos_f], v])
        q = beta * (math.sqrt(abs(1.0 + line[-1])) - 1.0)
        return np.concatenate([jpi * mu, -jpi * eta - zeta * mu - 2.0 * q * sin_f, -(d_dx @ line)[1:] / tau])

    start = np.concatenate([eta0, np.zeros(n), np.full(points, eta0 @ cos_f)])
    return solve_ivp(rate, (0.0, stop), start, method="DOP853", rtol=1e-12, atol=1e-14, dense_output=True).sol


def test_the_plant_equals_the_delay_line_formulation_under_the_mapping():
    p = duct_parameters(2, heat_release="kings_law")
    eta0 = 0.5 * default_initial_eta(2)  # v_f(0) = -0.17: King's law away from its reversal
    beta = math.sqrt(3.0) * (p.constants.gamma - 1.0) * p.kings_constant
    theirs = delay_line_solution(beta, p.x_f, p.tau, np.asarray(p.zeta), 3.0 * eta0, 5.0)
    sim = DuctSimulation(p, eta0, max_step=0.001)
    worst = 0.0
    for k in range(1, 501):
        sim.step(0.01, np.zeros(2))
        worst = max(worst, float(np.max(np.abs(theirs(0.01 * k)[:2] / 3.0 - sim.eta))))
    print(f"max |eta - eta_theirs / 3| over t in [0, 5]: {worst:.3g} (|eta| up to {np.max(np.abs(sim.eta)):.2f})")
    assert worst < 1e-9
