"""Small studies built on :func:`orchestration.run.run`: where does a controller still work?"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from .run import run
from .scenario import Scenario


def converged(result, fraction: float = 1e-3) -> bool:
    """A complete run whose ||eta|| ends below ``fraction`` of its initial value."""
    norm = result.state_norm()
    return bool(result.complete and norm is not None and norm[-1] < fraction * norm[0])


@dataclass(frozen=True)
class StepLimit:
    """The largest communication step (horizon / n, n whole) at which a run converged,
    with every step tried: (step, converged)."""

    run: str
    largest_step: float | None
    tried: tuple[tuple[float, bool], ...]


def largest_converging_step(scenario: Scenario, fmu_dir: Path | None = None, min_steps: int = 20,
                            mode: str = "cosimulation") -> list[StepLimit]:
    """For every run of ``scenario``: bisection on the number of steps n (h = horizon / n,
    so every step divides the horizon) between ``min_steps`` and the scenario's own n,
    which must converge. Assumes that convergence is monotone in h near the limit."""
    limits = []
    horizon = scenario.experiment.stop_time - scenario.experiment.start_time
    for spec in scenario.run_specs():
        single = replace(scenario.with_values(spec.sets), runs=())
        tried = []

        def ok(n: int) -> bool:
            h = horizon / n
            result = run(single.with_overrides(step=h), fmu_dir=fmu_dir, mode=mode)[0]
            tried.append((h, converged(result)))
            return tried[-1][1]

        hi = scenario.experiment.n_steps
        if not ok(hi):
            limits.append(StepLimit(spec.name, None, tuple(tried)))
            continue
        lo = min_steps
        if ok(lo):
            limits.append(StepLimit(spec.name, horizon / lo, tuple(tried)))
            continue
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if ok(mid):
                hi = mid
            else:
                lo = mid
        limits.append(StepLimit(spec.name, horizon / hi, tuple(tried)))
    return limits
