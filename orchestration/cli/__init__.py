"""The ``rijke-cosim`` command line: one module per command, each registering its own
options next to its handler (common.py holds what several share).

This module imports little, so that the process is ready for Ctrl-C at once; the modules
a command needs (its ``REQUIRES``) are imported while SIGINT is only a flag, honoured
right after: a KeyboardInterrupt raised inside a library's import could leave it half
imported, or be swallowed by it.

Errors are one line on stderr and a non-zero exit, never a traceback: a
:class:`CosimError`'s own exit code and label (2 for bad input, 1 for a failure while
working), 2 for any other bad value or file, 130 for Ctrl-C, 1 for anything else.
"""
from __future__ import annotations

import argparse
import gc
import importlib
import logging
import os
import sys
from typing import TYPE_CHECKING, NoReturn

from ..cosim.errors import EXIT_FAILED, EXIT_USAGE, CosimError
from ..cosim.interrupts import deferred_interrupt

if TYPE_CHECKING:
    from ..figure_workers import FigureWorkers

COMMANDS = ("build", "run", "max_step", "stability", "export_ssp", "export_fmu", "sweep", "plot", "listing",
            "paper")
"""The commands' modules, in the order ``--help`` lists them; imported when the parser is
made (so with Ctrl-C deferred, as the modules a command requires)."""


class _Parser(argparse.ArgumentParser):
    """argparse, with a mistake on the command line said in one line (argparse prints its
    usage first, a dozen lines) that points to --help; exit 2 as argparse's. Its commands'
    parsers are of this class too (add_subparsers makes them of the parent's)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"rijke-cosim: error: {message} (see {self.prog} --help)\n")


def make_parser() -> argparse.ArgumentParser:
    from ... import __version__

    parser = _Parser(
        prog="rijke-cosim",
        description="FMI co-simulation of a Rijke-tube thermoacoustic plant and a learning-enabled controller.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        importlib.import_module(f".{command}", __package__).register(commands)
    return parser


NOTES = ("rijke_cosim.sweep",)
"""Loggers whose INFO messages the user sees (as notes, without a level); FMUs log much
at INFO, so elsewhere only warnings and errors are shown."""


class _Format(logging.Formatter):
    """'rijke-cosim: WARNING: ...' for warnings and errors, 'rijke-cosim: ...' for notes."""

    def format(self, record: logging.LogRecord) -> str:
        level = f"{record.levelname}: " if record.levelno >= logging.WARNING else ""
        return f"rijke-cosim: {level}{record.getMessage()}"


def _configure_logging() -> None:
    """Messages to stderr, one line each, prefixed like every other message."""
    logger = logging.getLogger("rijke_cosim")
    if not logger.handlers:
        handler = logging.StreamHandler()
        handler.setFormatter(_Format())
        logger.addHandler(handler)
        logger.setLevel(logging.WARNING)
        logger.propagate = False
        for name in NOTES:
            logging.getLogger(name).setLevel(logging.INFO)


def _prepare(argv: list[str] | None, ends_process: bool) -> argparse.Namespace:
    """The parsed command line, with the modules its command requires imported. A
    command that draws runs' figures (``draws``: the module that draws them) gets
    ``args.figure_workers`` in a process that ends with it, started before the imports
    (figure_workers.py); a process that goes on (tests, scripts calling :func:`main`)
    imports matplotlib once and draws in itself."""
    with deferred_interrupt() as interrupt:
        args = make_parser().parse_args(argv)
        _configure_logging()
        draws = getattr(args, "draws", None)
        args.figure_workers = _figure_workers() if ends_process and draws else None
        for module in (*args.requires, *([draws] if draws and args.figure_workers is None else [])):
            importlib.import_module(module, __package__)
    if interrupt.requested:
        raise KeyboardInterrupt
    return args


def _figure_workers() -> FigureWorkers | None:
    """Figure workers, or None (the figures drawn in this process) if none would start."""
    from ..figure_workers import FigureWorkerError, FigureWorkers  # here: this module imports little

    try:
        return FigureWorkers()
    except FigureWorkerError as exc:
        logging.getLogger("rijke_cosim").warning(f"{exc}; the figures are drawn in this process")
        return None


def main(argv: list[str] | None = None, *, ends_process: bool = False) -> int:
    """Run one command line (``argv``: what follows the program's name; default
    ``sys.argv[1:]``) and return its exit status. ``ends_process``: the process ends
    when this returns (:func:`program`), so what the imports made is frozen out of the
    garbage collector's sight (see :func:`program`)."""
    try:
        args = _prepare(argv, ends_process)
        if ends_process:
            gc.freeze()
        return args.func(args)
    except CosimError as exc:
        print(f"rijke-cosim: {exc.label}: {exc}", file=sys.stderr)
        return exc.exit_code
    except (ValueError, OSError) as exc:
        print(f"rijke-cosim: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as exc:  # a command says what it kept and where (run, sweep)
        print(f"rijke-cosim: interrupted{f': {exc}' if str(exc) else ''}", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - one line, never a traceback
        print(f"rijke-cosim: failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    finally:
        if ends_process:
            gc.freeze()


def program() -> NoReturn:
    """The ``rijke-cosim`` program (its console script): :func:`main` in a
    process that ends with it.

    The objects that numpy, scipy, matplotlib, pydantic and fmpy make when imported
    (tens of thousands) live until the process ends, yet every full collection walks
    them again, and so does the one at exit, which made a short run's collections and
    end a visible part of its time. Frozen (gc.freeze) after the imports and again at
    the end, the collections walk only what the command made since. What is frozen is
    never collected: harmless in a
    process about to end, which is why :func:`main` (called by tests and scripts that
    go on) does it only when told."""
    # Before numpy is imported: the co-simulation's matrices are a few rows wide, so
    # OpenBLAS's threads never speed a run up, yet they spin on the core where the figure
    # worker imports matplotlib beside the run, and slow both (benchmarks/end_to_end.py).
    # A user's own setting stays.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    sys.exit(main(ends_process=True))


if __name__ == "__main__":
    program()
