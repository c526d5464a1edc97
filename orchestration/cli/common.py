"""What several commands share: their options (one help text each), reading the scenario
a command names with its overrides, and the one-line report of a run."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ..cosim.errors import CosimError

FIGURE_FORMATS = ("png", "pdf", "svg")


class CommandError(CosimError):
    """A user-facing error of the command line itself (a malformed option): one line."""


def _existing_ancestor(path: Path) -> Path:
    """The nearest of ``path`` and its parents that exists (the folder a new path is made in)."""
    path = path.absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _writable_place(option: str, given: Path, folder: Path) -> None:
    """``folder`` (where ``given``, what the user typed, goes) is there to write in, or
    may be made: it, or what exists above it, is a folder this process may write in."""
    ancestor = _existing_ancestor(folder)
    if not ancestor.is_dir():
        raise CommandError(f"{option} {given}: {ancestor} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise CommandError(f"{option} {given}: cannot write in {ancestor}")


def folder_to_write(option: str, path: Path | str) -> Path:
    """A folder a command writes into, checked before it starts: an existing folder, or
    a new one it can make (nothing is made here)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise CommandError(f"{option} {path}: is a file, not a folder")
    _writable_place(option, path, path)
    return path


def file_to_write(option: str, path: Path | str) -> Path:
    """A file a command writes (replacing one that is there), checked before it starts:
    not a folder, in a folder it can write in or make."""
    path = Path(path)
    if path.is_dir():
        raise CommandError(f"{option} {path}: is a folder, not a file")
    _writable_place(option, path, path.parent)
    return path


def file_to_read(option: str, path: Path | str) -> Path:
    """A file a command reads: it exists and is a file."""
    path = Path(path)
    if not path.exists():
        raise CommandError(f"{option} {path}: no such file")
    if not path.is_file():
        raise CommandError(f"{option} {path}: is a folder, not a file")
    return path


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


def add_figure_options(p: argparse.ArgumentParser, dpi: int = 120) -> None:
    p.add_argument("--format", choices=FIGURE_FORMATS, default="png", help="format of the figures (default png)")
    p.add_argument("--dpi", type=positive_int, default=dpi, help=f"resolution of PNG figures (default {dpi})")


def scenario_options() -> dict[str, dict]:
    """The options of the commands that take a scenario, by name (one help text each)."""
    from ..config.choices import ALGORITHM_NAMES, CONTROLLER_MODELS, DEFAULT_TOLERANCE, FMI_VERSIONS, PLANT_VARIANTS

    return {
        "step": dict(type=float, help="communication step h (nondimensional; default: the scenario's)"),
        "stop-time": dict(type=float, help="stop time (nondimensional; default: the scenario's)"),
        "algorithm": dict(choices=list(ALGORITHM_NAMES),
                          help="co-simulation algorithm (default: the scenario's); adaptive: steps chosen by their "
                               "error, at most --step"),
        "tolerance": dict(type=float, help="the adaptive algorithm's tolerance: the error relative to each output's "
                                           f"peak (default {DEFAULT_TOLERANCE:g})"),
        "plant-variant": dict(choices=list(PLANT_VARIANTS),
                              help="heat-release model of the plant role (default: the scenario's)"),
        "controller": dict(choices=list(CONTROLLER_MODELS), dest="controller_model",
                           help="built-in model of the controller role (default: the scenario's)"),
        "set": dict(action="append", default=[], metavar="COMPONENT.NAME=VALUE",
                    help="set a parameter or start value (TOML value; repeatable); shared.NAME for a shared value"),
        "output-interval": dict(type=float, help="record every k-th communication point: a whole multiple of "
                                                   "the step (default: the scenario's, else every step)"),
        "fmu-dir": dict(default=None, help="where the FMUs are built and found (default: the user's cache "
                                           "folder; 'rijke-cosim build' prints it)"),
        "fmi-version": dict(choices=list(FMI_VERSIONS),
                            help="FMI version of every built-in model's FMU (default: the scenario's, else 2.0)"),
    }


def add_scenario_options(parser: argparse.ArgumentParser, *names: str) -> None:
    """The scenario argument and the named overrides, with one help text each everywhere."""
    parser.add_argument("scenario", help="a shipped scenario (see 'list') or a .toml file")
    for name in names:
        add_option(parser, name)


def add_option(parser: argparse.ArgumentParser, name: str) -> None:
    """One of :func:`scenario_options` (e.g. ``fmu-dir`` for a command without a scenario)."""
    parser.add_argument(f"--{name}", **scenario_options()[name])


def add_export_options(parser: argparse.ArgumentParser, suffix: str) -> None:
    """The file an export writes (``-o``) and the run it exports (``--run``)."""
    parser.add_argument("-o", "--output", required=True, help=f"the {suffix} file to write")
    parser.add_argument("--run", help="the run to export, for a scenario with several (e.g. case3's case3_s1.25)")


def parse_sets(pairs: list[str]) -> dict:
    from ..config.scenario import parse_value

    sets = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise CommandError(f"--set {pair!r}: write component.variable=value")
        sets[key.strip()] = parse_value(value.strip())
    return sets


def scenario_of(args):
    """The scenario named on the command line, with the overrides of the options the
    command has (see add_scenario_options)."""
    from ..config.scenario import load_scenario

    return load_scenario(args.scenario).with_overrides(
        step=getattr(args, "step", None), stop_time=getattr(args, "stop_time", None),
        algorithm=getattr(args, "algorithm", None), plant_variant=getattr(args, "plant_variant", None),
        controller_model=getattr(args, "controller_model", None), sets=parse_sets(getattr(args, "set", [])),
        fmi_version=getattr(args, "fmi_version", None),
        output_interval=getattr(args, "output_interval", None), tolerance=getattr(args, "tolerance", None))


def print_result(result, out_dir: Path, figure_format: str = "png") -> None:
    """The run's line (rijke/summary.py), its error also on stderr, and where its files are."""
    from ..rijke.summary import summary_line

    print(summary_line(result))
    taken = result.settings.get("adaptive")
    if taken and taken["accepted_steps"]:
        print(f"  adaptive, TOL {result.settings['tolerance']:g}: {taken['accepted_steps']:,} accepted steps "
              f"({taken['rejected_steps']:,} rejected), h from {taken['shortest_step']:.3g} to "
              f"{taken['longest_step']:.3g}")
    error = (result.summary or {}).get("coupling_error")
    if error is not None:
        print(f"  coupling error (estimated): {coupling_error_line(error)}")
    if result.error:  # also on stderr, where errors go
        print(f"rijke-cosim: {result.name}: {result.error}", file=sys.stderr)
    print(f"  results in {out_dir}/{result.name}.{{csv,json}} and {result.name}_*.{figure_format}")


def coupling_error_line(error: dict | str) -> str:
    """The largest estimated error of each variable, grouped by array: 'plant.eta <= 0.023, ...'."""
    if isinstance(error, str):
        return error
    largest: dict[str, float] = {}
    for column, value in error["largest"].items():
        name = column.split("[", 1)[0]
        largest[name] = max(largest.get(name, 0.0), value)
    return ", ".join(f"{name} <= {value:.2g}" for name, value in largest.items()) + (
        f" ({error['note']})" if error.get("note") else "")


def progress_wanted() -> bool:
    """A progress bar only where someone watches: stderr is a terminal."""
    return sys.stderr.isatty()
