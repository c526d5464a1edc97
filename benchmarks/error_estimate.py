"""What ``run --error-estimate`` costs and how close it comes, side by side in one run
(issue 35).

    python benchmarks/error_estimate.py [--repeats 3] [--cases case1 case2 case3 case4]

Cost: each case at h = 0.01, a plain run against the run with the estimate (the same
scenario again at 2h and 4h), whole runs in this process, no files; the median of each
round's own ratio. Quality: for h = 0.01, 0.02, 0.05, the estimated largest error of
every estimated column against the error measured against the same co-simulation at
h/16 (common time grid); the table gives the smallest and largest ratio over the
columns whose measured error is above round-off.
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from rijke_cosim import load_scenario, run
from rijke_cosim.orchestration.run import prepare_system, run_cosimulation


def timed(scenario, fmu_dir: Path, estimate: bool) -> float:
    start = time.perf_counter()
    run(scenario, fmu_dir=fmu_dir, error_estimate=estimate)
    return time.perf_counter() - start


def quality(case: str, h: float, fmu_dir: Path) -> list[tuple[str, float, float]]:
    """(run, smallest, largest) ratio of estimated to measured error over the columns."""
    scenario = load_scenario(case).with_overrides(step=h)
    rows = []
    for spec, result in zip(scenario.run_specs(), run(scenario, fmu_dir=fmu_dir, error_estimate=True), strict=True):
        estimated = result.summary["coupling_error"]
        if isinstance(estimated, str):
            rows.append((spec.name, np.nan, np.nan))
            continue
        reference = run_cosimulation(scenario.with_overrides(step=h / 16, output_interval=h), spec, fmu_dir)
        ratios = [value / measured for column, value in estimated["largest"].items()
                  if (measured := np.max(np.abs(result.rows[column] - reference.rows[column])))
                  > 1e-12 * np.ptp(reference.rows[column])]
        rows.append((spec.name, min(ratios), max(ratios)))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cases", nargs="+", default=["case1", "case2", "case3", "case4"])
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="rijke_estimate_bench_") as tmp:
        fmu_dir = Path(tmp)
        for case in args.cases:
            prepare_system(load_scenario(case), fmu_dir=fmu_dir)  # builds its FMUs first
        print("cost at h = 0.01 (whole runs; median of each round's ratio)")
        print(f"  {'case':8s} {'plain s':>8s} {'estimated s':>12s} {'ratio':>6s}")
        for case in args.cases:
            scenario = load_scenario(case)
            rounds = [(timed(scenario, fmu_dir, False), timed(scenario, fmu_dir, True)) for _ in range(args.repeats)]
            print(f"  {case:8s} {statistics.median(p for p, _ in rounds):8.2f} "
                  f"{statistics.median(e for _, e in rounds):12.2f} {statistics.median(e / p for p, e in rounds):6.2f}")
        print("estimated / measured (h/16) largest error, smallest and largest over the columns")
        print(f"  {'run':12s} {'h = 0.01':>14s} {'h = 0.02':>14s} {'h = 0.05':>14s}")
        table: dict[str, list[str]] = {}
        for case in args.cases:
            for h in (0.01, 0.02, 0.05):
                for name, low, high in quality(case, h, fmu_dir):
                    table.setdefault(name, []).append(f"{low:.2f} - {high:.2f}" if np.isfinite(low) else "n/a")
        for name, cells in table.items():
            print(f"  {name:12s} " + " ".join(f"{c:>14s}" for c in cells))


if __name__ == "__main__":
    main()
