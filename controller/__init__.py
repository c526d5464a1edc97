"""The learning-enabled robust controller (spec §5): plain functions and a small sampled
controller class, no FMI; :mod:`controller.fmu` is the thin pythonfmu adapter."""
from .estimation import ModalEstimator, modal_estimator
from .learning import (
    LearningController,
    LearningSettings,
    LearningState,
    NominalModel,
    control_law,
    cost,
    cost_gradient,
    learning_update,
    nominal_model,
    stability_condition,
    target_error,
)

__all__ = [
    "LearningController", "LearningSettings", "LearningState", "ModalEstimator", "NominalModel", "control_law",
    "cost", "cost_gradient", "learning_update", "modal_estimator", "nominal_model", "stability_condition",
    "target_error",
]
