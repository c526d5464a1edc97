"""The paper's figure set: the open loop (expanded and King's law) and Cases 1-4."""
from __future__ import annotations

import json
from pathlib import Path

from .config.scenario import load_scenario
from .files import atomic_write
from .results import write_results
from .rijke.plots import plot_comparison
from .rijke.summary import summarize
from .run import run

PAPER_RUNS = (("open_loop", None), ("open_loop", "kings_law"), ("case1", None), ("case2", None),
              ("case3", None), ("case4", None))


def run_paper(out_dir: Path, fmu_dir: Path | None = None, progress: bool = False, figure_format: str = "png",
              dpi: int = 120):
    """Run every case, write each run's files, a comparison figure and paper_summary.json
    (figures as ``figure_format``: png, pdf or svg)."""
    out_dir = Path(out_dir)
    results = []
    for name, variant in PAPER_RUNS:
        scenario = load_scenario(name).with_overrides(plant_variant=variant)
        for result in run(scenario, None, fmu_dir=fmu_dir, progress=progress):
            if variant is not None:
                result.name = f"{result.name}_{variant}"
            write_results(result, out_dir, fmt=figure_format, dpi=dpi)
            results.append(result)
    closed = [r for r in results if "controller" in r.roles]
    files = [plot_comparison(closed, out_dir / f"comparison.{figure_format}", atomic_write, figure_format, dpi)]
    summaries = [summarize(r) for r in results]
    files.append(atomic_write(out_dir / "paper_summary.json",
                         lambda p: p.write_text(json.dumps(summaries, indent=2, allow_nan=False) + "\n")))
    return results, files
