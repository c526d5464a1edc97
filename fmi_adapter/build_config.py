"""The build options the builder writes into an FMU's resources folder (N, K, S, the
source hash, start values baked in), and how a slave reads them back."""
from __future__ import annotations

import json
from pathlib import Path

from .guard import SlaveError

BUILD_CONFIG = "rijke_build.json"
"""Build options the builder writes into an FMU's resources folder."""


def read_build_config(resources: str | None) -> dict:
    """The build options of this FMU (N, K, S, source hash), from its resources folder."""
    if resources is None:
        raise SlaveError("the FMU has no resources folder; it cannot read its build configuration")
    with open(Path(resources) / BUILD_CONFIG) as f:
        return json.load(f)


def build_sizes(resources: str | None) -> tuple[int, int, int]:
    """(N modes, K actuators, S sensors) this FMU was built for."""
    config = read_build_config(resources)
    return int(config["modes"]), int(config["actuators"]), int(config["sensors"])
