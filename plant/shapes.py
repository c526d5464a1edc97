"""The duct's Galerkin mode shapes at given positions (spec §1), functions of x and N only:

    v(x, t) =  sum_j cos(j pi x) eta_j(t)
    p(x, t) = -sum_j sin(j pi x)/(j pi) eta_dot_j(t)

Kept apart from modes.py (the modal matrices, which need DuctParameters) so that the
parameters' validation can use them without an import cycle.
"""
from __future__ import annotations

import numpy as np


def mode_numbers(n_modes: int) -> np.ndarray:
    """j pi for j = 1..N, shape (N,)."""
    return np.pi * np.arange(1, n_modes + 1, dtype=float)


def velocity_shapes(x, n_modes: int) -> np.ndarray:
    """cos(j pi x): rows are positions, columns modes; shape (len(x), N)."""
    return np.cos(np.outer(np.atleast_1d(x), mode_numbers(n_modes)))


def pressure_shapes(x, n_modes: int) -> np.ndarray:
    """-sin(j pi x)/(j pi): p(x) = pressure_shapes(x) @ eta_dot; shape (len(x), N)."""
    w = mode_numbers(n_modes)
    return -np.sin(np.outer(np.atleast_1d(x), w)) / w


def actuator_matrix(x_actuator, n_modes: int) -> np.ndarray:
    """Phi_a[j, k] = sin(j pi x_ak), shape (N, K)."""
    return np.sin(np.outer(mode_numbers(n_modes), np.atleast_1d(x_actuator)))
