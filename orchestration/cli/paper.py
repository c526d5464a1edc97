"""``rijke-cosim paper``: the paper's open loop and Cases 1-4, every figure."""
from __future__ import annotations

import argparse

from ..cosim.errors import EXIT_FAILED
from .common import add_figure_options, add_option, folder_to_write, print_result, progress_wanted

REQUIRES = ("..paper",)
"""The modules its handler imports (main imports them first, see __init__.py)."""


def register(commands) -> None:
    p = commands.add_parser("paper", help="run the paper's open loop and Cases 1-4; write the figure set",
                            description="Run the paper's open loop (expanded and King's law) and Cases 1-4; "
                                        "write every figure, comparison.png and paper_summary.json.")
    p.add_argument("--out", default="results/paper", help="output folder (default results/paper)")
    add_figure_options(p)
    add_option(p, "fmu-dir")
    p.set_defaults(func=handle, requires=REQUIRES)


def handle(args: argparse.Namespace) -> int:
    from ..paper import run_paper

    out_dir = folder_to_write("--out", args.out)
    fmu_dir = None if args.fmu_dir is None else folder_to_write("--fmu-dir", args.fmu_dir)
    results, files = run_paper(out_dir, fmu_dir=fmu_dir, progress=progress_wanted(),
                               figure_format=args.format, dpi=args.dpi)
    for result in results:
        print_result(result, out_dir, args.format)
    print(f"figures: {', '.join(f.name for f in files)}")
    return 0 if all(r.complete for r in results) else EXIT_FAILED
