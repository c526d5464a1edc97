"""The limit h -> 0 of a co-simulation, as the truth an adaptive run is measured against:
the same scenario co-simulated at two fixed steps h and h/2 and extrapolated (Richardson,
first order: y* = 2 y_{h/2} - y_h), which leaves an error of second order in h. Its own
accuracy is measured the same way, from the steps 2h and h.

Written apart from the adaptive master (orchestration/cosim/adaptive.py): only the
fixed-step master (whose first order tests/unit/test_integrator.py measures) and numpy.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rijke_cosim.orchestration.config.scenario import RunSpec, Scenario
from rijke_cosim.orchestration.run import run_cosimulation

COLUMNS = ("plant.eta[", "plant.eta_dot[", "controller.actuator[")


@dataclass
class LimitReference:
    """The extrapolated limit on the grid of step ``step`` (``times``, ``values``: column
    -> array), each column's ``peak`` |value|, and ``self_error``: the largest difference,
    relative to the peak, from the same extrapolation made one step coarser (an upper
    estimate of the limit's own error)."""

    step: float
    times: np.ndarray
    values: dict[str, np.ndarray]
    peak: dict[str, float]
    self_error: float

    def error_of(self, rows: np.ndarray) -> float:
        """The largest error of ``rows`` (a run's structured array), relative to each
        column's peak, over the columns and the rows' times (the limit between its grid
        points: linear)."""
        return max(float(np.max(np.abs(rows[c] - np.interp(rows["time"], self.times, v)))) / self.peak[c]
                   for c, v in self.values.items())


def limit_reference(scenario: Scenario, spec: RunSpec, step: float, fmu_dir: Path) -> LimitReference:
    """The limit of ``spec`` of ``scenario`` (a fixed-step one) from runs at 2 ``step``,
    ``step`` and ``step``/2, recorded at every ``step`` (the first at every 2 ``step``)."""
    runs = [run_cosimulation(scenario.with_overrides(step=h, output_interval=max(h, step)), spec, fmu_dir).rows
            for h in (2 * step, step, step / 2)]
    every = 2  # the run at 2h records every 2h only: compare on its points
    columns = [c for c in runs[1].dtype.names if c.startswith(COLUMNS)]
    limit = {c: 2 * runs[2][c] - runs[1][c] for c in columns}
    coarser = {c: 2 * runs[1][c][::every] - runs[0][c] for c in columns}
    peak = {c: float(np.max(np.abs(limit[c]))) for c in columns}
    self_error = max(float(np.max(np.abs(limit[c][::every] - coarser[c]))) / peak[c] for c in columns)
    return LimitReference(step, runs[1]["time"], limit, peak, self_error)
