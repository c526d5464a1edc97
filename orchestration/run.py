"""The one entry point: a scenario in, results out (CLI, Python API, studies, benchmarks).

    from .run import run
    from .scenario import load_scenario
    results = run(load_scenario("case2").with_overrides(step=0.005), out_dir="results/case2")
"""
from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from .build import BuildOptions, default_fmu_dir, ensure_fmu
from .components import ComponentError, FMUComponent
from .interrupts import deferred_interrupt
from .master import Connection, Master, MasterError, connect, connect_by_name
from .results import COMPLETE, DIVERGED, FAILED, INTERRUPTED, RunResult, write_results
from .scenario import RunSpec, Scenario, ScenarioError

RECORDED_TYPES = {"Real": np.float64, "Integer": np.int32, "Boolean": np.bool_}


class RunError(RuntimeError):
    """A run could not start (bad variable, unconnected input, FMU that will not load)."""


def fmu_paths(scenario: Scenario, fmu_dir: Path | None = None) -> dict[str, Path]:
    """Component -> FMU file; built-in models are built on demand when missing or stale."""
    fmu_dir = Path(fmu_dir) if fmu_dir is not None else default_fmu_dir()
    options = BuildOptions(**scenario.build_options)
    suffix = "" if options == BuildOptions() else f"_N{options.modes}_K{options.actuators}_S{options.sensors}"
    paths = {}
    for name, spec in scenario.components.items():
        if spec.fmu is not None:
            paths[name] = spec.fmu
        else:
            paths[name] = ensure_fmu(spec.model, options, fmu_dir / f"{spec.model}{suffix}.fmu")
    return paths


def _expand_values(comp: FMUComponent, values: dict[str, Any], label: str) -> dict[str, Any]:
    """{'x_sensor': [..]} -> {'x_sensor[1]': .., ...}; scalars to arrays are broadcast."""
    out = {}
    for name, value in values.items():
        try:
            names = comp.expand(name)
        except ComponentError:
            raise RunError(f"{label}: {comp.name} has no variable {name!r}") from None
        if isinstance(value, (list, tuple)):
            if len(value) != len(names):
                raise RunError(f"{label}: {comp.name}.{name} has {len(names)} elements, got {len(value)} values")
            out.update(zip(names, value))
        else:
            out.update({n: value for n in names})
    return out


def component_values(scenario: Scenario, components: dict[str, FMUComponent]) -> dict[str, dict[str, Any]]:
    """Start values per component: the shared values (for every component that has the
    variable) and then the component's own parameters."""
    values = {name: {} for name in components}
    for key, value in scenario.shared_parameters().items():
        holders = [n for n, c in components.items() if key in c.variables or any(v.startswith(key + "[") for v in c.variables)]
        if not holders:
            raise RunError(f"shared value {key!r} is a variable of no component")
        for n in holders:
            values[n].update(_expand_values(components[n], {key: value}, "shared"))
    for name, spec in scenario.components.items():
        values[name].update(_expand_values(components[name], spec.parameters, f"component {name}"))
    for name, vals in values.items():
        for var in vals:
            causality = components[name].variables[var].causality
            if causality not in ("parameter", "input"):
                raise RunError(f"{name}.{var} is an {causality}; only parameters and inputs can be given values")
    return values


def scenario_connections(scenario: Scenario, components: dict[str, FMUComponent]) -> list[Connection]:
    conns = []
    try:
        for c in scenario.connections:
            if "by_name" in c:
                a, b = c["by_name"]
                conns += connect_by_name(a, b, components)
            else:
                conns += connect(c["from"], c["to"], components)
    except KeyError as exc:
        raise ScenarioError(f"a connection needs by_name = [a, b] or from/to; missing {exc}") from None
    return conns


def _check_inputs(scenario, components, master: Master, values, events) -> None:
    connected = master.connected_inputs()
    evented = {(c, v) for _, _, c, v, _ in events}
    for target, var in evented & connected:
        raise RunError(f"event on {target}.{var}: the input is driven by a connection")
    for name, comp in components.items():
        free = set()
        for prefix in scenario.components[name].free_inputs:
            free.update(_expand_values(comp, {prefix: 0}, f"component {name} free_inputs"))
        for var in comp.names("input"):
            if (name, var) not in connected and (name, var) not in evented and var not in values[name] and var not in free:
                raise RunError(f"unconnected input {name}.{var}: connect it, give it a value, "
                               f"or list it in free_inputs of component {name}")


def _event_actions(scenario: Scenario, components) -> list[tuple[int, str, str, str, Any]]:
    """(step index, on|off, component, variable, value) for every scalar event action."""
    e = scenario.experiment
    actions = []
    for ev in scenario.events:
        comp_name, _, var = ev.target.partition(".")
        comp = components[comp_name]
        for name, value in _expand_values(comp, {var: ev.value}, f"event {ev.target}").items():
            v = comp.variables[name]
            if not (v.causality == "input" or v.variability == "tunable"):
                raise RunError(f"event {ev.target}: {comp_name}.{name} is neither an input nor a tunable parameter")
            n_on = math.ceil((ev.time - e.start_time) / e.step - 1e-9)
            actions.append((n_on, "on", comp_name, name, value))
            if ev.until is not None:
                actions.append((math.ceil((ev.until - e.start_time) / e.step - 1e-9), "off", comp_name, name, None))
    return sorted(actions, key=lambda a: a[0])


def _recorded(scenario: Scenario, components) -> list[tuple[str, FMUComponent, str]]:
    if scenario.outputs is None:
        wanted = [(n, v) for n, c in components.items() for v in c.names("output")]
    else:
        wanted = []
        for q in scenario.outputs:
            comp, _, var = q.partition(".")
            if comp not in components:
                raise RunError(f"outputs: unknown component in {q!r}")
            wanted += [(comp, v) for v in _expand_values(components[comp], {var: 0}, "outputs")]
    return [(f"{n}.{v}", components[n], v) for n, v in wanted if components[n].variables[v].type in RECORDED_TYPES]


def run_cosimulation(scenario: Scenario, spec: RunSpec | None = None, fmu_dir: Path | None = None,
                     progress: bool = False) -> RunResult:
    """Co-simulate one run of ``scenario`` through FMI. Never raises for a failure that
    happens after the start: the result says ``failed`` or ``diverged`` and keeps every
    row up to the last completed communication point."""
    spec = spec or scenario.run_specs()[0]
    scenario = scenario.with_values(spec.sets)
    e = scenario.experiment
    paths = fmu_paths(scenario, fmu_dir)
    components: dict[str, FMUComponent] = {}
    try:
        for name, path in paths.items():
            components[name] = FMUComponent(name, path)
        values = component_values(scenario, components)
        master = Master(components, scenario_connections(scenario, components), e.algorithm,
                        list(e.order) if e.order else None, e.initial_exchange)
        actions = _event_actions(scenario, components)
        _check_inputs(scenario, components, master, values, actions)
        recorded = _recorded(scenario, components)
        master.initialize(e.start_time, e.stop_time, values)
    except (ComponentError, MasterError, ScenarioError) as exc:
        for comp in components.values():
            comp.free()
        raise RunError(str(exc)) from exc
    except BaseException:
        for comp in components.values():
            comp.free()
        raise

    plant = scenario.roles.get("plant")
    dtype = [("time", np.float64)] + [(q, RECORDED_TYPES[c.variables[v].type]) for q, c, v in recorded]
    rows = np.zeros(e.n_steps // e.output_every + 1, dtype=dtype)
    n_rows, status, error = 0, COMPLETE, ""
    restore: dict[tuple[str, str], Any] = {}
    settings = {
        "step": e.step, "stop_time": e.stop_time, "algorithm": e.algorithm, "order": master.order,
        "mode": "cosimulation",
        "plant_variant": (components[plant].get_value("heat_release")
                          if plant and "heat_release" in components[plant].variables else None),
        "parameters": {n: dict(s.parameters) for n, s in scenario.components.items()},
        "shared": scenario.shared,
    }

    # one read per component and type for a whole row; each fills a contiguous slice of
    # a data row (columns in read order). Real outputs come from output_values(), which
    # the master's connections share, so a step reads each component's outputs once.
    columns: dict[str, int] = {}
    readers = []
    for comp in components.values():
        for kind in RECORDED_TYPES:
            mine = [(q, v) for q, c, v in recorded if c is comp and comp.variables[v].type == kind]
            if not mine:
                continue
            start = len(columns)
            columns.update((q, start + i) for i, (q, _) in enumerate(mine))
            names = [v for _, v in mine]
            if names == comp.real_outputs:
                readers.append((comp.output_values, start, len(columns)))
            elif kind == "Real" and set(names) <= set(comp.real_outputs):
                indices = comp.output_indices(names)
                readers.append((lambda comp=comp, indices=indices: comp.output_values()[indices], start, len(columns)))
            else:
                readers.append((comp.channel(names, kind).read, start, len(columns)))
    eta_cols = np.array([columns[q] for q, _, _ in recorded if plant and q.startswith(f"{plant}.eta[")], dtype=int)
    times = np.zeros(len(rows))
    data = np.zeros((len(rows), len(recorded)))

    def record(t: float) -> None:
        nonlocal n_rows
        times[n_rows] = t
        row = data[n_rows]
        for read, start, stop in readers:
            row[start:stop] = read()
        n_rows += 1

    wall_start = time.perf_counter()
    steps = 0
    try:
        with deferred_interrupt() as interrupt:
            record(e.start_time)
            action_index = 0
            for n in tqdm(range(e.n_steps), desc=spec.name, unit="step", disable=not progress, delay=1.0, leave=False):
                if interrupt.requested:
                    raise KeyboardInterrupt
                t = e.start_time + n * e.step
                while action_index < len(actions) and actions[action_index][0] <= n:
                    _, kind, comp, var, value = actions[action_index]
                    if kind == "on":
                        restore.setdefault((comp, var), components[comp].get_value(var))
                        components[comp].set_value(var, value)
                    else:
                        components[comp].set_value(var, restore[(comp, var)])
                    action_index += 1
                master.step(t, e.step)
                steps += 1
                if (n + 1) % e.output_every == 0:
                    record(e.start_time + (n + 1) * e.step)
                    if eta_cols.size:
                        eta = data[n_rows - 1, eta_cols]
                        norm = math.sqrt(eta @ eta)  # not np.linalg.norm: a few values, every step
                        if not norm <= e.max_state_norm:
                            status = DIVERGED
                            error = (f"diverged: ||{plant}.eta|| = {norm:.3g} exceeds max_state_norm = "
                                     f"{e.max_state_norm:g} at t = {times[n_rows - 1]:g}")
                            break
    except ComponentError as exc:
        status, error = FAILED, str(exc)
    except KeyboardInterrupt:  # keep what was computed; run() stops after writing it
        status, error = INTERRUPTED, f"interrupted by the user at t = {times[max(n_rows - 1, 0)]:g}"
    finally:
        wall = time.perf_counter() - wall_start
        master.free()
    rows = rows[:n_rows]
    rows["time"] = times[:n_rows]
    for q, i in columns.items():
        rows[q] = data[:n_rows, i]
    return RunResult(spec.name, scenario.name, rows, status, error, wall, steps, settings, dict(scenario.roles))


def run(scenario: Scenario, out_dir: Path | None = None, mode: str = "cosimulation", fmu_dir: Path | None = None,
        progress: bool = False, plots: bool = True) -> list[RunResult]:
    """Every run of ``scenario`` (one, or the scenario's [[runs]]); with ``out_dir``, write
    each run's CSV, JSON and PNGs there. ``mode`` is "cosimulation" (FMI) or
    "monolithic" (the same library code in one loop, no FMI)."""
    if mode not in ("cosimulation", "monolithic"):
        raise ValueError(f"mode must be cosimulation or monolithic, got {mode!r}")
    results = []
    for spec in scenario.run_specs():
        if mode == "monolithic":
            from .monolithic import run_monolithic

            result = run_monolithic(scenario, spec)
        else:
            result = run_cosimulation(scenario, spec, fmu_dir, progress)
        if out_dir is not None:
            write_results(result, Path(out_dir), plots)
        results.append(result)
        if result.status == INTERRUPTED:
            raise KeyboardInterrupt(result.error)
    return results
