"""The learning-enabled robust controller (spec §5) and an LQR baseline on the same
nominal model (:mod:`controller.lqr`): plain functions and small sampled controller
classes, no FMI; :mod:`controller.fmu` is the thin pythonfmu adapter of both."""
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
from .lqr import LqrController, LqrWeights, lqr_gain, nominal_state_space

__all__ = [
    "LearningController", "LearningSettings", "LearningState", "ModalEstimator", "NominalModel", "control_law",
    "cost", "cost_gradient", "learning_update", "modal_estimator", "nominal_model", "stability_condition",
    "target_error", "LqrController", "LqrWeights", "lqr_gain", "nominal_state_space",
]
