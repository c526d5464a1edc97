"""How large a run's recorded results will be, known before it starts: a run of any
size is refused up front when it would record more rows than the user allows, saying
how large it would be."""
from __future__ import annotations

from .config.scenario import Scenario
from .cosim.errors import RunError

DEFAULT_MAX_ROWS = 10_000_000
"""Rows a run records unless told (``--max-rows``, ``run(max_rows=...)``): a run of case1's
width writes about 0.5 KB of CSV a row, so the default allows some 5 GB."""


def recorded_rows(scenario: Scenario) -> int:
    """The rows a run of ``scenario`` records: its start and every ``output_every``-th
    communication point after it (an adaptive run: at least this, at its largest step)."""
    e = scenario.experiment
    return e.n_steps // e.output_every + 1


def check_size(scenario: Scenario, max_rows: int) -> None:
    """RunError if a run of ``scenario`` would record more than ``max_rows`` rows."""
    rows = recorded_rows(scenario)
    if rows > max_rows:
        e = scenario.experiment
        raise RunError(
            f"{scenario.where}: a run would record {'at least ' if e.adaptive else ''}{rows:,} rows "
            f"({e.n_steps:,} steps of {e.step:g}, a row every "
            f"{e.output_every} step{'s' if e.output_every > 1 else ''}), more than the {max_rows:,} allowed: "
            "record fewer (--output-interval, a longer step or a shorter stop time) or allow more (--max-rows)")
