"""Co-simulation speed, side by side in one run (issue: faster-than-real-time co-simulation).

    python benchmarks/cosim_speed.py [--stop-time 100] [--repeats 3]

Measures, at a communication step h = 0.01 and recording every step:
  0. the minimal floor: two trivial pythonfmu FMUs with the plant's and the controller's
     ports (benchmarks/floor/), stepped by a plain loop of fmpy FMU2Slave calls (getReal,
     setReal, doStep; no recording): the bar every other row is divided by;
  1. the FMI floor: the same trivial FMUs stepped by this project's master;
  2. the co-simulation of case1 (N = 2) on the expanded and the kings_law plants;
  3. the monolithic run of the same library code without FMI;
  4. the co-simulation's cost per macro step as N grows (N = K, S = N + 2).
It reports microseconds per macro step, the real-time factor (wall time / physical time;
one time unit is L0/c0 = 2.907 ms) and the ratios to the floor and to the monolithic run.
Rounds: each runs every row once (a burst of load falls on all rows alike). The times
are medians over --repeats rounds, the ratios medians of each round's own ratios (the
machine's speed drifts between rounds); compare rows of one run, not runs on different days.
"""
from __future__ import annotations

import argparse
import platform
import statistics
import tempfile
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from pythonfmu.builder import FmuBuilder

from rijke_cosim.orchestration.config.scenario import load_scenario, parse_scenario
from rijke_cosim.orchestration.rijke.monolithic import run_monolithic
from rijke_cosim.orchestration.run import run_cosimulation

TIME_UNIT_S = 1.0 / 344.0  # L0 / c0 with Table 2's values
H = 0.01


def floor_fmus(fmu_dir: Path) -> tuple[Path, Path]:
    here = Path(__file__).resolve().parent / "floor"
    return (FmuBuilder.build_FMU(here / "FloorPlant.py", dest=fmu_dir),
            FmuBuilder.build_FMU(here / "FloorController.py", dest=fmu_dir))


def minimal_floor_us(plant: Path, controller: Path, stop_time: float) -> float:
    """µs per macro step of the trivial FMUs in a plain fmpy FMU2Slave loop."""
    slaves = {}
    for name, path in (("plant", plant), ("controller", controller)):
        md = read_model_description(str(path))
        slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        slaves[name] = (slave, {v.name: v.valueReference for v in md.modelVariables})
    (p, pvr), (c, cvr) = slaves["plant"], slaves["controller"]
    sensed = [n for n in cvr if n.split("[")[0] in ("pressure", "velocity", "eta", "eta_dot")]
    plant_out, controller_in = [pvr[n] for n in sensed], [cvr[n] for n in sensed]
    controller_out, plant_in = [cvr["actuator[1]"], cvr["actuator[2]"]], [pvr["actuator[1]"], pvr["actuator[2]"]]
    steps = round(stop_time / H)
    start = time.perf_counter()
    for n in range(steps):
        t = n * H
        c.setReal(controller_in, p.getReal(plant_out))
        c.doStep(t, H)
        p.setReal(plant_in, c.getReal(controller_out))
        p.doStep(t, H)
    elapsed = time.perf_counter() - start
    for slave in (p, c):
        slave.terminate()
        slave.freeInstance()
    return elapsed / steps * 1e6


def floor_scenario(plant: Path, controller: Path, stop_time: float):
    return parse_scenario({
        "name": "fmi_floor",
        "experiment": {"stop_time": stop_time, "step": H, "order": ["controller", "plant"]},
        "components": {
            "plant": {"fmu": str(plant), "free_inputs": ["disturbance"]},
            "controller": {"fmu": str(controller)},
        },
        "connections": [{"by_name": ["plant", "controller"]}],
        "roles": {"plant": "plant", "controller": "controller"},
    })


def run_us(run) -> float:
    """µs per macro step of one RunResult."""
    return run.wall_time / run.steps * 1e6


def round_robin(measurements: dict, repeats: int) -> dict[str, list[float]]:
    """µs per step of each measurement in every round, taken in turns: each round runs
    each one once, so a burst of load on the machine falls on all of them alike."""
    samples: dict[str, list[float]] = {name: [] for name in measurements}
    for _ in range(repeats):
        for name, measure in measurements.items():
            samples[name].append(measure())
    return samples


def median_ratio(samples: dict[str, list[float]], name: str, base: str) -> float:
    """The median over the rounds of name / base within each round: the machine's speed
    drifts between rounds, much less within one."""
    return statistics.median(a / b for a, b in zip(samples[name], samples[base], strict=True))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=100.0)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--modes", type=int, nargs="+", default=[2, 5, 10, 20])
    args = parser.parse_args()
    realtime_us = H * TIME_UNIT_S * 1e6
    print(f"# {platform.machine()}, {platform.python_implementation()} {platform.python_version()}, "
          f"h = {H}, {args.stop_time:g} time units, median of {args.repeats} rounds; "
          f"real time = {realtime_us:.1f} us/step")

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        plant, controller = floor_fmus(tmp)
        floor = floor_scenario(plant, controller, args.stop_time)
        minimal = "minimal floor (fmpy loop, trivial FMUs)"
        measurements = {minimal: lambda: minimal_floor_us(plant, controller, args.stop_time),
                        "FMI floor (trivial FMUs)": lambda: run_us(run_cosimulation(floor, fmu_dir=tmp))}
        for variant in ("expanded", "kings_law"):
            case1 = load_scenario("case1").with_overrides(stop_time=args.stop_time, plant_variant=variant)
            measurements[f"co-simulation case1 {variant}"] = lambda s=case1: run_us(run_cosimulation(s, fmu_dir=tmp))
            measurements[f"monolithic case1 {variant}"] = lambda s=case1: run_us(run_monolithic(s))
        for measure in measurements.values():  # warm-up: builds and loads the FMUs once
            measure()
        samples = round_robin(measurements, args.repeats)
        print(f"{'run':<38} {'us/step':>9} {'real-time factor':>17} {'/ minimal floor':>16} {'/ monolithic':>13}")
        for name, values in samples.items():
            value, mono = statistics.median(values), ""
            if name.startswith("co-simulation"):
                mono = f"{median_ratio(samples, name, name.replace('co-simulation', 'monolithic')):13.2f}"
            floor_ratio = median_ratio(samples, name, minimal)
            print(f"{name:<38} {value:9.1f} {value / realtime_us:17.2f} {floor_ratio:16.2f} {mono}")

        print(f"\n{'N':>3} {'S':>3} {'us/step':>9} {'/ N=' + str(args.modes[0]):>7} {'/ minimal floor':>16}")
        by_modes = {}
        for n in args.modes:
            scenario = load_scenario("case1").with_overrides(
                stop_time=min(args.stop_time, 20.0),
                sets={"shared.modes": n, "shared.actuators": n, "shared.sensors": n + 2})
            by_modes[n] = lambda s=scenario: run_us(run_cosimulation(s, fmu_dir=tmp))
            by_modes[n]()  # warm-up
        by_modes[minimal] = measurements[minimal]
        samples = round_robin(by_modes, args.repeats)
        for n in args.modes:
            print(f"{n:>3} {n + 2:>3} {statistics.median(samples[n]):9.1f} "
                  f"{median_ratio(samples, n, args.modes[0]):7.2f} {median_ratio(samples, n, minimal):16.2f}")


if __name__ == "__main__":
    main()
