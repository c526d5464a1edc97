"""Reproduce the paper's figures: the open loop (expanded and King's law) and Cases 1-4,
each run's CSV, JSON and figures, a comparison of the cases and a summary table.

    python examples/paper_figures.py [--out results/paper] [--stop-time 50]

The same as `rijke-cosim paper`, written out with the Python API so that it can be
changed: a different horizon, plant variant or set of cases is a line here.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from rijke_cosim.orchestration.config.scenario import load_scenario
from rijke_cosim.orchestration.files import atomic_write
from rijke_cosim.orchestration.paper import PAPER_RUNS
from rijke_cosim.orchestration.results import write_results
from rijke_cosim.orchestration.rijke.plots import plot_comparison
from rijke_cosim.orchestration.rijke.summary import summarize
from rijke_cosim.orchestration.run import run

CASES = PAPER_RUNS  # (scenario, plant variant or None): change this line for other cases


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/paper", help="output folder")
    parser.add_argument("--stop-time", type=float, default=50.0, help="horizon of every case (the paper's: 50)")
    args = parser.parse_args()
    out = Path(args.out)
    results = []
    for name, variant in CASES:
        scenario = load_scenario(name).with_overrides(plant_variant=variant, stop_time=args.stop_time)
        for result in run(scenario):
            if variant is not None:
                result.name = f"{result.name}_{variant}"
            write_results(result, out)
            results.append(result)
            print(f"{result.name}: {result.status}")
    plot_comparison([r for r in results if "controller" in r.roles], out / "comparison.png", atomic_write)
    summary = [summarize(r) for r in results]
    atomic_write(out / "paper_summary.json", lambda p: p.write_text(json.dumps(summary, indent=2) + "\n"))
    print(f"figures and tables in {out}")


if __name__ == "__main__":
    main()
