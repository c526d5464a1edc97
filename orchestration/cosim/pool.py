"""Instances kept between runs of the same FMUs in one process (a sweep's worker runs
many short runs of the same two FMUs): a run takes its components from the pool, which
resets one that waits (fmi2Reset / fmi3Reset) instead of instantiating anew, and gives
them back when it has ended. What the FMU refuses to reset is freed and instantiated
again; nothing is shared between two runs at a time."""
from __future__ import annotations

from pathlib import Path

from .errors import ComponentError
from .fmu import FMUComponent, open_component
from .variables import ModelVariables


class InstancePool:
    """Idle components by (name, FMU file version)."""

    def __init__(self) -> None:
        self._idle: dict[tuple, list[FMUComponent]] = {}

    @staticmethod
    def _key(name: str, path: Path) -> tuple:
        stat = Path(path).stat()
        return name, str(Path(path).resolve()), stat.st_mtime_ns, stat.st_size

    def take(self, name: str, path: Path, model: ModelVariables | None = None) -> FMUComponent:
        """A component of ``path`` named ``name``: a waiting one, reset, or a new one."""
        idle = self._idle.get(self._key(name, path), [])
        while idle:
            component = idle.pop()
            try:
                component.reset()
                return component
            except ComponentError:
                component.free()
        return open_component(name, path, model)

    def give_back(self, components) -> None:
        """Keep ``components`` (of a run that has ended) for the next run."""
        for component in components:
            self._idle.setdefault(self._key(component.name, component.path), []).append(component)

    def waiting(self) -> list[FMUComponent]:
        """The instances that wait for a run."""
        return [component for components in self._idle.values() for component in components]

    def close(self) -> None:
        """Free every waiting instance."""
        for components in self._idle.values():
            for component in components:
                component.free()
        self._idle.clear()
