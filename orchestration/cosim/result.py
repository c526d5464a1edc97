"""What a run produced: its samples (fmpy's result format, columns
``component.variable``), how it ended and what its summary needs to know."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...fmi_adapter.names import expand
from .execution import COMPLETE


@dataclass
class RunResult:
    """One run: its samples, its status, and what the summary needs to know.

    Attributes:
        name: the run's name (file stem)
        scenario: the scenario's name
        rows: structured array with a 'time' field and one field per recorded variable
        status: "complete", "failed", "diverged" or "interrupted"
        error: why it stopped early ("" when complete)
        wall_time: seconds spent stepping
        steps: communication steps taken
        settings: step, algorithm, ... (copied into the summary)
        roles: role -> component name
        figures: the summary's figures of merit, computed as the rows were recorded, when
            ``rows`` is not every row (a long run streamed to its CSV keeps only the rows
            its figures need: results.py), else None (the summary computes them from rows)
        csv: the CSV the rows were streamed to as they were recorded, or None
        summary: the application's summary of the run (status, settings, figures of
            merit: rijke/summary.py), once made; the ``run`` of the Python API makes it
    """

    name: str
    scenario: str
    rows: np.ndarray
    status: str = COMPLETE
    error: str = ""
    wall_time: float = 0.0
    steps: int = 0
    settings: dict[str, Any] = field(default_factory=dict)
    roles: dict[str, str] = field(default_factory=dict)
    figures: dict[str, Any] | None = None
    csv: Any = None
    summary: dict[str, Any] | None = None

    @property
    def complete(self) -> bool:
        return self.status == COMPLETE

    def columns(self, prefix: str) -> list[str]:
        """The fields ``prefix[1]``, ``prefix[2]``, ... (an array), in index order."""
        return [n for n in expand(prefix, self.rows.dtype.names or ()) if n != prefix]

    def matrix(self, prefix: str) -> np.ndarray:
        """The array variable ``prefix`` as shape (rows, elements)."""
        cols = self.columns(prefix)
        return np.column_stack([self.rows[c] for c in cols]) if cols else np.empty((len(self.rows), 0))
