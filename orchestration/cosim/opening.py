"""Which component an FMU becomes: FMI 2.0 (component.py) or FMI 3.0 (component3.py)."""
from __future__ import annotations

from pathlib import Path

from .component import FMUComponent
from .component3 import FMU3Component
from .variables import ModelVariables


def open_component(name: str, path: Path, model: ModelVariables | None = None) -> FMUComponent:
    """The instantiated component of an FMI 2.0 or 3.0 co-simulation FMU, as its model
    description says (``model``: its variables, if already read)."""
    model = model or ModelVariables(name, Path(path))
    component = FMU3Component if model.fmi_version == "3.0" else FMUComponent
    return component(name, path, model)
