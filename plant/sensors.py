"""Pressure and velocity sensors along the duct (spec §4)."""
from __future__ import annotations

import numpy as np

from .shapes import pressure_shapes, velocity_shapes


def sensor_matrices(x_sensor, n_modes: int) -> tuple[np.ndarray, np.ndarray]:
    """(V, P) with v(x_s) = V @ eta and p(x_s) = P @ eta_dot; each shape (S, N)."""
    return velocity_shapes(x_sensor, n_modes), pressure_shapes(x_sensor, n_modes)


def sensor_noise(seed: int, sample: int, n_sensors: int, std: float) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian noise (pressure, velocity), each shape (S,), for sample number ``sample``.

    The noise is a pure function of (seed, sample): a rolled-back or repeated step gives
    the same readings, and there is no generator state to save.
    """
    if std == 0.0:
        return np.zeros(n_sensors), np.zeros(n_sensors)
    draw = np.random.default_rng([int(seed), int(sample)]).standard_normal(2 * n_sensors) * std
    return draw[:n_sensors], draw[n_sensors:]
