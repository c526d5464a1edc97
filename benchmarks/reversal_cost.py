"""What King's law costs where the wire's flow reverses, beside another checkout.

    python benchmarks/reversal_cost.py [--baseline CHECKOUT] [--repeats 3]

Rows, microseconds per communication step (h = 0.01), each a median over --repeats
rounds in fresh processes, the checkouts alternating within each round:
  - the plant library's open loop from the default start (the flow reverses 13 times
    in t in [0, 10]: the steps near a reversal integrate the heat release in sigma),
  - the same from 0.1 eta(0), where it never reverses (regular steps only),
  - case1 co-simulated on the King's-law plant (the controller settles the loop; the
    flow reverses while the amplitude is large): the cost a user of the FMUs sees.
``--baseline`` measures another checkout too (``git worktree add /tmp/before <commit>``),
with its own FMU folder, so the two are compared in one run on one machine state.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent

OPEN_LOOP = """
import sys, time
import numpy as np
from rijke_cosim.plant import DuctSimulation, default_initial_eta, duct_parameters
sim = DuctSimulation(duct_parameters(2, heat_release="kings_law"), float(sys.argv[1]) * default_initial_eta(2))
start = time.perf_counter()
for _ in range(1000):
    sim.step(0.01, np.zeros(2))
print((time.perf_counter() - start) / 1000 * 1e6)
"""
CASE1 = """
from rijke_cosim.orchestration.config.scenario import load_scenario
from rijke_cosim.orchestration.run import run_cosimulation
result = run_cosimulation(load_scenario("case1").with_overrides(plant_variant="kings_law"))
assert result.complete, result.error
print(result.wall_time / result.steps * 1e6)
"""
ROWS = {"open loop, default start (reverses)": (OPEN_LOOP, "1.0"),
        "open loop from 0.1 eta(0) (no reversal)": (OPEN_LOOP, "0.1"),
        "case1 kings_law, co-simulated": (CASE1,)}


def environment(checkout: Path, scratch: Path) -> dict[str, str]:
    """The checkout's sources first on the path, and an FMU cache folder of its own."""
    env = dict(os.environ, XDG_CACHE_HOME=str(scratch / "cache"))
    if checkout.resolve() != HERE:
        (scratch / "path").mkdir(parents=True)
        (scratch / "path" / "rijke_cosim").symlink_to(checkout.resolve())
        env["PYTHONPATH"] = str(scratch / "path")
    return env


def measure(env: dict[str, str], code: str, *args: str) -> float:
    out = subprocess.run([sys.executable, "-c", code, *args], env=env, capture_output=True, text=True)
    if out.returncode:
        raise SystemExit(out.stderr[-2000:])
    return float(out.stdout.split()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, help="another checkout to measure beside this one")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="rijke_reversal_") as tmp:
        trees = {"this": environment(HERE, Path(tmp) / "this")}
        if args.baseline:
            trees["baseline"] = environment(args.baseline, Path(tmp) / "baseline")
        for env in trees.values():  # FMUs built before anything is timed
            measure(env, CASE1.replace('plant_variant="kings_law"', 'plant_variant="kings_law", stop_time=0.1'))
        times: dict[tuple[str, str], list[float]] = {(t, r): [] for t in trees for r in ROWS}
        for _ in range(args.repeats):
            for row, (code, *row_args) in ROWS.items():
                for tree, env in trees.items():
                    times[(tree, row)].append(measure(env, code, *row_args))
    print(f"median of {args.repeats} rounds, us per step (h = 0.01)")
    for row in ROWS:
        cells = {t: statistics.median(times[(t, row)]) for t in trees}
        ratio = f"  this / baseline = {cells['this'] / cells['baseline']:.2f}" if "baseline" in cells else ""
        print(f"{row:42s} " + "  ".join(f"{t} {v:7.1f}" for t, v in cells.items()) + ratio)


if __name__ == "__main__":
    main()
