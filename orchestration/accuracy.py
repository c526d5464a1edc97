"""``run --error-estimate``: a run's coupling error against the limit h -> 0, estimated by
running the same scenario again at 2h and 4h (cosim/richardson.py says why this estimate
and what it assumes). The two extra runs cost half and a quarter of the run itself.

What is estimated: the plant role's state (``eta``, ``eta_dot``) and the controller role's
commands (``actuator``); in a scenario without these roles, every recorded Real output.
The adaptive algorithm (cosim/adaptive.py) chooses its steps from the same outputs
(:func:`watched_outputs`).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from .config.scenario import RunSpec, Scenario, ScenarioError
from .cosim.errors import RunError
from .cosim.result import RunResult
from .cosim.richardson import CouplingError, estimate
from .csv_rows import write_table
from .files import atomic_write
from .logs import errors_only
from .results import read_result_csv

STATE_AND_COMMANDS = (("plant", "eta"), ("plant", "eta_dot"), ("controller", "actuator"))
"""(role, array variable) whose error is estimated."""
ACCUMULATING = frozenset({("plant", "eta"), ("plant", "eta_dot")})
"""Of those, the states the loop integrates (their errors carry on: cosim/adaptive.py)."""
ERROR_PREFIX = "coupling_error."
"""The CSV columns of the estimate over time: ``coupling_error.plant.eta[1]``, ..."""


def coarser_scenarios(scenario: Scenario) -> tuple[Scenario, Scenario]:
    """The scenario at 2h and at 4h, recording every step; refused (RunError, naming the
    values) before any run if the horizon is no whole multiple of 4h or the scenario's
    events cannot act on those grids."""
    e = scenario.experiment
    horizon = e.stop_time - e.start_time
    if not math.isclose(horizon / (4 * e.step), round(horizon / (4 * e.step)), abs_tol=1e-6) or horizon < 4 * e.step:
        raise RunError(f"--error-estimate runs {scenario.name} again at 2h and 4h: its horizon {horizon:g} "
                       f"must be a whole multiple of 4h = {4 * e.step:g} (h = {e.step:g})")
    try:
        twice, four_times = (scenario.with_overrides(step=k * e.step, output_interval=k * e.step) for k in (2, 4))
        return twice, four_times
    except ScenarioError as exc:
        raise RunError(f"--error-estimate runs {scenario.name} again at 2h and 4h, which it cannot: {exc}") from None


def error_columns(result: RunResult) -> list[str]:
    """The recorded columns whose error is estimated: :func:`watched_outputs` of the
    result's Real columns."""
    real_outputs: dict[str, list[str]] = {}
    for column in result.rows.dtype.names or ():
        component, dot, output = column.partition(".")
        if dot and result.rows.dtype[column] == np.float64:
            real_outputs.setdefault(component, []).append(output)
    return [f"{component}.{output}" for component, output, _ in watched_outputs(result.roles, real_outputs)]


def watched_outputs(roles: Mapping[str, str], real_outputs: Mapping[str, Sequence[str]]) -> list[tuple[str, str, bool]]:
    """(component, output, accumulating) of every output whose error is estimated (and
    which the adaptive algorithm holds to its tolerance): the STATE_AND_COMMANDS of the
    roles, or without them every Real output of every component (``real_outputs``:
    component -> names, an array's values as ``name[i]``); accumulating: an integrated
    state, whose error is held per unit step."""
    watched = [(name, output, (role, array) in ACCUMULATING)
               for role, array in STATE_AND_COMMANDS if (name := roles.get(role)) is not None
               for output in real_outputs.get(name, ()) if output.startswith(f"{array}[")]
    return watched or [(name, output, False) for name, outputs in real_outputs.items() for output in outputs]


def all_rows(result: RunResult) -> np.ndarray:
    """Every recorded row of ``result`` (a streamed run keeps only what its figures need
    when it is long: then its CSV is read back)."""
    recorded = result.steps // max(1, round((result.settings.get("output_interval") or result.settings["step"])
                                            / result.settings["step"])) + 1
    if len(result.rows) >= recorded or result.csv is None:
        return result.rows
    return read_result_csv(Path(result.csv))


def estimate_run(result: RunResult, rows: np.ndarray, scenario: Scenario, spec: RunSpec,
                 cosimulate: Callable[[Scenario, RunSpec], RunResult]) -> CouplingError | str:
    """Co-simulate ``spec`` of ``scenario`` at 2h and 4h (``cosimulate``: run.py's
    run_cosimulation with its FMU folder) and estimate the coupling error of ``result``,
    whose every row is ``rows`` (all_rows); or
    say why it cannot be (the run at 2h did not complete: h is near the largest step at
    which the loop is stable, or past it)."""
    coarse, coarser = coarser_scenarios(scenario)
    h = scenario.experiment.step
    with errors_only("rijke_cosim.events"):  # config/timing.py's warnings: said in the note instead
        at_2h = cosimulate(coarse, spec)
        if not at_2h.complete:
            return f"not estimated: the run at 2h = {2 * h:g} ended {at_2h.status}: {at_2h.error}"
        at_4h = cosimulate(coarser, spec)
    notes = [] if at_4h.complete else [f"no observed order: the run at 4h = {4 * h:g} ended {at_4h.status}: "
                                       f"{at_4h.error}"]
    notes += [f"at {k}h an event acts at the next communication point: {moved}"
              for k, run in ((2, at_2h), (4, at_4h)) if (moved := _moved_events(run))]
    note = "; ".join(notes)
    return estimate(rows, at_2h.rows, at_4h.rows if at_4h.complete else None, error_columns(result),
                    scenario.experiment.step, note)


def _moved_events(run: RunResult) -> str:
    """The events of ``run`` that act elsewhere than asked, as 'plant.disturbance [10, 11.04)'."""
    def elsewhere(at: float | None, asked: float | None) -> bool:
        return asked is not None and at is not None and not math.isclose(at, asked, rel_tol=1e-9, abs_tol=1e-9)

    moved = [ev for ev in run.settings.get("events") or []
             if elsewhere(ev["acts_at"], ev["time"]) or elsewhere(ev["ends_at"], ev["until"])]
    return ", ".join(f"{ev['set']} " + (f"[{ev['acts_at']:g}, {ev['ends_at']:g})" if ev["ends_at"] is not None
                                        else f"at t = {ev['acts_at']:g}") for ev in moved)


def add_error_columns(rows: np.ndarray, error: CouplingError, csv: Path) -> None:
    """Write ``csv`` again (its rows: ``rows``) with the estimate over time as extra
    columns, ERROR_PREFIX + column (linear in time between the 2h grid's points, where the
    run at 2h has none)."""
    names = [ERROR_PREFIX + c for c in error.over_time]
    table = np.zeros(len(rows), dtype=[*[(n, rows.dtype[n]) for n in rows.dtype.names or ()],
                                      *[(n, np.float64) for n in names]])
    for n in rows.dtype.names or ():
        table[n] = rows[n]
    for name, values in zip(names, error.over_time.values(), strict=True):
        table[name] = np.interp(rows["time"], error.times, values)
    atomic_write(csv, lambda p: write_table(p, table))
