"""``rijke-cosim run``: every run of a scenario, its files in results/<scenario>/."""
from __future__ import annotations

import argparse
from contextlib import nullcontext
from pathlib import Path

from ..cosim.errors import EXIT_FAILED
from ..run_size import DEFAULT_MAX_ROWS
from .common import (
    add_figure_options,
    add_option,
    add_scenario_options,
    folder_to_write,
    positive_int,
    print_result,
    progress_wanted,
    scenario_of,
)

REQUIRES = ("..run", "..results", "..rijke.summary")
"""The modules its handler imports (main imports them first, see __init__.py), and
DRAWS where it draws the figures itself."""

DRAWS = "..rijke.plots"


def register(commands) -> None:
    r = commands.add_parser("run", help="co-simulate a scenario; write CSV, JSON and PNG results",
                            description="Co-simulate every run of a scenario; write CSV, JSON and PNG results.")
    add_scenario_options(r, "step", "stop-time", "output-interval", "algorithm", "tolerance", "plant-variant",
                         "controller", "set", "fmi-version")
    r.add_argument("--max-rows", type=positive_int, default=DEFAULT_MAX_ROWS,
                   help=f"refuse a run that would record more rows (default {DEFAULT_MAX_ROWS:,})")
    r.add_argument("--out", help="output folder (default results/<scenario>)")
    add_figure_options(r)
    r.add_argument("--monolithic", action="store_true",
                   help="run the library code in one loop without FMI (the coupling-error reference)")
    r.add_argument("--error-estimate", action="store_true",
                   help="estimate the coupling error against h -> 0 from the run again at 2h and 4h (1.75x "
                        "the cost); written to the JSON summary as coupling_error")
    r.add_argument("--error-columns", action="store_true",
                   help="with --error-estimate: the estimate over time as CSV columns coupling_error.<column>")
    add_option(r, "fmu-dir")
    r.set_defaults(func=handle, requires=REQUIRES, draws=DRAWS)


def handle(args: argparse.Namespace) -> int:
    from ..run import run

    with args.figure_workers or nullcontext() as workers:  # ended whatever happens (main started them)
        scenario = scenario_of(args)
        out_dir = folder_to_write("--out", args.out or Path("results") / scenario.name)
        fmu_dir = None if args.fmu_dir is None else folder_to_write("--fmu-dir", args.fmu_dir)
        try:
            results = run(scenario, out_dir, mode="monolithic" if args.monolithic else "cosimulation",
                          fmu_dir=fmu_dir, progress=progress_wanted(), figure_format=args.format, dpi=args.dpi,
                          figure_workers=workers, max_rows=args.max_rows, error_estimate=args.error_estimate,
                          error_columns=args.error_columns)
        except KeyboardInterrupt as exc:  # the run wrote what it reached, marked interrupted
            detail = f"{exc}; " if str(exc) else ""
            raise KeyboardInterrupt(f"{detail}partial results in {out_dir}") from None
    for result in results:
        print_result(result, out_dir, args.format)
    return 0 if all(r.complete for r in results) else EXIT_FAILED
