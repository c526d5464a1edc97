"""Modal Galerkin model of a Rijke duct with a hot-wire heat source (spec §1-§4).

Plain functions and small dataclasses, no FMI: :mod:`plant.fmu` is the thin pythonfmu
adapter over this package.
"""
from .delay import DelayHistory
from .dynamics import DEFAULT_MAX_STEP, DuctSimulation, PlantModel, modal_acceleration, plant_model
from .heat_release import heat_release, uses_true_delay
from .modes import ModalMatrices, acoustic_energy, heat_release_gain, modal_matrices
from .parameters import (
    HEAT_RELEASE_VARIANTS,
    DuctParameters,
    PhysicalConstants,
    damping_coefficients,
    default_initial_eta,
    default_time_delay,
    duct_parameters,
    kings_constant,
    validate,
)
from .sensors import sensor_matrices, sensor_noise
from .shapes import actuator_matrix, mode_numbers, pressure_shapes, velocity_shapes

__all__ = [name for name in dir() if not name.startswith("_")]
