"""Instructions per macro step, counted by valgrind (callgrind): a measure that does not
move with the machine's load, for comparing two versions of the code.

    python benchmarks/instructions.py [--baseline CHECKOUT] [--runs floor co:expanded ...]

A run is the floor, or MODE:VARIANT with MODE co (co-simulated) or mono (monolithic)
and VARIANT the plant's, optionally :N for N modes, N actuators and N + 2 sensors (as
cosim_speed.py sizes them; default case1's N = 2), e.g. co:expanded:20.

Wall-clock ratios on these shared machines scatter by 2x between runs; the number of
instructions a step executes does not (counts of one tree repeat to 0.5 %). It is
not a time: the same count runs at different speeds (cache misses, branch prediction),
and the minimal floor's FMI calls run at about twice the instructions per second of this
project's numpy calls. Use it to see what a change of the code does, beside the wall-clock
benchmarks (cosim_speed.py), not instead of them.

For each run it starts Python under callgrind with collection off, and counts only inside
two regions, a run of 1 and one of 3 time units (100 and 300 macro steps of case1); the
difference divided by 200 is a macro step's instructions, without loading, instantiating
or writing. OpenBLAS is held to one thread (OPENBLAS_NUM_THREADS=1): its idle threads spin
after a call and callgrind counts the spinning; the hash seed is fixed and the garbage
collector off inside the regions (one collection of the old generations walks every object,
which made two counts of one run differ by 6 %). With ``--baseline`` the same runs are
counted for another checkout (e.g. ``git worktree add /tmp/start <commit>``), imported
through PYTHONPATH as the package ``rijke_cosim`` (this checkout the same way), with the
addresses fixed (setarch -R): numpy's and BLAS's loops take other paths for other
alignments, and the counts of one tree then repeat to 0.5 %. Needs valgrind and a C compiler.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
RUNS = ("floor", "co:expanded", "co:kings_law", "mono:expanded", "mono:kings_law", "co:expanded:20")
STOP_TIMES = (1.0, 3.0)
# addresses fixed (setarch -R): numpy's and BLAS's loops take other paths for other alignments
NO_ASLR = ["setarch", os.uname().machine, "-R"] if shutil.which("setarch") else []
H = 0.01

# callgrind's client requests: zero the counts and collect from here / stop and dump
REGIONS_C = r"""
#include <valgrind/callgrind.h>
void region_start(void) { CALLGRIND_ZERO_STATS; CALLGRIND_START_INSTRUMENTATION; CALLGRIND_TOGGLE_COLLECT; }
void region_end(void) { CALLGRIND_TOGGLE_COLLECT; CALLGRIND_DUMP_STATS; CALLGRIND_STOP_INSTRUMENTATION; }
"""


def child(run: str, regions_lib: str, fmu_dir: str) -> None:
    """Inside valgrind: one warm-up run, then each stop time in its own region."""
    import ctypes
    import gc

    from rijke_cosim.orchestration.config.scenario import load_scenario
    from rijke_cosim.orchestration.rijke.monolithic import run_monolithic
    from rijke_cosim.orchestration.run import run_cosimulation

    regions = ctypes.CDLL(regions_lib)
    kind, *spec = run.split(":")  # floor, or mode, variant[, N]
    if kind == "floor":
        sys.path.insert(0, str(HERE))
        import cosim_speed

        fmus = cosim_speed.floor_fmus(Path(fmu_dir))
        go = lambda stop: cosim_speed.minimal_floor_us(*fmus, stop)  # noqa: E731
    else:
        variant, sizes = spec[0], [int(n) for n in spec[1:]]  # case1's own sizes, or N = K, S = N + 2
        sets = {
            f"shared.{k}": n + extra for n in sizes for k, extra in (("modes", 0), ("actuators", 0), ("sensors", 2))
        }
        scenario = load_scenario("case1").with_overrides(plant_variant=variant, sets=sets)
        if kind == "co":
            go = lambda stop: run_cosimulation(scenario.with_overrides(stop_time=stop), fmu_dir=fmu_dir)  # noqa: E731
        else:
            go = lambda stop: run_monolithic(scenario.with_overrides(stop_time=stop))  # noqa: E731
    go(0.5)  # builds, imports and the first calls outside the regions
    gc.collect()
    gc.disable()  # a collection of the older generations walks every object: not a step's cost
    for stop in STOP_TIMES:
        regions.region_start()
        go(stop)
        regions.region_end()


def count(run: str, tree: int, python_path: str, tmp: Path, regions_lib: Path) -> int:
    """Instructions per macro step of ``run`` for the code on ``python_path`` (tree number
    ``tree``: paths of one length for every tree, since the addresses depend on them)."""
    out = tmp / f"callgrind.{tree}.{run.replace(':', '-')}.out"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "PYTHONHASHSEED": "0", "PYTHONPATH": python_path}
    fmu_dir = tmp / f"fmus-{tree}"
    fmu_dir.mkdir(exist_ok=True)
    # no check of the exit status: the floor's plain pythonfmu FMUs can abort at the
    # interpreter's exit (pythonfmu releases its interpreter state twice), after the dumps
    done = subprocess.run([*NO_ASLR, "valgrind", "--tool=callgrind", "--instr-atstart=no", "--collect-atstart=no",
                           f"--callgrind-out-file={out}", sys.executable, str(Path(__file__).resolve()),
                           "--child", run, str(regions_lib), str(fmu_dir)],
                          env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    totals = []
    for dump in sorted(tmp.glob(out.name + ".*"), key=lambda p: int(p.suffix[1:])):
        totals.append(
            next(int(line.split()[1]) for line in dump.read_text().splitlines() if line.startswith("totals:"))
        )
    if len(totals) != len(STOP_TIMES):
        last = [line for line in done.stderr.splitlines() if not line.startswith("==")][-3:]
        raise RuntimeError(f"{run}: {len(totals)} of {len(STOP_TIMES)} regions counted (exit {done.returncode}): "
                           + " | ".join(last))
    steps = round((STOP_TIMES[1] - STOP_TIMES[0]) / H)
    return round((totals[1] - totals[0]) / steps)


def tree_path(checkout: Path, tree: int, tmp: Path) -> str:
    """A folder holding ``rijke_cosim`` -> the checkout, for PYTHONPATH; every tree is
    imported so, through paths of one length (this one too), so that the environment and
    the addresses that follow from its size are alike."""
    link_dir = tmp / f"tree-{tree}"
    link_dir.mkdir()
    (link_dir / "rijke_cosim").symlink_to(checkout.resolve())
    return str(link_dir)


def run_name(text: str) -> str:
    """A --runs item, checked: floor, or co|mono:expanded|linear_delay|kings_law[:N]."""
    parts = text.split(":")
    if text == "floor" or (len(parts) in (2, 3) and parts[0] in ("co", "mono")
                           and parts[1] in ("expanded", "linear_delay", "kings_law")
                           and (len(parts) == 2 or (parts[2].isdigit() and int(parts[2]) >= 1))):
        return text
    raise argparse.ArgumentTypeError(f"{text!r}: floor, or co|mono:expanded|linear_delay|kings_law[:N]")


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(*sys.argv[2:5])
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, help="another checkout of the project, counted beside this one")
    parser.add_argument("--runs", nargs="+", default=list(RUNS), type=run_name,
                        help=f"what to count (default: {' '.join(RUNS)})")
    args = parser.parse_args()
    for tool in ("valgrind", "cc"):
        if shutil.which(tool) is None:
            sys.exit(f"instructions.py: {tool} not found (needs valgrind and a C compiler)")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        regions_lib = tmp / "libregions.so"
        (tmp / "regions.c").write_text(REGIONS_C)
        subprocess.run(["cc", "-O1", "-shared", "-fPIC", "-o", str(regions_lib), str(tmp / "regions.c")], check=True)
        checkouts = {"this": HERE.parent} if args.baseline is None else {"baseline": args.baseline, "this": HERE.parent}
        trees = {name: tree_path(checkout, tree, tmp) for tree, (name, checkout) in enumerate(checkouts.items())}
        print(f"# instructions per macro step of case1 (h = {H}), callgrind, between t = "
              f"{STOP_TIMES[0]:g} and {STOP_TIMES[1]:g}")
        print(f"{'run':<16}" + "".join(f"{name:>12}" for name in trees) + ("   this/baseline" if args.baseline else ""))
        for run in args.runs:
            counts = [count(run, tree, path, tmp, regions_lib) for tree, path in enumerate(trees.values())]
            ratio = f"{counts[-1] / counts[0]:16.3f}" if args.baseline else ""
            print(f"{run:<16}" + "".join(f"{c:12,d}" for c in counts) + ratio, flush=True)


if __name__ == "__main__":
    main()
