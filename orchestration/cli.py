"""The ``rijke-cosim`` command line.

Errors are one line on stderr and a non-zero exit (2 for bad input, 1 for a failed
simulation), never a traceback.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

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


def cmd_open_loop(args) -> int:
    from .open_loop import simulate_open_loop

    files = simulate_open_loop(
        _build_options(args), variant=args.plant_variant, stop_time=args.stop_time,
        step=args.step, out_dir=Path(args.out),
    )
    for f in files:
        print(f"wrote {f}")
    return 0


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rijke-cosim",
        description="FMI co-simulation of a Rijke-tube thermoacoustic plant and a learning-enabled controller.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    b = sub.add_parser("build", help="build the FMUs into fmus/")
    _add_build_options(b)
    b.add_argument("--out", default="fmus", help="folder for the FMUs (default fmus/)")
    b.set_defaults(func=cmd_build)

    o = sub.add_parser("open-loop", help="simulate the plant FMU alone with fmpy; write CSV and PNG")
    _add_build_options(o)
    o.add_argument("--plant-variant", default="expanded", help="expanded | linear_delay | kings_law")
    o.add_argument("--stop-time", type=float, default=50.0, help="horizon (default 50)")
    o.add_argument("--step", type=float, default=0.01, help="communication step (default 0.01)")
    o.add_argument("--out", default="results/open_loop", help="output folder")
    o.set_defaults(func=cmd_open_loop)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    try:
        return args.func(args)
    except CommandError as exc:
        print(f"rijke-cosim: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except (ValueError, OSError) as exc:
        print(f"rijke-cosim: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:  # noqa: BLE001 - one line, never a traceback
        from fmi_adapter.shim import ShimBuildError
        from .build import BuildError

        kind = "build failed" if isinstance(exc, (BuildError, ShimBuildError)) else "failed"
        print(f"rijke-cosim: {kind}: {exc}", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
