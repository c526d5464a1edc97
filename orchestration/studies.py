"""Small studies built on :func:`orchestration.run.run`: where does a controller still work?"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from .config.scenario import Scenario
from .config.system import require_fixed_steps
from .rijke.roles import state_norm
from .run import run


def converged(result, fraction: float = 1e-3) -> bool:
    """A complete run whose ||eta|| ends below ``fraction`` of its initial value."""
    norm = state_norm(result)
    return bool(result.complete and norm is not None and norm[-1] < fraction * norm[0])


@dataclass(frozen=True)
class StepLimit:
    """The largest communication step (horizon / n, n whole) below which every step
    tried converged, with every step tried: (step, converged)."""

    run: str
    largest_step: float | None
    tried: tuple[tuple[float, bool], ...]


def largest_converging_step(scenario: Scenario, fmu_dir: Path | None = None, min_steps: int = 20,
                            mode: str = "cosimulation", growth: float = 1.25) -> list[StepLimit]:
    """For every run of ``scenario``: the largest communication step h = horizon / n
    (n whole, so that every step divides the horizon) below which every step tried
    converges.

    Convergence need not be monotone in h (a sampled loop can diverge at one step and
    converge again at a larger one), so a plain bisection could jump past a failure. The
    steps are first scanned upwards from the scenario's own (which must converge), each
    ``growth`` times the last, down to ``min_steps`` steps; the first failure and the
    success before it are then bisected to one step count.
    """
    require_fixed_steps(scenario, "max-step")
    limits = []
    horizon = scenario.experiment.stop_time - scenario.experiment.start_time
    for spec in scenario.run_specs():
        single = replace(scenario.with_values(spec.sets), runs=())
        tried: list[tuple[float, bool]] = []

        def ok(n: int, single: Scenario = single, tried: list[tuple[float, bool]] = tried) -> bool:
            h = horizon / n
            result = run(single.with_overrides(step=h), fmu_dir=fmu_dir, mode=mode)[0]
            tried.append((h, converged(result)))
            return tried[-1][1]

        hi = scenario.experiment.n_steps  # converging step count
        if not ok(hi):
            limits.append(StepLimit(spec.name, None, tuple(tried)))
            continue
        lo = None  # the first failing step count of the scan
        n = hi
        while n > min_steps:
            n = max(min_steps, int(n / growth))
            if ok(n):
                hi = n
            else:
                lo = n
                break
        if lo is None:  # converged at every step scanned, up to horizon / min_steps
            limits.append(StepLimit(spec.name, horizon / hi, tuple(tried)))
            continue
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if ok(mid):
                hi = mid
            else:
                lo = mid
        limits.append(StepLimit(spec.name, horizon / hi, tuple(tried)))
    return limits
