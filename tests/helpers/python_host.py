"""Run by another interpreter (a venv of its own, e.g. numpy 1.26 without scipy): fmpy
steps each FMU given, two instances of the first at once on two threads, and reports
its own numpy before and after, what it imported, its child processes, and the outputs
(an .npz).

    python python_host.py OUT.npz FMU [FMU ...]
"""
import json
import sys
import threading
from pathlib import Path

import numpy
from fmpy import simulate_fmu

STOP, STEP = 5.0, 0.01


def main() -> None:
    out, fmus = sys.argv[1], sys.argv[2:]
    before = [numpy.__version__, numpy.__file__]
    results = {f"r{i}": simulate_fmu(fmu, stop_time=STOP, output_interval=STEP, step_size=STEP)
               for i, fmu in enumerate(fmus)}
    threaded: dict[int, object] = {}

    def simulate(k: int) -> None:
        threaded[k] = simulate_fmu(fmus[0], stop_time=STOP, output_interval=STEP, step_size=STEP)

    threads = [threading.Thread(target=simulate, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    results.update({f"thread{k}": v for k, v in threaded.items()})
    children = sum(len(p.read_text().split()) for p in Path("/proc/self/task").glob("*/children"))
    numpy.savez(out, **results)
    print(json.dumps({"before": before, "after": [numpy.__version__, numpy.__file__],
                      "scipy": "scipy" in sys.modules, "registry": hasattr(sys, "_rijke_cosim_binaries"),
                      "children": children,
                      "slave_modules": sorted(m for m in sys.modules if m.startswith(("rijke", "pythonfmu")))}))


if __name__ == "__main__":
    main()
