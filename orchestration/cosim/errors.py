"""The errors of a co-simulation, under one base class that says how a command ends.

Every error this project reports to a user derives from :class:`CosimError`: its message
names the item at fault and what is allowed, ``exit_code`` is the command line's exit
status (2: bad input, found before or while starting a run; 1: a failure while working)
and ``label`` the word the command line puts before the message.
"""
from __future__ import annotations

EXIT_FAILED, EXIT_USAGE = 1, 2


class CosimError(Exception):
    """Base class: a user-facing error, printed as one line by the command line."""

    exit_code = EXIT_USAGE
    label = "error"


class ComponentError(CosimError, RuntimeError):
    """An FMU could not be loaded, or an FMI call failed; the message says why."""

    exit_code = EXIT_FAILED
    label = "failed"


class StructureError(CosimError, ValueError):
    """A system the master cannot run: a bad connection, an input driven twice, an
    algebraic loop, a stepping order that does not name every component once."""


class RunError(CosimError, RuntimeError):
    """A run could not start (bad variable, unconnected input, FMU that will not load)."""


class StopRun(Exception):
    """An observer ends the run at a communication point: ``status`` and the reason.
    Not an error of the user's: the run ends with that status and keeps its results."""

    def __init__(self, status: str, message: str):
        super().__init__(message)
        self.status = status
