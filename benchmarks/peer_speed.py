"""The same closed loop through this project's master and through every peer, side by side
in one run: Case 1, h = 0.01, 50 time units (5000 macro steps), the same two FMUs.

    python benchmarks/peer_speed.py [--repeats 3] [--omsimulator PATH]

Rows (whole runs: load, instantiate, initialise, step; no result files):
  - this project's master (``run_cosimulation``, Jacobi, as the SSP's tools step);
  - libcosim (libcosimpy) on the exported SSP;
  - fmpy's SSP runner on the exported SSP;
  - OpenModelica's OMSimulator (its command line: the row includes starting a process and
    writing its CSV, which it cannot leave out;
    skipped unless --omsimulator or $OMSIMULATOR names it);
  - the closed loop exported as one FMU (fmu-manipulation-toolbox's container) in fmpy.
Times are medians over --repeats rounds (each round runs every row once); the ratio is
to this project's master in the same round, the median of the rounds' ratios.
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

from rijke_cosim.orchestration.config.scenario import load_scenario
from rijke_cosim.orchestration.container import export_fmu
from rijke_cosim.orchestration.run import run_cosimulation
from rijke_cosim.orchestration.ssp import export_ssp

H, STOP = 0.01, 50.0
NS = 1_000_000_000  # libcosim counts integer nanoseconds


def ours(fmu_dir: Path) -> None:
    run_cosimulation(load_scenario("case1").with_overrides(algorithm="jacobi"), fmu_dir=fmu_dir)


def libcosim(ssp: Path) -> None:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(ssp), step_size=round(H * NS))
    execution.simulate_until(round(STOP * NS))


def fmpy_ssp(ssp: Path) -> None:
    from fmpy.ssp.simulation import simulate_ssp

    simulate_ssp(str(ssp), stop_time=STOP, step_size=H)


def omsimulator(exe: str, ssp: Path, folder: Path) -> None:
    subprocess.run([exe, str(ssp), f"--stopTime={STOP}", f"--stepSize={H}", "--resultFile=oms.csv"], cwd=folder,
                   check=True, capture_output=True, env={"PATH": "/usr/bin:/bin"})


def exported_fmu(fmu: Path) -> None:
    from fmpy import simulate_fmu

    simulate_fmu(str(fmu), stop_time=STOP, output_interval=H, logger=lambda *args: None)


def timed(function, *args) -> float:
    start = time.perf_counter()
    function(*args)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--omsimulator", default=os.environ.get("OMSIMULATOR"))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="rijke_peers_") as tmp:
        folder = Path(tmp)
        fmu_dir = folder / "fmus"
        ssp = export_ssp(load_scenario("case1"), folder / "case1.ssp")
        fmu = export_fmu(load_scenario("case1"), folder / "case1.fmu", fmu_dir=fmu_dir)
        rows = {"this project's master (Jacobi)": (ours, fmu_dir), "libcosim on the SSP": (libcosim, ssp),
                "fmpy's SSP runner": (fmpy_ssp, ssp), "exported FMU in fmpy": (exported_fmu, fmu)}
        if args.omsimulator:
            rows["OMSimulator (CLI, with process start)"] = (omsimulator, args.omsimulator, ssp, folder)
        for function, *inputs in rows.values():
            function(*inputs)  # warm up: builds, imports, caches
        times: dict[str, list[float]] = {name: [] for name in rows}
        for _ in range(args.repeats):
            for name, (function, *inputs) in rows.items():
                times[name].append(timed(function, *inputs))
    base = times["this project's master (Jacobi)"]
    steps = round(STOP / H)
    print(f"# {platform.machine()}, CPython {platform.python_version()}, case1, h = {H}, {STOP:g} time units, "
          f"median of {args.repeats} rounds")
    print(f"{'run':<40} {'us/step':>9} {'/ ours':>7}")
    for name, values in times.items():
        ratio = statistics.median(v / b for v, b in zip(values, base, strict=True))
        print(f"{name:<40} {1e6 * statistics.median(values) / steps:9.1f} {ratio:7.2f}")


if __name__ == "__main__":
    main()
