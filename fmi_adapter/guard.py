"""Nothing escapes a slave: the failures it reports, Ctrl-C deferred out of its code,
and the decorator that guards every FMI entry point.

pythonfmu and pythonfmu3 turn a Python exception into fmi2Fatal / fmi3Fatal and leave
the host process unsafe, and they can report nothing between Discard and Fatal. A
guarded entry point therefore catches everything (KeyboardInterrupt included), logs it
through the FMI logger and writes the status into the block shared with the FMU's
binary (port_block.py), which returns fmi2Error / fmi3Error where the slave says so.
"""
from __future__ import annotations

import functools
import os
import re
import signal
import threading
import traceback
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

OK, DISCARD, ERROR = 0, 2, 3
"""fmi2Status and fmi3Status values (the two versions number them alike)."""


class SlaveError(Exception):
    """A refusal the slave reports as fmi2Error with this message (bad parameter or input)."""


class _DeferredInterrupt:
    """Ctrl-C while Python runs slave code, deferred to the end of the FMI call.

    A KeyboardInterrupt can be raised at the first instruction of any Python frame,
    before a ``try`` could catch it, and pythonfmu frees the slave when one escapes.
    So in a Python host the slave wraps the host's SIGINT handler (main thread only):
    a signal that arrives while a frame of slave code (any file under an FMU's
    resources folder) is running only sets ``pending``; doStep then refuses the step
    as interrupted and rolls it back. Elsewhere the host's handler runs as before.
    A handler marked ``raises_nothing`` (one that only records the signal, as this
    project's master does) is left as it is."""

    def __init__(self) -> None:
        self.pending = False
        self.roots: set[str] = set()

    def install(self, resources: str) -> None:
        self.roots.update({str(Path(resources)) + os.sep, str(Path(resources).resolve()) + os.sep})
        if threading.current_thread() is not threading.main_thread():
            return
        current = signal.getsignal(signal.SIGINT)
        marks = ("defers_slave_code", "raises_nothing")
        if not callable(current) or any(getattr(current, mark, False) for mark in marks):
            return  # ignored, a C-level default, or one that only records it: nothing raised in Python

        def handler(signum, frame, previous=current):
            if self._in_slave_code(frame):
                self.pending = True
            else:
                previous(signum, frame)

        handler.defers_slave_code = True  # type: ignore[attr-defined]  # a mark: this handler is ours
        try:
            signal.signal(signal.SIGINT, handler)
        except ValueError:  # not the interpreter's main thread after all (a C host's thread that
            pass  # imported threading first passes the check above): signals are not ours to handle

    def _in_slave_code(self, frame) -> bool:
        while frame is not None:
            if frame.f_code.co_filename.startswith(tuple(self.roots)):
                return True
            frame = frame.f_back
        return False

    def take(self) -> bool:
        pending, self.pending = self.pending, False
        return pending


DEFERRED_INTERRUPT = _DeferredInterrupt()

# A model that diverges overflows in numpy, which warns on stderr; the step is refused by
# the output check and reported through the FMI logger instead. np.errstate around every
# step would add a context manager to every step, so numpy's RuntimeWarnings are
# silenced once, for the model code shipped beside this module only.
_MODEL_CODE = re.escape(__name__.rsplit(".", 2)[0]) + r"\.(plant|controller|fmi_adapter)(\.|$)"
warnings.filterwarnings("ignore", category=RuntimeWarning, module=_MODEL_CODE)


def guarded(call: str, on_failure: Callable[..., Any] = lambda self, *args: None):
    """Run an FMI entry point so that nothing escapes it: a failure (any BaseException,
    KeyboardInterrupt too) is logged and reported, and ``on_failure(self, *args)`` is
    returned (values of the right count and type for the library's binary)."""
    def wrap(method):
        @functools.wraps(method)
        def guarded(self, *args):
            try:
                return method(self, *args)
            except BaseException as exc:  # noqa: BLE001 - nothing may escape a slave
                self._fail(call, exc)
                return on_failure(self, *args)
        return guarded
    return wrap


def default_values(value: Any) -> Callable[..., list]:
    return lambda self, vrs, *rest: [value] * len(vrs)


def library_entry(library: type, method: str, call: str, on_failure: Callable[..., Any] = lambda self, *args: None,
                  refresh: bool = False) -> Callable:
    """The library's own get/set entry point ``method`` (of its slave class ``library``),
    guarded as :func:`guarded` does; with ``refresh`` the model's outputs are brought up
    to date first, as they are in initialisation mode (variables.py)."""
    inherited = getattr(library, method)

    @guarded(call, on_failure)
    def entry(self, vrs, *rest):
        if refresh:
            self._refresh_initial_outputs(vrs)
        return inherited(self, vrs, *rest)

    entry.__name__ = entry.__qualname__ = method
    return entry


def failure_message(where: str, exc: BaseException) -> str:
    """The logged text of a refused call: the reason of a refusal (SlaveError,
    ValueError), an interrupt, or an internal error with its traceback."""
    if isinstance(exc, (SlaveError, ValueError)):
        return f"{where}: {exc}"
    if isinstance(exc, (KeyboardInterrupt, SystemExit)):
        return f"{where}: interrupted ({type(exc).__name__}); the call was refused and changed nothing"
    return f"{where}: internal error {exc!r}\n{traceback.format_exc()}"  # a bug: keep the traceback
