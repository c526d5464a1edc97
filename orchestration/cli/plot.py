"""``rijke-cosim plot``: a figure of any result CSV over time."""
from __future__ import annotations

import argparse
from pathlib import Path

from .common import CommandError, add_figure_options, file_to_read, file_to_write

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
    add_figure_options(pl)
    pl.set_defaults(func=handle, requires=REQUIRES)


def handle(args: argparse.Namespace) -> int:
    from ..files import atomic_write
    from ..results import read_result_csv
    from ..rijke.plots import plot_csv

    source = file_to_read("the result file", args.csv)
    out = file_to_write("-o", args.output) if args.output else source.with_suffix(f".{args.format}")
    try:
        rows = read_result_csv(source)
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise CommandError(f"{source}: cannot read it as a result CSV ({exc})") from None
    names = [n for n in rows.dtype.names or () if n != "time"]
    wanted = []
    for name in args.variables or names:
        wanted += _columns(name, names, source)
    figure = plot_csv(rows, wanted, out, source.name, args.format, args.dpi, atomic_write,
                      skip_constant=not args.variables)  # what was asked for is drawn, constant or not
    print(f"wrote {figure}")
    return 0


def _columns(name: str, names: list[str], source: Path) -> list[str]:
    """The columns ``name`` stands for: itself or its elements ``name[i]``, written with
    or without its component (``eta`` for ``plant.eta[1]``, ... when only one component
    has it); CommandError names every column there is, or the components to choose from."""
    from ...fmi_adapter.names import expand

    found = expand(name, names)
    if found:
        return found
    by_component: dict[str, list[str]] = {}
    for column in names:
        component, dot, variable = column.partition(".")
        if dot and expand(name, [variable]):
            by_component.setdefault(component, []).append(column)
    if len(by_component) == 1:
        return next(iter(by_component.values()))
    if by_component:
        raise CommandError(f"{source}: {name!r} is a column of several components; write one of "
                           f"{', '.join(f'{c}.{name}' for c in by_component)}")
    raise CommandError(f"{source} has no column {name!r}; its columns: {', '.join(names)}")
