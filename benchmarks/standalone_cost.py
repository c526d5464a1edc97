"""What a standalone FMU costs against a normal one, side by side in one run (issue 32).

    python benchmarks/standalone_cost.py [--steps 5000] [--repeats 5]

Builds case1's two FMUs (FMI 2.0) normal and standalone, and runs case1 in the project's
C master (tests/native_host/fmi_host.c, no Python in its process, empty environment):
the normal FMUs start the building interpreter, the standalone ones their own runtime;
where a mount namespace is allowed (root), the standalone ones run once more with every
Python of the machine hidden. Reports each FMU's size, the first fmi2Instantiate (the
one that starts Python: the plant's) and the co-simulated step's cost from the master's
own timings (its stderr), medians over --repeats rounds of one run of each kind, and the
step-cost ratio as the median of each round's own ratio. Then the same in a Python host:
this project's master (fmpy) in a fresh process per run, the normal FMUs in its own
interpreter, the standalone ones in their runtime beside it; "start" is that process's
time from loading the FMUs to the first step (the standalone runtime's start included).
"""
from __future__ import annotations

import argparse
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import fmpy

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the C master's script writer and the namespace helper

from helpers.c_host import EMPTY_ENVIRONMENT, host_script  # noqa: E402
from helpers.no_python import run_without_python, why_not  # noqa: E402

from rijke_cosim.orchestration.build import BuildOptions, build_fmu  # noqa: E402
from rijke_cosim.orchestration.config.scenario import load_scenario  # noqa: E402

MODELS = {"plant": "RijkePlant", "controller": "LearningController"}
PYTHON_HOST = """
import dataclasses, sys, time
from pathlib import Path
from rijke_cosim.orchestration.config.scenario import load_scenario
from rijke_cosim.orchestration.run import run_cosimulation
steps, plant, controller = int(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
s = load_scenario("case1").with_overrides(stop_time=steps * 0.01)
files = {s.roles["plant"]: plant, s.roles["controller"]: controller}
s = dataclasses.replace(s, components={n: dataclasses.replace(c, model=None, fmu=files[n])
                                       for n, c in s.components.items()})
t = time.perf_counter()
r = run_cosimulation(s)
assert r.complete, r.error
print(time.perf_counter() - t - r.wall_time, r.wall_time / steps * 1e6)
"""


def compile_host(folder: Path) -> Path:
    exe = folder / "fmi_host"
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run([shutil.which("cc") or "gcc", "-O2", f"-I{headers}", str(ROOT / "tests/native_host/fmi_host.c"),
                    "-o", str(exe), "-ldl"], check=True)
    return exe


def timings(stderr: str, steps: int) -> tuple[float, float]:
    """(the first fmi2Instantiate in s, µs per co-simulated step) from the master's stderr."""
    first = float(re.search(r"# fmi2Instantiate \S+ ([\d.]+) s", stderr).group(1))  # type: ignore[union-attr]
    stepping = float(re.search(r"# stepped \d+ steps in ([\d.]+) s", stderr).group(1))  # type: ignore[union-attr]
    return first, 1e6 * stepping / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="rijke_standalone_bench_") as tmp:
        root = Path(tmp)
        scenario = load_scenario("case1").with_overrides(stop_time=args.steps * 0.01)
        fmus = {kind: {name: build_fmu(model, BuildOptions(standalone=kind == "standalone"),
                                       root / kind / f"{model}.fmu") for name, model in MODELS.items()}
                for kind in ("normal", "standalone")}
        host = compile_host(root)
        scripts = {kind: host_script(scenario, root / "normal", root / f"unzip_{kind}", args.steps, fmus=fmus[kind])[0]
                   for kind in fmus}
        reason = why_not()

        def run(kind: str, hidden: bool) -> tuple[float, float]:
            if hidden:
                done = run_without_python([str(host)], root / "empty", input=scripts[kind])
            else:
                done = subprocess.run([str(host)], input=scripts[kind], env=EMPTY_ENVIRONMENT, capture_output=True,
                                      text=True, timeout=600)
            if done.returncode != 0:
                raise SystemExit(f"{kind}: exit {done.returncode}: {done.stderr[-1000:]}")
            return timings(done.stderr, args.steps)

        def run_in_python(kind: str) -> tuple[float, float]:
            done = subprocess.run([sys.executable, "-c", PYTHON_HOST, str(args.steps), str(fmus[kind]["plant"]),
                                   str(fmus[kind]["controller"])], capture_output=True, text=True, timeout=600)
            if done.returncode != 0:
                raise SystemExit(f"python host, {kind}: exit {done.returncode}: {done.stderr[-1000:]}")
            start, step = done.stdout.split()
            return float(start), float(step)

        rows: dict[str, list[tuple[float, float]]] = {"normal": [], "standalone": [], "standalone, no Python": []}
        in_python: dict[str, list[tuple[float, float]]] = {"normal": [], "standalone": []}
        for _ in range(args.repeats):
            rows["normal"].append(run("normal", False))
            rows["standalone"].append(run("standalone", False))
            if reason is None:
                rows["standalone, no Python"].append(run("standalone", True))
            for kind in in_python:
                in_python[kind].append(run_in_python(kind))
        print(f"case1, {args.steps} steps of h = 0.01 in the C master; medians of {args.repeats} rounds")
        for name in MODELS.values():
            sizes = [fmus[kind][key].stat().st_size / 1e6 for kind in fmus for key in MODELS if MODELS[key] == name]
            print(f"  {name}: normal {sizes[0]:.2f} MB, standalone {sizes[1]:.1f} MB")
        print(f"  {'':24s} {'first fmi2Instantiate':>22s} {'µs/step':>9s} {'ratio to normal':>16s}")
        for kind, measured in rows.items():
            if not measured:
                print(f"  {kind:24s} not measured: {reason}")
                continue
            ratio = statistics.median(m[1] / n[1] for m, n in zip(measured, rows["normal"], strict=True))
            print(f"  {kind:24s} {statistics.median(m[0] for m in measured):20.3f} s "
                  f"{statistics.median(m[1] for m in measured):9.1f} {ratio:16.3f}")
        print("the same in a Python host (this project's master, a fresh process per run)")
        print(f"  {'':24s} {'start':>22s} {'µs/step':>9s} {'ratio to normal':>16s}")
        for kind, measured in in_python.items():
            ratio = statistics.median(m[1] / n[1] for m, n in zip(measured, in_python["normal"], strict=True))
            print(f"  {kind:24s} {statistics.median(m[0] for m in measured):20.3f} s "
                  f"{statistics.median(m[1] for m in measured):9.1f} {ratio:16.3f}")


if __name__ == "__main__":
    main()
