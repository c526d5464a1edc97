"""The one entry point: a scenario in, results out (CLI, Python API, studies, benchmarks).

    from rijke_cosim.orchestration.run import run
    from rijke_cosim.orchestration.config.scenario import load_scenario
    results = run(load_scenario("case2").with_overrides(step=0.005), out_dir="results/case2")

A co-simulation run composes the layers: the FMUs built on demand (build.py), the
scenario resolved against them (config/system.py), the components instantiated and
initialised by the core's master (cosim/master.py), and the core's loop
(cosim/execution.py) with a recorder, a divergence guard on the plant role's state
(rijke/roles.py) and a progress bar as observers and the timed events as a manipulator.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .accuracy import add_error_columns, all_rows, coarser_scenarios, estimate_run, watched_outputs
from .build import fmu_paths
from .config.scenario import RunSpec, Scenario
from .config.system import System, require_fmu_state, resolve
from .cosim.adaptive import AdaptiveExecution, ErrorNorm, StepControl
from .cosim.errors import ComponentError, RunError, StructureError
from .cosim.execution import COMPLETE, INTERRUPTED, Execution, run_to_end
from .cosim.fmu import FMUComponent, open_component
from .cosim.interrupts import deferred_interrupt
from .cosim.manipulators import EventSchedule
from .cosim.master import Master
from .cosim.observers import STREAM_BLOCK, DivergenceGuard, Progress, Recorder, RowLimit
from .cosim.pool import InstancePool
from .cosim.result import RunResult
from .figure_workers import FigureWorkers
from .results import OutputBusy, ResultStream, check_run_name, output_lock, write_results
from .rijke.roles import plant_variant, state_columns
from .rijke.summary import summarize
from .run_size import DEFAULT_MAX_ROWS, check_size

__all__ = ["RunError", "prepare_system", "run", "run_cosimulation"]

MODES = ("cosimulation", "monolithic")


def prepare_system(scenario: Scenario, spec: RunSpec | None = None, fmu_dir: Path | None = None) -> System:
    """The System of one run of ``scenario`` (default: its first), with the built-in
    models' FMUs built in ``fmu_dir`` (default: build.default_fmu_dir()) where missing or stale."""
    spec = spec or scenario.run_specs()[0]
    return resolve(scenario, fmu_paths(scenario.with_values(spec.sets), fmu_dir), spec)


def start_master(system: System, pool: InstancePool | None = None) -> Master:
    """Instantiate the components (or take them from ``pool``) and initialise them
    through the master (freed again if anything fails)."""
    e = system.scenario.experiment
    components: dict[str, FMUComponent] = {}
    try:
        with deferred_interrupt() as interrupt:  # Ctrl-C must not land in the FMUs' Python code
            for name, path in system.fmus.items():
                components[name] = (open_component(name, path, system.models[name]) if pool is None
                                    else pool.take(name, path, system.models[name]))
            master = Master(components, system.structure, e.coupling, e.initial_exchange)
            master.initialize(e.start_time, e.stop_time, system.values)
        if interrupt.requested:
            raise KeyboardInterrupt
        return master
    except BaseException as exc:
        for comp in components.values():
            comp.free()
        if isinstance(exc, (ComponentError, StructureError)):
            raise RunError(str(exc)) from exc
        raise


def _settings(system: System, master: Master) -> dict:
    scenario, e = system.scenario, system.scenario.experiment
    return {
        "step": e.step, "output_interval": e.output_interval or e.step, "stop_time": e.stop_time,
        "algorithm": e.algorithm, **({"tolerance": e.step_tolerance} if e.adaptive else {}),
        "max_state_norm": e.max_state_norm, "order": master.order, "mode": "cosimulation",
        "plant_variant": plant_variant(scenario.roles, master.components),
        "parameters": {n: dict(s.parameters) for n, s in scenario.components.items()},
        "models": {n: s.model for n, s in scenario.components.items()},  # None: an FMU file
        "shared": scenario.shared,
        "events": system.event_timing,
    }


def run_cosimulation(scenario: Scenario, spec: RunSpec | None = None, fmu_dir: Path | None = None,
                     progress: bool = False, stream_to: Path | None = None,
                     pool: InstancePool | None = None, max_rows: int = DEFAULT_MAX_ROWS) -> RunResult:
    """Co-simulate one run of ``scenario`` through FMI. Never raises for a failure that
    happens after the start: the result says ``failed``, ``diverged`` or
    ``interrupted`` and keeps every row up to the last completed communication point.
    With ``stream_to`` (a CSV path) the rows go there as they are recorded and the result
    keeps those its figures need (results.ResultStream): memory does not grow with the run.
    With ``pool`` the instances come from it and go back to it (a sweep's worker). An
    adaptive run, whose rows are not known before it starts, fails when it has recorded
    ``max_rows``."""
    spec = spec or scenario.run_specs()[0]
    system = prepare_system(scenario, spec, fmu_dir)
    scenario, e = system.scenario, system.scenario.experiment
    if e.adaptive:
        require_fmu_state(system, "the adaptive algorithm")
    master = start_master(system, pool)
    settings = _settings(system, master)

    capacity = e.n_steps // e.output_every + 1
    try:
        recorder = Recorder.of_components(master.components, system.recorded,
                                          capacity if stream_to is None else min(capacity, STREAM_BLOCK),
                                          e.output_every)
        if stream_to is not None:
            ResultStream(stream_to, recorder, capacity, scenario.roles)
    except BaseException:  # e.g. the output folder not writable: the instances go all the same
        master.free()
        raise
    observers: list = [recorder]
    state, label = state_columns(scenario.roles, [q for q, _, _ in system.recorded])
    if state:
        observers.append(DivergenceGuard(recorder, state, e.max_state_norm, label))
    bar = Progress(e.n_steps, spec.name, progress, span=(e.start_time, e.stop_time) if e.adaptive else None)
    schedule = EventSchedule(system.actions, master.components)
    execution: Execution | AdaptiveExecution
    if e.adaptive:
        execution = AdaptiveExecution(master, e.start_time, e.stop_time, StepControl(e.step_tolerance, e.step),
                                      error_norm(system, master), [*observers, RowLimit(recorder, max_rows), bar],
                                      [schedule])
    else:
        execution = Execution(master, e.start_time, e.step, e.n_steps, observers + [bar], [schedule])
    status = None
    try:
        status, error, wall = run_to_end(execution, lambda: recorder.last_time, (ComponentError,))
    finally:
        bar.close()
        if pool is not None and status is not None:
            pool.give_back(master.components.values())
        else:
            master.free()
        rows, figures, csv = recorder.finish(status == COMPLETE)  # also when something escaped: nothing is lost
    if isinstance(execution, AdaptiveExecution):
        settings["adaptive"] = execution.record.summary()
    return RunResult(spec.name, scenario.name, rows, status, error, wall, execution.steps, settings,
                     dict(scenario.roles), figures, csv)


def error_norm(system: System, master: Master) -> ErrorNorm:
    """What the adaptive algorithm holds to its tolerance (accuracy.watched_outputs), read
    from the components' outputs."""
    watched = watched_outputs(system.scenario.roles, {n: c.real_outputs for n, c in master.components.items()})
    by_component: dict[str, list[tuple[str, bool]]] = {}
    for component, output, accumulating in watched:
        by_component.setdefault(component, []).append((output, accumulating))
    parts = [(master.components[name], master.components[name].output_indices([o for o, _ in outputs]))
             for name, outputs in by_component.items()]
    accumulating_flags = [flag for outputs in by_component.values() for _, flag in outputs]
    return ErrorNorm(lambda: np.concatenate([comp.output_values()[indices] for comp, indices in parts]),
                     accumulating_flags)


def run(scenario: Scenario, out_dir: Path | None = None, mode: str = "cosimulation", fmu_dir: Path | None = None,
        progress: bool = False, plots: bool = True, figure_format: str = "png", dpi: int = 120,
        figure_workers: FigureWorkers | None = None, max_rows: int = DEFAULT_MAX_ROWS,
        error_estimate: bool = False, error_columns: bool = False) -> list[RunResult]:
    """Every run of ``scenario`` (one, or the scenario's [[runs]]); with ``out_dir``, write
    each run's CSV, JSON and PNGs there (the figures drawn by ``figure_workers`` if given,
    else in this process). ``mode`` is "cosimulation" (FMI) or "monolithic" (the same
    library code in one loop, no FMI). A run that would record more than ``max_rows``
    rows is refused before any starts (RunError, saying how many). ``error_estimate``:
    each run's coupling error goes into its summary (``coupling_error``, accuracy.py);
    ``error_columns`` also writes it over time into the CSV."""
    if mode not in MODES:
        raise ValueError(f"mode must be cosimulation or monolithic, got {mode!r}")
    check_size(scenario, max_rows)
    estimating = error_estimate or error_columns
    if error_columns and out_dir is None:
        raise ValueError("error_columns writes the estimate into the run's CSV: give out_dir")
    if scenario.experiment.adaptive and (estimating or mode != "cosimulation"):
        raise RunError("the adaptive algorithm " + ("estimates its own error and chooses its steps by it; "
                       "--error-estimate is for fixed steps" if estimating else
                       "steps the FMUs through their FMU state; a monolithic run has none"))
    if estimating:
        if mode != "cosimulation":
            raise RunError("--error-estimate estimates the coupling error of a co-simulation; "
                           "a monolithic run has no coupling")
        coarser_scenarios(scenario)  # refused now if it cannot be estimated
    figures = {"plots": plots, "fmt": figure_format, "dpi": dpi, "workers": figure_workers}  # for write_results
    options = {"progress": progress, "figures": figures, "estimate": estimating, "columns": error_columns,
               "max_rows": max_rows}
    if out_dir is None:
        return _runs(scenario, None, mode, fmu_dir, options)
    try:
        with output_lock(Path(out_dir)):
            return _runs(scenario, Path(out_dir), mode, fmu_dir, options)
    except OutputBusy as exc:
        raise RunError(str(exc)) from None


def _runs(scenario: Scenario, out_dir: Path | None, mode: str, fmu_dir: Path | None, options: dict) -> list[RunResult]:
    progress, figures = options["progress"], options["figures"]
    results = []
    for spec in scenario.run_specs():
        stream_to = None
        if out_dir is not None:
            check_run_name(spec.name, out_dir)
            stream_to = out_dir / f"{spec.name}.csv"
        if mode == "monolithic":
            from .rijke.monolithic import run_monolithic

            stream = None if stream_to is None else (lambda recorder, capacity, path=stream_to: ResultStream(
                path, recorder, capacity, scenario.roles))
            result = run_monolithic(scenario, spec, progress, stream)
        else:
            result = run_cosimulation(scenario, spec, fmu_dir, progress, stream_to, max_rows=options["max_rows"])
        result.summary = summarize(result)
        if options["estimate"] and result.complete:
            rows = all_rows(result)  # a long streamed run's CSV is read back once, for both
            error = estimate_run(result, rows, scenario, spec, lambda s, r: run_cosimulation(s, r, fmu_dir))
            result.summary["coupling_error"] = error if isinstance(error, str) else error.summary()
            if options["columns"] and result.csv is not None and not isinstance(error, str):
                add_error_columns(rows, error, Path(result.csv))
        if out_dir is not None:
            write_results(result, out_dir, **figures)
        results.append(result)
        if result.status == INTERRUPTED:
            raise KeyboardInterrupt(result.error)
    return results
