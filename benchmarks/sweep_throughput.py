"""Sweep throughput on Dask: runs per second with 1 and 2 local workers, side by side.

    python benchmarks/sweep_throughput.py [--runs 16] [--stop-time 20]

A grid of ``--runs`` runs of case1 (mass uncertainty s spread over [0.8, 1.2]) at
h = 0.01. Reports runs/s for each worker count and the parallel efficiency
(throughput with W workers / (W x throughput with 1)). The cluster's start-up is not
timed. First, in this process, the fixed cost of one run of a sweep (what run_one does
for a run of one step: load, instantiate, initialise, step once, summarise, its row) beside
the cost of a macro step (from a run of --stop-time), and their ratio. This machine has as
many cores as `nproc` says; more workers than cores only measure contention.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from rijke_cosim.orchestration.config.study import parse_study
from rijke_cosim.orchestration.sweep import _prepare, run_one


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=16)
    parser.add_argument("--stop-time", type=float, default=20.0)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    from dask.distributed import Client, LocalCluster

    study = parse_study({
        "name": "throughput", "scenario": "case1", "set": {"stop_time": args.stop_time},
        "grid": {"controller.mass_scale": [float(s) for s in np.linspace(0.8, 1.2, args.runs)]},
    })
    print(f"# {os.cpu_count()} cores; {args.runs} runs of case1, {args.stop_time:g} time units at h = 0.01")
    with tempfile.TemporaryDirectory() as tmp:
        base = _prepare(study, Path(tmp))
        fixed_cost(base, study.runs[0][1], tmp, args.stop_time)
        print(f"{'workers':>7} {'wall [s]':>9} {'runs/s':>8} {'efficiency':>11}")
        single = None
        for workers in args.workers:
            with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                              silence_logs=40) as cluster, Client(cluster) as client:
                warm = client.map(run_one, [base] * workers, ["warm"] * workers, [study.runs[0][1]] * workers,
                                  [tmp] * workers, pure=False)
                client.gather(warm)  # imports and FMU extraction in every worker, untimed
                start = time.perf_counter()
                futures = [client.submit(run_one, base, rid, values, tmp, pure=False) for rid, values in study.runs]
                rows = client.gather(futures)
                wall = time.perf_counter() - start
            assert all(r["status"] == "complete" for r in rows), [r["error"] for r in rows if r["error"]]
            throughput = len(rows) / wall
            single = single or throughput
            print(f"{workers:>7} {wall:9.2f} {throughput:8.2f} {throughput / (workers * single):11.2f}")


def fixed_cost(base, values: dict, fmu_dir: str, stop_time: float, repeats: int = 20) -> None:
    """Print the fixed cost of one run of a sweep and the cost of a macro step."""
    def seconds(scenario, n: int) -> float:
        run_one(scenario, "warm", values, fmu_dir)
        start = time.perf_counter()
        for _ in range(n):
            assert run_one(scenario, "r", values, fmu_dir)["status"] == "complete"
        return (time.perf_counter() - start) / n

    one_step = seconds(replace(base, experiment=replace(base.experiment, stop_time=base.experiment.step)), repeats)
    long = seconds(replace(base, experiment=replace(base.experiment, stop_time=stop_time)), 3)
    step = (long - one_step) / (round(stop_time / base.experiment.step) - 1)
    print(f"# fixed cost of one run {one_step * 1e3:.1f} ms, a macro step {step * 1e6:.1f} us: "
          f"the fixed cost is {one_step / step:.0f} macro steps")


if __name__ == "__main__":
    main()
