"""The one place that lists what a scenario, a study and the command line may choose:
the co-simulation algorithms (the core's), the built-in models (the FMUs this project
builds) and the plant's heat-release variants (the plant's own list)."""
from __future__ import annotations

from ...plant.parameters import HEAT_RELEASE_VARIANTS
from ..cosim.algorithms import ALGORITHMS

ADAPTIVE = "adaptive"
"""The error-controlled master (cosim/adaptive.py): Gauss-Seidel steps, each of a length
chosen from its own error estimate."""

ALGORITHM_NAMES: tuple[str, ...] = (*ALGORITHMS, ADAPTIVE)
"""``experiment.algorithm``, ``--algorithm``."""

DEFAULT_TOLERANCE = 1e-3
"""``experiment.tolerance`` of the adaptive algorithm when none is given."""

MODEL_NAMES: tuple[str, ...] = ("RijkePlant", "LearningController", "FixedGainController", "LqrController")
"""``components.NAME.model``: the FMUs ``rijke-cosim build`` makes (see build.RECIPES)."""

CONTROLLER_MODELS: tuple[str, ...] = ("LearningController", "FixedGainController", "LqrController")
"""The built-in controllers, one set of ports: what ``controller_model`` (a study's key,
``run --controller``) may choose for the controller role."""

FMI_VERSIONS: tuple[str, ...] = ("2.0", "3.0")
"""``components.NAME.fmi_version``, ``build --fmi-version``: the built-in models come in
both (pythonfmu and pythonfmu3); 2.0 is the default."""

PLANT_VARIANTS: tuple[str, ...] = tuple(HEAT_RELEASE_VARIANTS)
"""``--plant-variant``, a study's ``plant_variant``: the plant role's ``heat_release``."""

EVENT_ALIGNMENTS: tuple[str, ...] = ("next", "exact")
"""``experiment.event_alignment``."""

BUILD_KEYS: tuple[str, ...] = ("modes", "actuators", "sensors")
"""``shared`` keys that size the built-in FMUs (N, K, S) instead of setting a parameter."""

RUN_OVERRIDES: tuple[str, ...] = ("step", "stop_time", "algorithm", "tolerance", "plant_variant",
                                  "controller_model")
"""What a run of a study or the command line may override besides variable values."""

ROLE_NAMES: tuple[str, ...] = ("plant", "controller")
"""``roles``: which component is the plant and which the controller (for the summary,
``--plant-variant`` and the monolithic reference)."""

PLANT_VARIANT_PARAMETER = "heat_release"
"""The plant role's parameter that ``plant_variant`` sets."""
