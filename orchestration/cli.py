"""The ``rijke-cosim`` command line.

Errors are one line on stderr and a non-zero exit (2 for bad input, 1 for a failed
simulation), never a traceback.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .. import __version__

EXIT_FAILED, EXIT_USAGE = 1, 2


class CommandError(Exception):
    """A user-facing error: printed as one line."""

    def __init__(self, message: str, exit_code: int = EXIT_USAGE):
        super().__init__(message)
        self.exit_code = exit_code


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


FIGURE_FORMATS = ("png", "pdf", "svg")


def _add_figure_options(p: argparse.ArgumentParser, dpi: int = 120) -> None:
    p.add_argument("--format", choices=FIGURE_FORMATS, default="png", help="format of the figures (default png)")
    p.add_argument("--dpi", type=_positive_int, default=dpi, help=f"resolution of PNG figures (default {dpi})")


def _add_build_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--modes", type=_positive_int, default=2, help="number of acoustic modes N (default 2)")
    p.add_argument("--actuators", type=_positive_int, default=None, help="number of actuators K (default N)")
    p.add_argument("--sensors", type=_positive_int, default=4, help="number of sensors S >= N (default 4)")


def _build_options(args):
    from .build import BuildOptions

    options = BuildOptions(args.modes, args.actuators or args.modes, args.sensors)
    options.validate()
    return options


def cmd_build(args) -> int:
    from .build import RECIPES, build_fmu

    options = _build_options(args)
    out = Path(args.out)
    for model in RECIPES:
        path = build_fmu(model, options, out / f"{model}.fmu")
        print(f"built {path} (N={options.modes}, K={options.actuators}, S={options.sensors})")
    return 0


def _print_result(result, out_dir: Path, figure_format: str = "png") -> None:
    from .results import summarize

    summary = summarize(result)
    line = f"{result.name}: {result.status}"
    if "settling_time_0.1pct" in summary:
        end = summary["time_reached"]
        for label, key in (("1 %", "settling_time_1pct"), ("0.1 %", "settling_time_0.1pct")):
            t = summary.get(key)
            line += f", settles to {label} at t = {t:.2f}" if t is not None else f", not settled to {label} by t = {end:g}"
    if "peak_abs_actuator" in summary:
        line += f", peak |u| = {summary['peak_abs_actuator']:.4g}"
    if "final_k1" in summary:
        line += f", k1 = {summary['final_k1']:.4g}, k2 = {summary['final_k2']:.4g}"
    print(line)
    if result.error:  # also on stderr, where errors go
        print(f"rijke-cosim: {result.name}: {result.error}", file=sys.stderr)
    print(f"  results in {out_dir}/{result.name}.{{csv,json}} and {result.name}_*.{figure_format}")


def _parse_sets(pairs: list[str]) -> dict:
    from .scenario import parse_value

    sets = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise CommandError(f"--set {pair!r}: write component.variable=value")
        sets[key.strip()] = parse_value(value.strip())
    return sets


def _scenario(args):
    """The scenario named on the command line, with the overrides of the options the
    command has (see _add_scenario_options)."""
    from .scenario import load_scenario

    return load_scenario(args.scenario).with_overrides(
        step=getattr(args, "step", None), stop_time=getattr(args, "stop_time", None),
        algorithm=getattr(args, "algorithm", None), plant_variant=getattr(args, "plant_variant", None),
        sets=_parse_sets(getattr(args, "set", [])))


def cmd_run(args) -> int:
    from .run import run

    scenario = _scenario(args)
    out_dir = Path(args.out) if args.out else Path("results") / scenario.name
    results = run(scenario, out_dir, mode="monolithic" if args.monolithic else "cosimulation",
                  fmu_dir=args.fmu_dir, progress=sys.stderr.isatty(), figure_format=args.format, dpi=args.dpi)
    for result in results:
        _print_result(result, out_dir, args.format)
    return 0 if all(r.complete for r in results) else EXIT_FAILED


def cmd_list(args) -> int:
    from .scenario import available_scenarios, load_scenario
    from .sweep import available_studies, load_study

    print("scenarios (rijke-cosim run NAME):")
    for name in available_scenarios():
        s = load_scenario(name)
        runs = f" (runs: {', '.join(r.name for r in s.runs)})" if s.runs else ""
        print(f"  {name:<24} {s.description}{runs}")
    print("studies (rijke-cosim sweep NAME):")
    for name in available_studies():
        study = load_study(name)
        print(f"  {name:<24} {len(study.runs)} runs of {study.scenario}: {study.description}")
    return 0


def cmd_paper(args) -> int:
    from .paper import run_paper

    out_dir = Path(args.out)
    results, files = run_paper(out_dir, fmu_dir=args.fmu_dir, progress=sys.stderr.isatty(),
                               figure_format=args.format, dpi=args.dpi)
    for result in results:
        _print_result(result, out_dir, args.format)
    print(f"figures: {', '.join(f.name for f in files)}")
    return 0 if all(r.complete for r in results) else EXIT_FAILED


def cmd_max_step(args) -> int:
    from .studies import largest_converging_step

    for limit in largest_converging_step(_scenario(args), fmu_dir=args.fmu_dir):
        if limit.largest_step is None:
            print(f"{limit.run}: does not converge even at the scenario's step")
        else:
            print(f"{limit.run}: largest converging step {limit.largest_step:.6g} "
                  f"(next tried that failed: {min((h for h, ok in limit.tried if not ok), default=float('nan')):.6g}; "
                  f"{len(limit.tried)} runs)")
    return 0


def cmd_export_fmu(args) -> int:
    from .container import export_fmu

    print(f"wrote {export_fmu(_scenario(args), Path(args.output), args.run, fmu_dir=args.fmu_dir)}")
    return 0


def cmd_export_ssp(args) -> int:
    from .ssp import export_ssp

    print(f"wrote {export_ssp(_scenario(args), Path(args.output), args.run)}")
    return 0


def cmd_sweep(args) -> int:
    from .sweep import load_study, plot_study, read_table, run_study

    study = load_study(args.study)
    out_dir = Path(args.out) if args.out else Path("results") / study.name
    table = run_study(study, out_dir, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                      fmu_dir=args.fmu_dir, progress=sys.stderr.isatty())
    rows = read_table(table)
    converged = sum(1 for r in rows if r.get("converged_0.1pct") is True)
    failed = sum(1 for r in rows if r.get("status") not in ("complete",))
    print(f"{study.name}: {len(rows)} runs, {converged} converged to 0.1 %, {failed} failed or diverged")
    print(f"  table: {table}")
    for f in plot_study(study, table):
        print(f"  figure: {f}")
    return 0


_SCENARIO_OPTIONS = {
    "step": dict(type=float, help="communication step h (nondimensional; default: the scenario's)"),
    "stop-time": dict(type=float, help="stop time (nondimensional; default: the scenario's)"),
    "algorithm": dict(choices=["gauss-seidel", "jacobi"], help="co-simulation algorithm (default: the scenario's)"),
    "plant-variant": dict(choices=["expanded", "linear_delay", "kings_law"],
                          help="heat-release model of the plant role (default: the scenario's)"),
    "set": dict(action="append", default=[], metavar="COMPONENT.NAME=VALUE",
                help="set a parameter or start value (TOML value; repeatable); shared.NAME for a shared value"),
    "fmu-dir": dict(default=None, help="where the FMUs are built and found (default fmus/)"),
}


def _add_scenario_options(parser: argparse.ArgumentParser, *names: str) -> None:
    """The scenario argument and the named overrides, with one help text each everywhere."""
    parser.add_argument("scenario", help="a shipped scenario (see 'list') or a .toml file")
    for name in names:
        parser.add_argument(f"--{name}", **_SCENARIO_OPTIONS[name])


def cmd_plot(args) -> int:
    from ..fmi_adapter.names import expand
    from .plots import plot_csv
    from .results import atomic_write, read_result_csv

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


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rijke-cosim",
        description="FMI co-simulation of a Rijke-tube thermoacoustic plant and a learning-enabled controller.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    b = sub.add_parser("build", help="build the FMUs into fmus/", description="Build both FMUs.")
    _add_build_options(b)
    b.add_argument("--out", default="fmus", help="folder for the FMUs (default fmus/)")
    b.set_defaults(func=cmd_build)

    r = sub.add_parser("run", help="co-simulate a scenario; write CSV, JSON and PNG results",
                       description="Co-simulate every run of a scenario; write CSV, JSON and PNG results.")
    _add_scenario_options(r, "step", "stop-time", "algorithm", "plant-variant", "set")
    r.add_argument("--out", help="output folder (default results/<scenario>)")
    _add_figure_options(r)
    r.add_argument("--monolithic", action="store_true",
                   help="run the library code in one loop without FMI (the coupling-error reference)")
    r.add_argument("--fmu-dir", **_SCENARIO_OPTIONS["fmu-dir"])
    r.set_defaults(func=cmd_run)

    m = sub.add_parser("max-step", help="find the largest communication step that still converges",
                       description="Scan the communication step h = horizon/n up from the scenario's step, then "
                                   "bisect: the largest h below which every step tried converges.")
    _add_scenario_options(m, "algorithm", "plant-variant", "set", "fmu-dir")
    m.set_defaults(func=cmd_max_step)

    x = sub.add_parser("export-ssp", help="write a scenario as an SSP 1.0 package (.ssp) with its FMUs",
                       description="Write one run of a scenario as an SSP 1.0 package with its FMUs.")
    _add_scenario_options(x, "step", "stop-time", "plant-variant", "set")
    x.add_argument("-o", "--output", required=True, help="the .ssp file to write")
    x.add_argument("--run", help="the run to export, for a scenario with several (e.g. case3's case3_s1.25)")
    x.set_defaults(func=cmd_export_ssp)

    f = sub.add_parser("export-fmu", help="write a scenario's closed loop as one co-simulation FMU",
                       description="Write one run of a scenario (plant and controller, wired and parameterised) "
                                   "as a single FMI 2.0 co-simulation FMU, stepped Gauss-Seidel like 'run'; "
                                   "any FMI tool runs it with its DefaultExperiment.")
    _add_scenario_options(f, "step", "stop-time", "plant-variant", "set", "fmu-dir")
    f.add_argument("-o", "--output", required=True, help="the .fmu file to write")
    f.add_argument("--run", help="the run to export, for a scenario with several (e.g. case3's case3_s1.25)")
    f.set_defaults(func=cmd_export_fmu)

    w = sub.add_parser("sweep", help="run a parameter study (grid or Monte Carlo) on Dask",
                       description="Run a grid or seeded Monte Carlo study on a Dask cluster; append each run's "
                                   "row to the study's table as it finishes.")
    w.add_argument("study", help="a shipped study (see 'list') or a .toml file")
    w.add_argument("--workers", type=_positive_int, default=2, help="local worker processes (default 2)")
    w.add_argument("--scheduler", help="address of an existing Dask scheduler, e.g. tcp://127.0.0.1:8786")
    w.add_argument("--out", help="output folder (default results/<study>)")
    w.add_argument("--resume", action="store_true", help="skip the runs already in the table")
    w.add_argument("--fmu-dir", **_SCENARIO_OPTIONS["fmu-dir"])
    w.set_defaults(func=cmd_sweep)

    pl = sub.add_parser("plot", help="plot variables of a result CSV from any FMI tool",
                        description="Plot variables of a result CSV (this project's, fmpy's, libcosim's, fmusim's) "
                                    "over time, one panel per variable (array elements share one).")
    pl.add_argument("csv", help="the result file (a 'time' column and one column per variable)")
    pl.add_argument("--variables", nargs="+", metavar="NAME",
                    help="the columns to plot; a name without [i] takes all its elements (default: every column)")
    pl.add_argument("-o", "--output", help="the figure to write (default: the CSV's name with the format's suffix)")
    _add_figure_options(pl, dpi=150)
    pl.set_defaults(func=cmd_plot)

    ls = sub.add_parser("list", help="list the shipped scenarios and studies",
                        description="List the shipped scenarios and studies with their descriptions.")
    ls.set_defaults(func=cmd_list)

    p = sub.add_parser("paper", help="run the paper's open loop and Cases 1-4; write the figure set",
                       description="Run the paper's open loop (expanded and King's law) and Cases 1-4; write "
                                   "every figure, comparison.png and paper_summary.json.")
    p.add_argument("--out", default="results/paper", help="output folder (default results/paper)")
    _add_figure_options(p)
    p.add_argument("--fmu-dir", **_SCENARIO_OPTIONS["fmu-dir"])
    p.set_defaults(func=cmd_paper)
    return parser


def _configure_logging() -> None:
    """FMU warnings to stderr, one line each, prefixed like every other message."""
    import logging

    logger = logging.getLogger("rijke_cosim")
    if not logger.handlers:
        handler = logging.StreamHandler()
        handler.setFormatter(logging.Formatter("rijke-cosim: %(levelname)s: %(message)s"))
        logger.addHandler(handler)
        logger.setLevel(logging.WARNING)
        logger.propagate = False


def main(argv: list[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    _configure_logging()
    try:
        return args.func(args)
    except CommandError as exc:
        print(f"rijke-cosim: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except (ValueError, OSError) as exc:
        print(f"rijke-cosim: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as exc:
        detail = f" ({exc}); partial results were written" if str(exc) else ""
        print(f"rijke-cosim: interrupted{detail}", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - one line, never a traceback
        from ..fmi_adapter.binary import BinaryBuildError

        from .build import BuildError
        from .system import RunError

        if isinstance(exc, RunError):
            print(f"rijke-cosim: error: {exc}", file=sys.stderr)
            return EXIT_USAGE
        kind = "build failed" if isinstance(exc, (BuildError, BinaryBuildError)) else "failed"
        print(f"rijke-cosim: {kind}: {exc}", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
