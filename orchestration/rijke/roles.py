"""The plant and controller roles of a scenario, as this project's models fill them:
the plant's modal state ``eta`` (the divergence guard's and the figures' quantity), its
heat-release variant, the controller's outputs that the summary reads."""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ...fmi_adapter.names import is_element_of
from ..cosim.result import RunResult

STATE = "eta"
"""The plant's modal amplitudes eta[j]: its state in the summary, guard and figures."""


def state_columns(roles: Mapping[str, str], columns: list[str]) -> tuple[list[str], str]:
    """The recorded columns of the plant role's ``eta`` (in their order) and their label
    ("plant.eta"); no columns if there is no plant role or it records no eta."""
    plant = roles.get("plant")
    if plant is None:
        return [], ""
    label = f"{plant}.{STATE}"
    return [c for c in columns if is_element_of(c, label)], label


def plant_variant(roles: Mapping[str, str], components: Mapping[str, Any]) -> str | None:
    """The heat-release variant of the plant role's component (None: no such role or
    parameter); ``components``: name -> anything with ``variables`` and ``get_value``."""
    from ..config.choices import PLANT_VARIANT_PARAMETER  # here: the figure workers import this module without fmpy

    plant = roles.get("plant")
    if plant is None or PLANT_VARIANT_PARAMETER not in components[plant].variables:
        return None
    return components[plant].get_value(PLANT_VARIANT_PARAMETER)


def state_norm(result: RunResult) -> np.ndarray | None:
    """||eta|| of the plant role over time, shape (rows,), if recorded."""
    plant = result.roles.get("plant")
    if plant is None or not result.columns(f"{plant}.{STATE}"):
        return None
    return np.linalg.norm(result.matrix(f"{plant}.{STATE}"), axis=1)
