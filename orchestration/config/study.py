"""Study files (TOML, see ``orchestration/sweeps/``) -> a :class:`Study`: a base scenario
and the runs to make of it, a grid, a seeded Monte Carlo sample, or both (every grid
point with every draw: the same draws for each, so that grid points compare on equal
terms) over any of

- ``step``, ``stop_time``, ``algorithm``, ``plant_variant``, ``controller_model``: the
  run overrides;
- ``disturbance``: the value of every timed event of the scenario (Case 2's pulse);
- ``component.variable`` and ``shared.name``: any parameter or start value.

Running them (on Dask) is sweep.py's; this module only reads and checks.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..cosim.errors import CosimError
from .choices import RUN_OVERRIDES
from .scenario import Scenario, ScenarioError, load_scenario, read_toml
from .schema import SchemaError, StudyFile, check


class StudyError(CosimError, ValueError):
    """A study that cannot run; the message names the entry."""


@dataclass(frozen=True)
class Study:
    """A base scenario and the runs to make of it: (run id, {key: value}) pairs."""

    name: str
    description: str
    scenario: str
    runs: tuple[tuple[str, dict[str, Any]], ...]
    keys: tuple[str, ...]
    overrides: dict[str, Any] = field(default_factory=dict)  # applied to every run
    plots: tuple[dict[str, Any], ...] = ()
    source: Path | None = None
    design: str = "grid"  # "grid", "monte_carlo" or "grid x monte_carlo": how its runs were made
    comparison: dict[str, Any] | None = None  # [comparison]: see orchestration/comparison.py
    sampled: tuple[str, ...] = ()  # the keys a Monte Carlo sample draws (the others: the grid's)
    stability: bool = False  # each row also gets the spectral radius at its step (sweep.run_one)


def _check_key(key: str, where: str) -> None:
    if key in RUN_OVERRIDES or key == "disturbance":
        return
    component, _, variable = key.partition(".")
    if not component or not variable:
        raise StudyError(f"{where}: {key!r} is not {', '.join(RUN_OVERRIDES)}, disturbance, component.variable "
                         "or shared.name")


def _grid(spec: dict[str, list]) -> list[dict[str, Any]]:
    keys = list(spec)
    for key in keys:
        _check_key(key, "grid")
        if not isinstance(spec[key], list) or not spec[key]:
            raise StudyError(f"grid: {key} needs a non-empty list of values")
    return [dict(zip(keys, values, strict=True)) for values in itertools.product(*(spec[k] for k in keys))]


def _draw(key: str, law: dict[str, Any], rng: np.random.Generator) -> Any:
    if not isinstance(law, dict) or len(law) != 1:
        raise StudyError(f"monte_carlo: {key} needs one of uniform = [lo, hi], normal = [mean, std], choice = [...]")
    kind, args = next(iter(law.items()))
    if kind == "uniform":
        lo, hi = args
        return float(rng.uniform(lo, hi))
    if kind == "normal":
        mean, std = args
        return float(rng.normal(mean, std))
    if kind == "choice":
        return args[int(rng.integers(len(args)))]
    raise StudyError(f"monte_carlo: {key}: unknown distribution {kind!r} (uniform, normal, choice)")


def _monte_carlo(spec: dict[str, Any]) -> list[dict[str, Any]]:
    try:
        samples, seed, laws = int(spec["samples"]), int(spec["seed"]), dict(spec["parameters"])
    except KeyError as exc:
        raise StudyError(f"monte_carlo needs samples, seed and [monte_carlo.parameters]; missing {exc}") from None
    if samples < 1:
        raise StudyError(f"monte_carlo: samples must be >= 1, got {samples}")
    for key in laws:
        _check_key(key, "monte_carlo")
    rng = np.random.default_rng(seed)  # one stream, drawn in file order: reproducible
    return [{key: _draw(key, law, rng) for key, law in laws.items()} for _ in range(samples)]


def parse_study(data: dict[str, Any], source: Path | None = None) -> Study:
    """A Study from TOML-like data, checked against the schema (schema.py)."""
    try:
        f = check(data, source, StudyFile)
    except SchemaError as exc:
        raise StudyError(str(exc)) from None
    grid = _grid(f.grid) if f.grid is not None else [{}]
    draws: list[dict[str, Any]] = [{}]
    if f.monte_carlo is not None:
        mc = f.monte_carlo
        draws = _monte_carlo({"samples": mc.samples, "seed": mc.seed, "parameters": {
            key: {law: getattr(dist, law) for law in ("uniform", "normal", "choice") if getattr(dist, law) is not None}
            for key, dist in mc.parameters.items()}})
    both = sorted(set(grid[0]) & set(draws[0]))
    if both:
        raise StudyError(f"{source or f.name}: {', '.join(both)} is in both [grid] and [monte_carlo]")
    design = "grid x monte_carlo" if f.grid is not None and f.monte_carlo is not None else (
        "grid" if f.grid is not None else "monte_carlo")
    prefix = {"grid": "grid", "monte_carlo": "mc", "grid x monte_carlo": "run"}[design]
    points = [point | draw for point in grid for draw in draws]
    for key in f.set:
        _check_key(key, "set")
    comparison = f.comparison.model_dump() if f.comparison is not None else None
    if comparison is not None:
        for key in (comparison["group"], *comparison["by"]):
            if key not in points[0]:
                raise StudyError(f"{source or f.name}: comparison: {key!r} is not a key the study varies; "
                                 f"its keys: {', '.join(points[0])}")
    return Study(
        name=f.name, description=f.description, scenario=f.scenario,
        runs=tuple((f"{prefix}-{i:05d}", p) for i, p in enumerate(points)),
        keys=tuple(points[0]) if points else (), overrides=dict(f.set),
        plots=tuple(plot.model_dump(exclude_none=True) for plot in f.plots), source=source,
        design=design, comparison=comparison, sampled=tuple(draws[0]), stability=f.stability,
    )


def study_dir() -> Path:
    return Path(str(resources.files(__package__.rpartition(".")[0]) / "sweeps"))


def available_studies() -> dict[str, Path]:
    return {p.stem: p for p in sorted(study_dir().glob("*.toml"))}


def load_study(name_or_path: str | Path) -> Study:
    """A shipped study by name, or a TOML file by path."""
    path = Path(name_or_path)
    if not (path.suffix == ".toml" and path.exists()):
        shipped = available_studies()
        if str(name_or_path) not in shipped:
            raise StudyError(f"unknown study {str(name_or_path)!r}; shipped: {', '.join(shipped)} (or a .toml path)")
        path = shipped[str(name_or_path)]
    return parse_study(read_toml(path, StudyError), path)


def base_scenario(study: Study) -> Scenario:
    """The study's scenario as the one run every row starts from, with the study's fixed
    values (``set``). A scenario of several runs gives its first run's values, and must
    differ in nothing the study does not give (StudyError naming it otherwise)."""
    base = load_scenario(study.scenario)
    specs = base.run_specs()
    if len(specs) > 1:  # one scenario a row: the study must say every value its runs differ in
        uncovered = sorted({key for spec in specs for key in spec.sets} - set(study.keys) - set(study.overrides))
        if uncovered:
            raise StudyError(
                f"{study.source or study.name}: scenario {base.name} has {len(specs)} runs "
                f"({', '.join(spec.name for spec in specs)}), which differ in {', '.join(uncovered)}; a study "
                f"runs one scenario a row: give {', '.join(uncovered)} in its grid, monte_carlo or set")
        base = replace(base.with_values(specs[0].sets), runs=())
    return apply(base, study.overrides) if study.overrides else base


def apply(scenario: Scenario, values: dict[str, Any]) -> Scenario:
    """The scenario with one run's values (see the module docstring for the keys)."""
    run_args = {k: values[k] for k in RUN_OVERRIDES if k in values}
    sets = {k: v for k, v in values.items() if k not in RUN_OVERRIDES and k != "disturbance"}
    if "disturbance" in values:
        if not scenario.events:
            raise ScenarioError(f"scenario {scenario.name} has no events for 'disturbance' to scale")
        scenario = replace(scenario, events=tuple(replace(ev, value=values["disturbance"]) for ev in scenario.events))
    return scenario.with_overrides(sets=sets, **run_args)
