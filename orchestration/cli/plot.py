"""``rijke-cosim plot``: a figure of any result CSV over time."""
from __future__ import annotations

import argparse
from pathlib import Path

from .common import CommandError, add_figure_options

REQUIRES = ("..results", "..rijke.plots")
"""The modules its handler imports (main imports them first, see __init__.py)."""


def register(commands) -> None:
    pl = commands.add_parser("plot", help="plot variables of a result CSV from any FMI tool",
                             description="Plot variables of a result CSV (this project's, fmpy's, libcosim's, "
                                         "fmusim's) over time, one panel per variable (array elements share one).")
    pl.add_argument("csv", help="the result file (a 'time' column and one column per variable)")
    pl.add_argument("--variables", nargs="+", metavar="NAME",
                    help="the columns to plot; a name without [i] takes all its elements (default: every column)")
    pl.add_argument("-o", "--output", help="the figure to write (default: the CSV's name with the format's suffix)")
    add_figure_options(pl, dpi=150)
    pl.set_defaults(func=handle, requires=REQUIRES)


def handle(args: argparse.Namespace) -> int:
    from ...fmi_adapter.names import expand
    from ..results import atomic_write, read_result_csv
    from ..rijke.plots import plot_csv

    source = Path(args.csv)
    try:
        rows = read_result_csv(source)
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise CommandError(f"{source}: cannot read it as a result CSV ({exc})") from None
    names = [n for n in rows.dtype.names if n != "time"]
    wanted = []
    for name in args.variables or names:
        found = expand(name, names)
        if not found:
            raise CommandError(f"{source} has no column {name!r}; it has {', '.join(names[:12])}"
                               f"{' ...' if len(names) > 12 else ''}")
        wanted += found
    out = Path(args.output) if args.output else source.with_suffix(f".{args.format}")
    print(f"wrote {plot_csv(rows, wanted, out, source.name, args.format, args.dpi, atomic_write)}")
    return 0
