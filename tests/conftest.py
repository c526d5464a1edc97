"""Shared fixtures: FMUs are built once per test session into a temporary folder."""
from __future__ import annotations

import pytest

from orchestration.build import BuildOptions, build_fmu


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fmus")


@pytest.fixture(scope="session")
def build(fmu_dir):
    """build(model, modes=2, actuators=None, sensors=4) -> path, cached per configuration."""
    cache = {}

    def _build(model: str, modes: int = 2, actuators: int | None = None, sensors: int = 4):
        options = BuildOptions(modes, actuators or modes, sensors)
        key = (model, options)
        if key not in cache:
            cache[key] = build_fmu(model, options, fmu_dir / f"{model}_N{modes}_K{options.actuators}_S{sensors}.fmu")
        return cache[key]

    return _build


@pytest.fixture(scope="session")
def plant_fmu(build):
    return build("RijkePlant")
