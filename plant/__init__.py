"""Modal Galerkin model of a Rijke duct with a hot-wire heat source (spec §1-§4).

Plain functions and small dataclasses, no FMI: :mod:`plant.fmu` is the thin pythonfmu
adapter over this package.

The names below are imported from their modules when first asked for (PEP 562), so that
importing one module of the package imports only what that module needs: the command
line's parser and the figure workers read the variant names (``plant.parameters``,
numpy only) without the dynamics' scipy, which is slow to import.
"""
from __future__ import annotations

from importlib import import_module

_MODULE_OF = {
    "DelayHistory": "delay",
    "DEFAULT_MAX_STEP": "dynamics", "DuctSimulation": "dynamics", "PlantModel": "dynamics",
    "modal_acceleration": "dynamics", "plant_model": "dynamics",
    "heat_release": "heat_release", "uses_true_delay": "heat_release",
    "ModalMatrices": "modes", "acoustic_energy": "modes", "heat_release_gain": "modes", "modal_matrices": "modes",
    "HEAT_RELEASE_VARIANTS": "parameters", "DuctParameters": "parameters", "PhysicalConstants": "parameters",
    "damping_coefficients": "parameters", "default_initial_eta": "parameters", "default_time_delay": "parameters",
    "duct_parameters": "parameters", "kings_constant": "parameters", "validate": "parameters",
    "sensor_matrices": "sensors", "sensor_noise": "sensors",
    "actuator_matrix": "shapes", "mode_numbers": "shapes", "pressure_shapes": "shapes", "velocity_shapes": "shapes",
}

__all__ = sorted(_MODULE_OF)


def __getattr__(name: str):
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(f".{module}", __name__), name)
    globals()[name] = value  # looked up once
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
