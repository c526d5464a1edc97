"""The adaptive algorithm against fixed steps of the same error (issue 35).

    python benchmarks/adaptive_steps.py [--cases case1 ...] [--tolerances 1e-2 1e-3]
                                        [--stop-time T] [--limit-divisor 64]

For every run of each case: the limit h -> 0 (tests/helpers/limit_reference.py: fixed
steps 2H/d, H/d, H/2d extrapolated, H = the scenario's step, d the limit divisor; its own
error is printed, and a tolerance it cannot judge, below ten times that, is said so); the
adaptive run at each
tolerance (its accepted steps, rejected steps, doStep calls of each component and wall
time, and its error against the limit, relative to each output's peak); and the fixed
steps H / 2^k, k = 0..6, with their errors, from which the step of the adaptive run's
error is read (log-log between the two around it: the error is of first order in h),
and its wall time at the finest fixed run's measured cost a step (same process, same
minutes as the adaptive run).
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(HERE / "tests"))

from helpers.limit_reference import limit_reference  # noqa: E402

from rijke_cosim import load_scenario  # noqa: E402
from rijke_cosim.orchestration.run import prepare_system, run_cosimulation  # noqa: E402

FIXED_RUNGS = range(7)


def step_of_error(steps: list[float], errors: list[float], target: float) -> float:
    """The fixed step whose error is ``target``, between the measured (step, error) pairs
    (log-log), or beyond the finest by first order."""
    pairs = sorted(zip(errors, steps, strict=True))
    for (e0, h0), (e1, h1) in zip(pairs, pairs[1:], strict=False):
        if e0 <= target <= e1:
            return math.exp(np.interp(math.log(target), [math.log(e0), math.log(e1)], [math.log(h0), math.log(h1)]))
    e0, h0 = pairs[0]
    return h0 * target / e0  # below the finest measured: first order


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=["case1", "case2", "case3", "case4"])
    parser.add_argument("--tolerances", nargs="+", type=float, default=[1e-2, 1e-3])
    parser.add_argument("--stop-time", type=float, help="the horizon's end (default: the scenario's)")
    parser.add_argument("--limit-divisor", type=int, default=64, help="the limit's step: H over this")
    args = parser.parse_args()
    print(f"{'run':12s} {'TOL':>7s} {'error':>9s} {'err/TOL':>7s} {'accepted':>9s} {'rejected':>8s} "
          f"{'doSteps':>8s} {'wall s':>7s} {'fixed h, same error':>20s} {'its steps':>10s} {'ratio':>6s} "
          f"{'its wall s':>10s}")
    with tempfile.TemporaryDirectory(prefix="rijke_adaptive_bench_") as tmp:
        fmu_dir = Path(tmp)
        for case in args.cases:
            scenario = load_scenario(case)
            if args.stop_time is not None:
                scenario = scenario.with_overrides(stop_time=args.stop_time)
            prepare_system(scenario, fmu_dir=fmu_dir)  # builds its FMUs first
            e = scenario.experiment
            horizon = e.stop_time - e.start_time
            for spec in scenario.run_specs():
                limit = limit_reference(scenario, spec, e.step / args.limit_divisor, fmu_dir)
                fixed = [e.step / 2**k for k in FIXED_RUNGS]
                runs = [run_cosimulation(scenario.with_overrides(step=h), spec, fmu_dir) for h in fixed]
                errors = [limit.error_of(r.rows) for r in runs]
                per_step = runs[-1].wall_time / runs[-1].steps  # the finest: the most steps, the best timed
                print(f"{spec.name}: limit's own error {limit.self_error:.2g}; fixed h = "
                      + ", ".join(f"{h:.3g}: {err:.3g}" for h, err in zip(fixed, errors, strict=True)))
                for tolerance in args.tolerances:
                    if limit.self_error > tolerance / 10:
                        print(f"{spec.name:12s} {tolerance:7.0e} not judged: the limit's own error is too large "
                              "(raise --limit-divisor)")
                        continue
                    adaptive = scenario.with_overrides(algorithm="adaptive", tolerance=tolerance)
                    result = run_cosimulation(adaptive, spec, fmu_dir)
                    wall = result.wall_time
                    taken = result.settings["adaptive"]
                    error = limit.error_of(result.rows)
                    h_same = step_of_error(fixed, errors, error)
                    n_same = horizon / h_same
                    print(f"{spec.name:12s} {tolerance:7.0e} {error:9.2e} {error / tolerance:7.2f} "
                          f"{taken['accepted_steps']:9d} {taken['rejected_steps']:8d} {taken['component_steps']:8d} "
                          f"{wall:7.1f} {h_same:20.3g} {n_same:10.0f} {n_same / taken['accepted_steps']:6.1f} "
                          f"{n_same * per_step:10.1f}")


if __name__ == "__main__":
    main()
