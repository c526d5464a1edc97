"""Cost of one RijkePlant doStep through fmpy (and of the same step in the library).

    python benchmarks/plant_step.py [--steps 2000] [--modes 2 20]

Prints microseconds per step, median of 5 repeats, for every heat-release variant, at a
communication step of 0.01. Timings are for this machine at this moment; compare the
rows of one run, not runs on different days.
"""
from __future__ import annotations

import argparse
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.simulation import instantiate_fmu

from rijke_cosim.orchestration.build import BuildOptions, build_fmu
from rijke_cosim.plant import DuctSimulation, default_initial_eta, duct_parameters

H = 0.01
VARIANTS = ("expanded", "linear_delay", "kings_law")


def time_fmu(unzip_dir, md, variant: str, steps: int) -> float:
    fmu = instantiate_fmu(unzip_dir, md, "CoSimulation")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setString([vr["heat_release"]], [variant])
    fmu.setReal([vr["eta_start[1]"]], [1e-3])  # small: the open loop grows for the whole run
    fmu.exitInitializationMode()
    t0 = time.perf_counter()
    for n in range(steps):
        fmu.doStep(n * H, H)
    elapsed = time.perf_counter() - t0
    fmu.terminate()
    fmu.freeInstance()
    return elapsed / steps * 1e6


def time_library(params, steps: int) -> float:
    eta0 = 1e-3 * default_initial_eta(params.n_modes)
    sim = DuctSimulation(params, eta0)
    u = np.zeros(params.n_actuators)
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step(H, u)
    return (time.perf_counter() - t0) / steps * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--modes", type=int, nargs="+", default=[2, 20])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(f"# {platform.processor() or platform.machine()}, {platform.python_implementation()} "
          f"{platform.python_version()}, h = {H}, {args.steps} steps, median of {args.repeats}")
    print(f"{'N':>3} {'S':>3} {'variant':<13} {'FMU doStep [us]':>16} {'library step [us]':>18}")
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.modes:
            s = max(4, n + 2)
            path = build_fmu("RijkePlant", BuildOptions(n, n, s), Path(tmp) / f"RijkePlant{n}.fmu")
            md, unzip_dir = read_model_description(str(path)), extract(str(path))
            for variant in VARIANTS:
                fmu_us = statistics.median(time_fmu(unzip_dir, md, variant, args.steps) for _ in range(args.repeats))
                params = duct_parameters(n, n, s, heat_release=variant)
                lib_us = statistics.median(time_library(params, args.steps) for _ in range(args.repeats))
                print(f"{n:>3} {s:>3} {variant:<13} {fmu_us:>16.1f} {lib_us:>18.1f}")


if __name__ == "__main__":
    main()
