"""A run from end to end: ``rijke-cosim run case1 --stop-time T`` (FMUs built beforehand),
its wall time, its peak memory, and what its results cost, for T = 50, 5000, 20000.

    python benchmarks/end_to_end.py [--stop-times 50 5000 20000] [--baseline CHECKOUT] [--repeats 1]

For each T it measures, each in a fresh process:
  - the command line run: wall time and peak resident memory (ru_maxrss of its process
    tree: the largest of the command line and the processes it waited for, its figure
    worker);
  - the co-simulation loop alone: ``wall_time_s`` of the run's JSON (stepping, recording
    and writing its rows), and per step;
  - the same run through the Python API without an output folder (no files, no figures):
    its wall time, and its loop's per step (rows kept in memory); their ratio is what a
    step costs through the command line against in process. The results' cost is the
    command line's wall time minus this one (the files, the summary, the figures and the
    imports they need), given beside the loop's.
With ``--baseline`` the same rows are measured for another checkout of the project (e.g.
``git worktree add /tmp/start <commit>``), alternating with this one, so the two are
compared in one run on one machine state. Compare rows of one run, not runs of other days.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent

CLI = ("import sys; from rijke_cosim.orchestration import cli; "
       "cli.program() if hasattr(cli, 'program') else sys.exit(cli.main(sys.argv[1:]))")
# as the console script runs it (program(); a checkout from before it had main() only)
API = ("import sys; from rijke_cosim.orchestration.config.scenario import load_scenario; "
       "from rijke_cosim.orchestration.run import run_cosimulation; "
       "r = run_cosimulation(load_scenario('case1').with_overrides(stop_time=float(sys.argv[1]))); "
       "assert r.complete, r.error; open('api_loop.txt', 'w').write(repr(r.wall_time))")
MEASURE = ("import resource, subprocess, sys, time; t = time.perf_counter(); "
           "p = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL); "
           "print(time.perf_counter() - t, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, p.returncode)")


class Tree:
    """A checkout of the project, run with its own sources and its own FMU folder (a cache
    folder of its own: the two trees' FMUs differ)."""

    def __init__(self, label: str, checkout: Path, scratch: Path):
        self.label = label
        self.work = scratch / label
        self.work.mkdir(parents=True)
        self.env = dict(os.environ, XDG_CACHE_HOME=str(self.work / "cache"))
        if checkout.resolve() != HERE:
            (self.work / "path").mkdir()
            (self.work / "path" / "rijke_cosim").symlink_to(checkout.resolve())
            self.env["PYTHONPATH"] = str(self.work / "path")

    def measure(self, *argv: str) -> tuple[float, float]:
        """(wall seconds, peak resident MB) of ``python argv`` in its working folder."""
        out = subprocess.run([sys.executable, "-c", MEASURE, sys.executable, *argv], cwd=self.work, env=self.env,
                             capture_output=True, text=True, check=True).stdout.split()
        if out[2] != "0":
            raise SystemExit(f"{self.label}: python {' '.join(argv)} failed (exit {out[2]})")
        return float(out[0]), float(out[1]) / 1024

    def cli(self, stop_time: float) -> dict:
        wall, rss = self.measure("-c", CLI, "run", "case1", "--stop-time", str(stop_time), "--out", "out")
        loop = json.loads((self.work / "out" / "case1.json").read_text())["wall_time_s"]
        api, _ = self.measure("-c", API, str(stop_time))
        api_loop = float((self.work / "api_loop.txt").read_text())
        steps = round(stop_time / 0.01)
        return {"wall": wall, "rss": rss, "loop": loop, "api": api, "results": wall - api,
                "cli_us": loop / steps * 1e6, "api_us": api_loop / steps * 1e6}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-times", type=float, nargs="+", default=[50.0, 5000.0, 20000.0])
    parser.add_argument("--baseline", type=Path, help="another checkout to measure beside this one")
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="rijke_e2e_") as tmp:
        trees = [Tree("this", HERE, Path(tmp))]
        if args.baseline:
            trees.append(Tree("baseline", args.baseline, Path(tmp)))
        for tree in trees:  # build the FMUs first: a build is not part of a run's cost
            tree.measure("-c", CLI, "build")
        rows = {(tree.label, t): [] for tree in trees for t in args.stop_times}
        for _ in range(args.repeats):
            for t in args.stop_times:
                for tree in trees:
                    rows[(tree.label, t)].append(tree.cli(t))
    print(f"# {platform.machine()}, CPython {platform.python_version()}, case1, h = 0.01, "
          f"median of {args.repeats}")
    print(f"{'tree':9s} {'T':>7s} {'steps':>8s} {'wall s':>8s} {'loop s':>8s} {'results s':>10s} "
          f"{'results/loop':>13s} {'peak MB':>8s} {'us/step':>8s} {'in proc':>8s} {'ratio':>6s}")
    for (label, t), runs in rows.items():
        med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
        print(f"{label:9s} {t:7g} {round(t / 0.01):8d} {med['wall']:8.2f} {med['loop']:8.2f} {med['results']:10.2f} "
              f"{med['results'] / med['loop']:13.2f} {med['rss']:8.0f} {med['cli_us']:8.1f} {med['api_us']:8.1f} "
              f"{med['cli_us'] / med['api_us']:6.2f}")


if __name__ == "__main__":
    main()
