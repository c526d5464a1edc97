"""Where does the controller work? The largest communication step at which case 1
still converges, on the expanded and the King's-law plant, and a small map of the
settling time over the step and the model's mass error s, run on a local Dask cluster.

    python examples/step_limit_study.py [--out results/step_limit] [--workers 2] [--quick]

``--quick`` shortens the horizon and the grid (what the tests run).
"""
from __future__ import annotations

import argparse
from pathlib import Path

from rijke_cosim.orchestration.config.scenario import load_scenario
from rijke_cosim.orchestration.config.study import parse_study
from rijke_cosim.orchestration.studies import largest_converging_step
from rijke_cosim.orchestration.sweep import plot_study, read_table, run_study


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/step_limit", help="output folder")
    parser.add_argument("--workers", type=int, default=2, help="local Dask worker processes")
    parser.add_argument("--quick", action="store_true", help="a short horizon and a small grid")
    args = parser.parse_args()
    stop_time = 35.0 if args.quick else 50.0  # kings_law settles to 0.1 % after about t = 25

    for variant in ("expanded", "kings_law"):
        scenario = load_scenario("case1").with_overrides(plant_variant=variant, stop_time=stop_time)
        [limit] = largest_converging_step(scenario)
        if limit.largest_step is None:
            print(f"case1, {variant}: does not converge within t = {stop_time:g} at any step tried")
        else:
            print(f"case1, {variant}: converges for every step tried up to h = {limit.largest_step:.3g} "
                  f"({len(limit.tried)} steps tried)")

    steps = [0.01, 0.05, 0.1] if args.quick else [0.01, 0.02, 0.05, 0.1, 0.2, 0.25]
    masses = [0.75, 1.25] if args.quick else [0.75, 0.875, 1.0, 1.125, 1.25]
    study = parse_study({
        "name": "step_limit", "scenario": "case1", "set": {"stop_time": stop_time},
        "grid": {"step": steps, "controller.mass_scale": masses},
        "plots": [{"kind": "map", "x": "step", "y": "controller.mass_scale", "value": "settling_time_1pct"}],
    })
    table = run_study(study, Path(args.out), workers=args.workers)
    rows = read_table(table)
    print(f"{len(rows)} runs, {sum(r['converged_0.1pct'] is True for r in rows)} converged to 0.1 %")
    for figure in plot_study(study, table):
        print(f"map: {figure}")


if __name__ == "__main__":
    main()
