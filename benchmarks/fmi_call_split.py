"""Where a macro step's time goes: each kind of FMI call of the master's loop, timed.

    python benchmarks/fmi_call_split.py [--plant-variant expanded] [--stop-time 50]

Runs the FMI floor (benchmarks/floor/) and the co-simulation of case1 at h = 0.01 with a
timer around every getReal/getInteger/getBoolean (channel reads), setReal (channel
writes) and doStep, and prints µs per macro step for each kind and component; "rest" is
the master's own loop, the recorder and the timers. The timers add overhead, so the
totals are above those of cosim_speed.py: use this for the split, cosim_speed.py for the
figures. The steps go through Python here, where each call can be timed: a run's master
otherwise makes a step's calls in C as one list (orchestration/cosim/call_lists.py), the
same calls in the same order, which is what cosim_speed.py measures.
"""
from __future__ import annotations

import argparse
import collections
import tempfile
import time
from pathlib import Path

from cosim_speed import floor_fmus, floor_scenario

import rijke_cosim.orchestration.cosim.call_lists as call_lists
import rijke_cosim.orchestration.cosim.fmu.base as components
from rijke_cosim.orchestration.config.scenario import load_scenario
from rijke_cosim.orchestration.run import run_cosimulation

totals: dict[str, float] = collections.defaultdict(float)
calls: collections.Counter = collections.Counter()


def timed(label, method, component_of):
    def wrapper(self, *args):
        start = time.perf_counter()
        try:
            return method(self, *args)
        finally:
            key = f"{label} {component_of(self).name}"
            totals[key] += time.perf_counter() - start
            calls[key] += 1
    return wrapper


call_lists.CallList = None  # every step through Python, past the timers below
components.FMUComponent.read = timed("get", components.FMUComponent.read, lambda c: c)
components.FMUComponent.write = timed("set", components.FMUComponent.write, lambda c: c)
components.FMUComponent.do_step = timed("doStep", components.FMUComponent.do_step, lambda c: c)


def report(label: str, scenario, fmu_dir: Path) -> None:
    run_cosimulation(scenario, fmu_dir=fmu_dir)  # warm-up: builds and loads the FMUs
    totals.clear()
    calls.clear()
    result = run_cosimulation(scenario, fmu_dir=fmu_dir)
    per_step = result.wall_time / result.steps * 1e6
    print(f"{label}: {per_step:.1f} us per macro step")
    accounted = 0.0
    for key in sorted(totals):
        us = totals[key] / result.steps * 1e6
        accounted += us
        print(f"  {key:<24} {us:7.1f} us  ({calls[key] / result.steps:.1f} calls, "
              f"{totals[key] / calls[key] * 1e6:.1f} us each)")
    print(f"  {'rest':<24} {per_step - accounted:7.1f} us")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plant-variant", default="expanded", choices=["expanded", "linear_delay", "kings_law"])
    parser.add_argument("--stop-time", type=float, default=50.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        report("FMI floor (trivial FMUs)", floor_scenario(*floor_fmus(tmp), args.stop_time), tmp)
        case1 = load_scenario("case1").with_overrides(stop_time=args.stop_time, plant_variant=args.plant_variant)
        report(f"co-simulation case1 {args.plant_variant}", case1, tmp)


if __name__ == "__main__":
    main()
