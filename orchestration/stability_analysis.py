"""``rijke-cosim stability``: the spectral radius of the coupled step over communication
steps, and the largest step at which it stays below 1 (cosim/stability.py says how).

Each run of the scenario is co-simulated to its end at the scenario's own step; the
whole system's state there (for a controller that settles: the loop at rest, with the
gains it learned) is saved, and the step map is linearised about it at every step asked
for. At a step where ρ < 1 a small perturbation of that state decays, by ρ per step
asymptotically; where ρ > 1 it grows.
"""
from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config.scenario import RunSpec, Scenario, ScenarioError
from .config.system import require_fixed_steps, require_fmu_state
from .cosim.errors import ComponentError, RunError
from .cosim.execution import Execution
from .cosim.manipulators import EventSchedule
from .cosim.stability import StepStability, largest_stable_step, step_stability
from .files import atomic_write

DEFAULT_STEP_COUNTS = (10000, 5000, 2500, 1000, 500, 400, 250, 200, 160, 125, 100)
"""The default steps: the horizon divided by these (for case1's 50: h = 0.005 ... 0.5)."""
DOMINANT = 4
"""Eigenvalues written per step (the largest in magnitude)."""


@dataclass
class StabilityMap:
    """ρ(h) of one run of a scenario, linearised about its end state."""

    scenario: str
    run: str
    linearised_at: float
    steps: list[float]
    results: list[StepStability] = field(default_factory=list)

    @property
    def spectral_radius(self) -> list[float]:
        return [r.spectral_radius for r in self.results]

    @property
    def largest_stable_step(self) -> float | None:
        return largest_stable_step(np.array(self.steps), np.array(self.spectral_radius))

    def to_json(self) -> dict:
        return {
            "scenario": self.scenario, "run": self.run, "linearised_at": self.linearised_at,
            "steps": self.steps, "spectral_radius": self.spectral_radius,
            "largest_stable_step": self.largest_stable_step,
            "dominant_eigenvalues": [[[float(z.real), float(z.imag)] for z in r.eigenvalues[:DOMINANT]]
                                     for r in self.results],
            "order": [r.order for r in self.results],
        }


def default_steps(scenario: Scenario) -> list[float]:
    e = scenario.experiment
    return [(e.stop_time - e.start_time) / n for n in DEFAULT_STEP_COUNTS]


def check_steps(scenario: Scenario, steps: Sequence[float]) -> list[float]:
    """The steps, each finite, > 0 and dividing the scenario's horizon; RunError naming
    the first that is not."""
    if not steps:
        raise RunError("stability: give at least one step (--steps H ...)")
    for h in steps:
        if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
            raise RunError(f"stability: every step must be finite and > 0, got {h!r}")
        try:
            scenario.with_overrides(step=h)
        except ScenarioError as exc:
            raise RunError(f"stability: step {h:g}: {exc}") from None
    return sorted(float(h) for h in steps)


def check_states(system) -> None:
    """Every component must save and restore its FMU state, and some must exchange values."""
    if not system.connections:
        raise RunError(f"stability: scenario {system.scenario.name} connects no components; the step map is "
                       "realised from the values they exchange (cosim/stability.py), and there are none")
    require_fmu_state(system, "stability")


def stability(scenario: Scenario, steps: Sequence[float] | None = None, fmu_dir: Path | None = None,
              relative_offset: float = 1e-6) -> list[StabilityMap]:
    """ρ(h) at every step of ``steps`` (default: default_steps) for every run of ``scenario``."""
    from .run import prepare_system, start_master  # run.py: the same start as every run

    require_fixed_steps(scenario, "stability")
    steps = check_steps(scenario, default_steps(scenario) if steps is None else steps)
    maps = []
    for spec in scenario.run_specs():
        system = prepare_system(scenario, spec, fmu_dir)
        check_states(system)
        master = start_master(system)
        try:
            maps.append(_linearise(system, master, spec, steps, relative_offset))
        finally:
            master.free()
    return maps


def _linearise(system, master, spec: RunSpec, steps: list[float], relative_offset: float) -> StabilityMap:
    e = system.scenario.experiment
    try:
        Execution(master, e.start_time, e.step, e.n_steps, [], [EventSchedule(system.actions, master.components)]).run()
    except ComponentError as exc:
        raise RunError(f"stability: {spec.name} at its step h = {e.step:g} failed before its end, "
                       f"about which the step map is linearised: {exc}") from None
    state = master.get_state()
    found = StabilityMap(system.scenario.name, spec.name, e.stop_time, steps)
    for h in steps:
        try:
            found.results.append(step_stability(master, state, e.stop_time, h, relative_offset))
        except ComponentError as exc:
            raise RunError(f"stability: {spec.name}: linearising the step map at h = {h:g} failed: {exc}") from None
    return found


def write_stability(maps: list[StabilityMap], out_dir: Path, fmt: str = "png", dpi: int = 120) -> list[Path]:
    """DIR/stability.json and the figure ρ(h), DIR/stability.<fmt>."""
    from .rijke.plots import plot_stability  # matplotlib only when a figure is drawn

    out_dir.mkdir(parents=True, exist_ok=True)
    data = {"method": "the step map linearised about each run's end state: connected inputs offset in the first "
                      "step, impulse responses of the connected outputs, eigensystem realisation (cosim/stability.py)",
            "runs": [m.to_json() for m in maps]}
    path = atomic_write(out_dir / "stability.json",
                        lambda p: p.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n"))
    return [path, plot_stability(maps, out_dir / f"stability.{fmt}", atomic_write, fmt, dpi)]
