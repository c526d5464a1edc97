"""An independent solution of the open-loop King's-law duct (spec §1-§2, no actuation):

    eta_j'' = -zeta_j eta_j' - (j pi)^2 eta_j - 2 (gamma - 1) j pi sin(j pi x_f) Q(t),
    Q(t) = K (sqrt|1/3 + v_f(t - tau)| - sqrt(1/3)),   v_f = sum_j cos(j pi x_f) eta_j,

with eta(s) = eta(0), eta'(s) = 0 for s < 0, by the method of steps: over each interval
[k tau, (k + 1) tau] the delayed velocity is known from the previous interval's dense
output, so the equation is an ODE there, solved by scipy's DOP853 at a tight tolerance.
Each interval is split where the delayed flow reverses (1/3 + v_f(t - tau) = 0, where Q
behaves as a square root and DOP853 adapts its step on either side) and one delay after
every earlier split (where the solution's derivatives jump in their turn). Written from
the equations, sharing nothing with plant/ but the parameter values.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq


def kings_law_reference(zeta, x_f: float, tau: float, kings_constant: float, gamma: float, eta0,
                        stop_time: float, rtol: float = 1e-13) -> np.ndarray:
    """(eta, eta_dot) at stop_time, shape (2N,)."""
    n = len(eta0)
    w = math.pi * np.arange(1, n + 1)
    zeta, psi = np.asarray(zeta, float), np.cos(w * x_f)
    forcing = -2.0 * (gamma - 1.0) * w * np.sin(w * x_f)
    start = np.concatenate([np.asarray(eta0, float), np.zeros(n)])
    pieces: list[tuple[float, float, object]] = []  # (a, b, dense output) in time order

    def v_f(s: float) -> float:
        if s <= 0.0:
            return float(psi @ start[:n])
        for a, b, sol in reversed(pieces):
            if a - 1e-12 <= s <= b + 1e-12:  # k tau - tau and (k - 1) tau may differ in the last bit
                return float(psi @ sol(min(max(s, a), b))[:n])
        raise ValueError(f"no solution at {s}")

    def rate(t: float, z: np.ndarray) -> np.ndarray:
        q = kings_constant * (math.sqrt(abs(1.0 / 3.0 + v_f(t - tau))) - math.sqrt(1.0 / 3.0))
        return np.concatenate([z[n:], -zeta * z[n:] - w**2 * z[:n] + forcing * q])

    z, splits, k = start, [0.0], 0
    while k * tau < stop_time:
        a, b = k * tau, min((k + 1) * tau, stop_time)
        edges = {a, b, *(s + tau for s in splits if a < s + tau < b)}
        grid = np.linspace(a, b, 401)
        g = [1.0 / 3.0 + v_f(t - tau) for t in grid]
        for t0, t1, g0, g1 in zip(grid[:-1], grid[1:], g[:-1], g[1:], strict=True):
            if (g0 < 0) != (g1 < 0):
                edges.add(brentq(lambda t: 1.0 / 3.0 + v_f(t - tau), t0, t1, xtol=1e-16, rtol=1e-15))
        edges_sorted = sorted(edges)
        for left, right in zip(edges_sorted[:-1], edges_sorted[1:], strict=True):
            sol = solve_ivp(rate, (left, right), z, method="DOP853", rtol=rtol, atol=rtol * 1e-2, dense_output=True)
            assert sol.success, sol.message
            pieces.append((left, right, sol.sol))
            z = sol.y[:, -1]
        splits = [e for e in edges_sorted if e not in (a, b)] + [a]
        k += 1
    return z
