"""Modal reconstruction from the sensor array (spec §4): least squares on the modal
matrices of the plant's sensors (the same functions the plant measures with)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..plant.memo import read_only, remembered
from ..plant.sensors import sensor_matrices


@dataclass(frozen=True)
class ModalEstimator:
    """eta = V^+ v, eta_dot = P^+ p for S sensors and N modes.

    Attributes:
        velocity_pinv: V^+, shape (N, S)
        pressure_pinv: P^+, shape (N, S)
        readings_map: [[0, V^+], [P^+, 0]], shape (2N, 2S), made from the two: (eta,
            eta_dot) = this @ (p, v) in one product (a controller FMU's readings lie in
            its inputs in that order); every estimate is this product
    """

    velocity_pinv: np.ndarray
    pressure_pinv: np.ndarray
    readings_map: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        zeros = np.zeros_like(self.velocity_pinv)
        readings_map = np.block([[zeros, self.velocity_pinv], [self.pressure_pinv, zeros]])
        object.__setattr__(self, "readings_map", readings_map)  # frozen: set once, here

    def estimate(self, pressure: np.ndarray, velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(eta, eta_dot), each shape (N,), from readings of shape (S,)."""
        z = self.estimate_stacked(np.concatenate((pressure, velocity)))
        n = self.velocity_pinv.shape[0]
        return z[:n], z[n:]

    def estimate_stacked(self, readings: np.ndarray) -> np.ndarray:
        """(eta, eta_dot) stacked, shape (2N,), from (p, v) stacked, shape (2S,)."""
        return self.readings_map.dot(readings)


def modal_estimator(x_sensor, n_modes: int) -> ModalEstimator:
    """Least-squares reconstruction for sensors at ``x_sensor``; exact for noise-free
    readings when S >= N and the sensor matrices have full column rank. Made once per
    sensor layout (a controller FMU makes one at each initialisation) with read-only
    arrays."""
    return _modal_estimator(tuple(float(x) for x in np.ravel(x_sensor)), int(n_modes))


@remembered(maxsize=16)
def _modal_estimator(x_sensor: tuple[float, ...], n_modes: int) -> ModalEstimator:
    velocity, pressure = sensor_matrices(x_sensor, n_modes)
    for label, matrix in (("velocity", velocity), ("pressure", pressure)):
        if np.linalg.matrix_rank(matrix, tol=1e-8) < n_modes:
            raise ValueError(
                f"x_sensor = {tuple(round(float(x), 6) for x in x_sensor)} cannot reconstruct N = {n_modes} modes "
                f"from {label} readings (rank-deficient sensor matrix; need S >= N off the nodes)"
            )
    estimator = ModalEstimator(np.linalg.pinv(velocity), np.linalg.pinv(pressure))
    read_only(estimator.velocity_pinv, estimator.pressure_pinv, estimator.readings_map)
    return estimator
