"""Ctrl-C as a flag between communication steps, never an exception inside FMU code.

A KeyboardInterrupt raised while Python runs a slave's code would have to be caught
there; raised between two FMI calls it would leave an FMU half-way through an exchange.
While a run holds :func:`deferred_interrupt`, SIGINT only sets a flag that the master
checks between steps, so an interrupted run stops at a step boundary and writes its
partial results every time.
"""
from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager


class InterruptFlag:
    """``requested`` turns True at SIGINT. A second Ctrl-C does not raise either: an
    exception could still land inside an FMU's code, and the run stops within a step."""

    def __init__(self) -> None:
        self.requested = False


@contextmanager
def deferred_interrupt() -> Iterator[InterruptFlag]:
    """Defer SIGINT to the returned flag for the duration (main thread only; elsewhere,
    e.g. in a Dask worker's thread, signals cannot be handled and the flag stays False)."""
    flag = InterruptFlag()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return
    previous = signal.getsignal(signal.SIGINT)

    def handler(signum, frame):
        flag.requested = True

    # it raises nothing, so the FMUs' slaves need not defer it when it lands in their code
    # (fmi_adapter/guard.py): the run learns of the signal at once, not at a later doStep
    handler.raises_nothing = True  # type: ignore[attr-defined]  # a mark read by fmi_adapter/guard.py
    signal.signal(signal.SIGINT, handler)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)
