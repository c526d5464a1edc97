"""The one entry point: a scenario in, results out (CLI, Python API, studies, benchmarks).

    from rijke_cosim.orchestration.run import run
    from rijke_cosim.orchestration.scenario import load_scenario
    results = run(load_scenario("case2").with_overrides(step=0.005), out_dir="results/case2")

A co-simulation run is: the scenario resolved against its FMUs (system.py), the
components instantiated and initialised by the master (master.py), and the loop
(engine.py) with a recorder, a divergence guard and a progress bar as observers
(observers.py) and the timed events as a manipulator (manipulators.py).
"""
from __future__ import annotations

from pathlib import Path

from ..fmi_adapter.names import is_element_of
from .components import ComponentError, FMUComponent
from .engine import Execution, run_to_end
from .interrupts import deferred_interrupt
from .manipulators import EventSchedule
from .master import Master, MasterError
from .observers import DivergenceGuard, Progress, Recorder
from .results import INTERRUPTED, OutputBusy, RunResult, output_lock, write_results
from .scenario import RunSpec, Scenario
from .system import RunError, System, resolve

__all__ = ["RunError", "run", "run_cosimulation"]


def _start(system: System) -> tuple[dict[str, FMUComponent], Master]:
    """Instantiate the components and initialise them through the master (freed again
    if anything fails)."""
    e = system.scenario.experiment
    components: dict[str, FMUComponent] = {}
    try:
        with deferred_interrupt() as interrupt:  # Ctrl-C must not land in the FMUs' Python code
            for name, path in system.fmus.items():
                components[name] = FMUComponent(name, path, system.models[name])
            master = Master(components, system.connections, e.algorithm, list(e.order) if e.order else None,
                            e.initial_exchange)
            master.initialize(e.start_time, e.stop_time, system.values)
        if interrupt.requested:
            raise KeyboardInterrupt
        return components, master
    except BaseException as exc:
        for comp in components.values():
            comp.free()
        if isinstance(exc, (ComponentError, MasterError)):
            raise RunError(str(exc)) from exc
        raise


def _settings(system: System, components: dict[str, FMUComponent], master: Master) -> dict:
    scenario, e = system.scenario, system.scenario.experiment
    plant = scenario.roles.get("plant")
    return {
        "step": e.step, "stop_time": e.stop_time, "algorithm": e.algorithm, "order": master.order,
        "mode": "cosimulation",
        "plant_variant": (components[plant].get_value("heat_release")
                          if plant and "heat_release" in components[plant].variables else None),
        "parameters": {n: dict(s.parameters) for n, s in scenario.components.items()},
        "shared": scenario.shared,
        "events": system.event_timing,
    }


def run_cosimulation(scenario: Scenario, spec: RunSpec | None = None, fmu_dir: Path | None = None,
                     progress: bool = False) -> RunResult:
    """Co-simulate one run of ``scenario`` through FMI. Never raises for a failure that
    happens after the start: the result says ``failed``, ``diverged`` or
    ``interrupted`` and keeps every row up to the last completed communication point."""
    spec = spec or scenario.run_specs()[0]
    system = resolve(scenario, spec, fmu_dir)
    scenario, e = system.scenario, system.scenario.experiment
    components, master = _start(system)
    settings = _settings(system, components, master)

    recorder = Recorder.of_components(components, system.recorded, e.n_steps // e.output_every + 1, e.output_every)
    observers: list = [recorder]
    plant = scenario.roles.get("plant")
    eta = [q for q, _, _ in system.recorded if plant and is_element_of(q, f"{plant}.eta")]
    if eta:
        observers.append(DivergenceGuard(recorder, eta, e.max_state_norm, f"{plant}.eta"))
    bar = Progress(e.n_steps, spec.name, progress)
    execution = Execution(master, e.start_time, e.step, e.n_steps, observers + [bar],
                          [EventSchedule(system.actions, components)])
    try:
        status, error, wall = run_to_end(execution, lambda: recorder.last_time, (ComponentError,))
    finally:
        bar.close()
        master.free()
    return RunResult(spec.name, scenario.name, recorder.rows(), status, error, wall, execution.steps, settings,
                     dict(scenario.roles))


def run(scenario: Scenario, out_dir: Path | None = None, mode: str = "cosimulation", fmu_dir: Path | None = None,
        progress: bool = False, plots: bool = True, figure_format: str = "png", dpi: int = 120) -> list[RunResult]:
    """Every run of ``scenario`` (one, or the scenario's [[runs]]); with ``out_dir``, write
    each run's CSV, JSON and PNGs there. ``mode`` is "cosimulation" (FMI) or
    "monolithic" (the same library code in one loop, no FMI)."""
    if mode not in ("cosimulation", "monolithic"):
        raise ValueError(f"mode must be cosimulation or monolithic, got {mode!r}")
    figures = {"plots": plots, "fmt": figure_format, "dpi": dpi}  # how write_results draws them
    if out_dir is None:
        return _runs(scenario, None, mode, fmu_dir, progress, figures)
    try:
        with output_lock(Path(out_dir)):
            return _runs(scenario, Path(out_dir), mode, fmu_dir, progress, figures)
    except OutputBusy as exc:
        raise RunError(str(exc)) from None


def _runs(scenario: Scenario, out_dir: Path | None, mode: str, fmu_dir: Path | None, progress: bool,
          figures: dict) -> list[RunResult]:
    results = []
    for spec in scenario.run_specs():
        if mode == "monolithic":
            from .monolithic import run_monolithic

            result = run_monolithic(scenario, spec, progress)
        else:
            result = run_cosimulation(scenario, spec, fmu_dir, progress)
        if out_dir is not None:
            write_results(result, out_dir, **figures)
        results.append(result)
        if result.status == INTERRUPTED:
            raise KeyboardInterrupt(result.error)
    return results
