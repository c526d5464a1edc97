"""A study's comparison (``[comparison]`` in its file): the figures of merit a control
paper tabulates, per value of the ``group`` key (the controller, say) and per
combination of the ``by`` keys (plant variant, step), over the runs that share them
(a Monte Carlo sample of the uncertain parameters):

- ``converged``: the fraction of the runs that settle to 0.1 % of ||eta(0)|| by the horizon;
- ``settling_median``, ``settling_p90``: the 0.1 % settling time over the runs that settled;
- ``peak_median``, ``peak_p90``: the peak |u| over the runs that completed;
- ``largest_step`` (with ``largest_step = true``): the largest communication step at
  which the study's base scenario (no draws) still converges, found as ``max-step``
  finds it, per group value and per ``by`` values other than the step.

Written beside the study's table as ``<study>_comparison.json``, ``.md`` and a figure.
"""
from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .config.study import Study, apply, base_scenario
from .files import atomic_write
from .logs import errors_only

STEP_KEY = "step"
"""The key that ``largest_step`` does not split by (the step is what it searches for)."""


def _numbers(rows: Sequence[dict], key: str, keep: Callable[[dict], bool]) -> list[float]:
    return [float(r[key]) for r in rows if keep(r) and isinstance(r.get(key), float) and math.isfinite(r[key])]


def _quantiles(values: list[float]) -> tuple[float | None, float | None]:
    if not values:
        return None, None
    return float(np.median(values)), float(np.percentile(values, 90))


def compare(rows: Sequence[dict[str, Any]], group: str, by: Sequence[str] = ()) -> list[dict[str, Any]]:
    """One entry per (by values, group value), in the order they first appear in ``rows``
    (a study table's rows, sweep.read_table)."""
    cells: dict[tuple, list[dict]] = {}
    for row in rows:
        cells.setdefault((*(row.get(k) for k in by), row.get(group)), []).append(row)
    out = []
    for key, members in cells.items():
        settled = _numbers(members, "settling_time_0.1pct", lambda r: r.get("converged_0.1pct") is True)
        peaks = _numbers(members, "peak_abs_actuator", lambda r: r.get("status") == "complete")
        settling, peak = _quantiles(settled), _quantiles(peaks)
        out.append({**dict(zip(by, key[:-1], strict=True)), group: key[-1], "runs": len(members),
                    "converged": len(settled) / len(members), "settling_median": settling[0],
                    "settling_p90": settling[1], "peak_median": peak[0], "peak_p90": peak[1]})
    return out


def largest_steps(study: Study, entries: list[dict[str, Any]],
                  fmu_dir: Path | None = None) -> dict[tuple, float | None]:
    """The largest converging step of the base scenario for each distinct (group, by
    values other than the step) of ``entries``, keyed by those values in that order."""
    from .studies import largest_converging_step

    spec = study.comparison or {}
    keys = [spec["group"], *(k for k in spec.get("by", ()) if k != STEP_KEY)]
    base = base_scenario(study)
    found: dict[tuple, float | None] = {}
    for entry in entries:
        key = tuple(entry[k] for k in keys)
        if key not in found:
            with errors_only("rijke_cosim"):  # the steps it tries move the events: it says so for every one
                [limit] = largest_converging_step(apply(base, dict(zip(keys, key, strict=True))), fmu_dir)
            found[key] = limit.largest_step
    return found


def comparison(study: Study, rows: Sequence[dict[str, Any]], fmu_dir: Path | None = None) -> dict[str, Any]:
    """The study's comparison as a JSON-ready dict: its settings and its entries."""
    spec = study.comparison or {}
    group, by = spec["group"], list(spec.get("by", ()))
    entries = compare(rows, group, by)
    if spec.get("largest_step", True):
        steps = largest_steps(study, entries, fmu_dir)
        keys = [group, *(k for k in by if k != STEP_KEY)]
        for entry in entries:
            entry["largest_step"] = steps[tuple(entry[k] for k in keys)]
    return {"study": study.name, "scenario": study.scenario, "group": group, "by": by, "runs": len(rows),
            "sampled": list(study.sampled), "entries": entries}


def _cell(value: Any, digits: str = ".3g") -> str:
    if value is None:
        return "–"
    return f"{value:{digits}}" if isinstance(value, float) else str(value)


def markdown_table(result: dict[str, Any]) -> str:
    """The comparison as a Markdown table (docs/controllers.md shows one)."""
    by, group = result["by"], result["group"]
    has_step = any("largest_step" in e for e in result["entries"])
    head = [*by, group, "runs", "converged", "settling median", "settling p90", "peak |u| median", "peak |u| p90"]
    head += ["largest step"] if has_step else []
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in result["entries"]:
        cells = [*(_cell(e[k], "g") for k in by), str(e[group]), str(e["runs"]), f"{e['converged']:.0%}",
                 _cell(e["settling_median"]), _cell(e["settling_p90"]), _cell(e["peak_median"]),
                 _cell(e["peak_p90"])]
        cells += [_cell(e.get("largest_step"))] if has_step else []
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_comparison(study: Study, rows: Sequence[dict[str, Any]], out_dir: Path, fmu_dir: Path | None = None,
                     caption: str = "") -> list[Path]:
    """``<study>_comparison.json``, ``.md`` and ``.png`` in ``out_dir``."""
    from .rijke.plots import plot_study_comparison

    result = comparison(study, rows, fmu_dir)
    stem = out_dir / f"{study.name}_comparison"
    json_path, md_path = stem.with_suffix(".json"), stem.with_suffix(".md")
    atomic_write(json_path, lambda tmp: tmp.write_text(json.dumps(result, indent=1) + "\n"))
    atomic_write(md_path, lambda tmp: tmp.write_text(markdown_table(result)))
    figure = plot_study_comparison(result, stem.with_suffix(".png"), atomic_write, caption)
    return [json_path, md_path, figure]
