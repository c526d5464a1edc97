"""One FMU instance in the master, through fmpy: a version-neutral base (base.py) with
the FMI 2.0 and FMI 3.0 components as siblings (fmi2.py, fmi3.py), as FMPy keeps ``_FMU``
under ``_FMU2`` and ``_FMU3``; :func:`open_component` picks by the model description."""
from __future__ import annotations

from pathlib import Path

from ..variables import ModelVariables
from .base import Channel, FMUComponent, contiguous_run
from .fmi2 import FMU2Component
from .fmi3 import FMU3Component

__all__ = ["Channel", "FMU2Component", "FMU3Component", "FMUComponent", "contiguous_run", "open_component"]


def open_component(name: str, path: Path, model: ModelVariables | None = None) -> FMUComponent:
    """The instantiated component of an FMI 2.0 or 3.0 co-simulation FMU, as its model
    description says (``model``: its variables, if already read)."""
    model = model or ModelVariables(name, Path(path))
    component = FMU3Component if model.fmi_version == "3.0" else FMU2Component
    return component(name, path, model)
