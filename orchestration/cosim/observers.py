"""Observers of a co-simulation (see execution.py): they watch, never change.

- :class:`Recorder`: every output to record, at every ``interval``-th communication
  point, into a preallocated float matrix (one FMI read per component and type);
- :class:`DivergenceGuard`: ends the run when the norm of a recorded array exceeds a bound;
- :class:`RowLimit`: ends a run whose rows are not known before it starts (adaptive) at
  the most rows allowed;
- :class:`Progress`: a tqdm bar on stderr for runs longer than a second.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
from tqdm import tqdm

from .errors import StopRun
from .execution import DIVERGED, FAILED
from .fmu import FMUComponent, contiguous_run

RECORDED_TYPES = {"Real": np.float64, "Integer": np.int32, "Boolean": np.bool_}

STREAM_BLOCK = 4096
"""The rows a recorder with a sink holds before it hands them on."""


class RowSink(Protocol):
    """Where a recorder hands its full blocks of rows (results.ResultStream)."""

    def __call__(self, times: np.ndarray, data: np.ndarray) -> None: ...

    def close(self, complete: bool) -> Any:
        """The run's end: an object with the kept ``rows``, the ``figures`` and the ``csv``."""


class Recorder:
    """Records ``columns`` ((name, numpy type) pairs) at the start and every ``interval``
    steps, up to ``capacity`` rows, into a preallocated float matrix. Each reader
    ``(read, first, stop)`` fills the slice [first, stop) of a row with ``read()``.
    ``fields`` orders the result's columns (default: as ``columns``).

    With a ``sink`` the matrix holds a block of ``capacity`` rows only: each full block
    (and the last, at :meth:`flush`) goes to ``sink(times, data)`` (shapes (n,), (n,
    columns), the recorder's column order; reused after the call), so a run of any length
    takes the same memory. Without one, a full matrix doubles (a run whose rows are not
    known before it starts)."""

    def __init__(self, columns: list[tuple[str, type]], readers: list[tuple[Callable, int, int]], capacity: int,
                 interval: int = 1, fields: list[str] | None = None,
                 sink: RowSink | None = None):
        self.interval = interval
        self.fields = fields or [name for name, _ in columns]
        self.types = dict(columns)
        self.columns = {name: i for i, (name, _) in enumerate(columns)}
        self._readers = [(read, slice(first, stop)) for read, first, stop in readers]
        self.times = np.zeros(capacity)
        self.data = np.zeros((capacity, len(columns)))
        self.n_rows = 0
        self.row = self.data[0]  # the last row recorded (a view of data)
        self.sink = sink
        self._flushed_rows, self._flushed_time = 0, math.nan

    @classmethod
    def of_components(cls, components: dict[str, FMUComponent], recorded: list[tuple[str, str, str]],
                      capacity: int, interval: int = 1) -> Recorder:
        """A recorder of FMU outputs, ``recorded`` as (column, component, variable).

        Two reads per component at most: its Real outputs come from output_values(),
        which the master's connections share, and its Integers and Booleans from one
        channel (Integers first, as the channel holds them)."""
        columns: list[tuple[str, type]] = []
        readers: list[Any] = []
        for comp in components.values():
            mine = {kind: [(q, v) for q, c, v in recorded if c == comp.name and comp.variables[v].type == kind]
                    for kind in RECORDED_TYPES}
            for group in (mine["Real"], mine["Integer"] + mine["Boolean"]):
                if group:
                    readers.append((comp.reader([v for _, v in group]), len(columns), len(columns) + len(group)))
                    columns += [(q, RECORDED_TYPES[comp.variables[v].type]) for q, v in group]
        return cls(columns, readers, capacity, interval, fields=[q for q, _, _ in recorded])


    def start(self, t: float) -> None:
        self.observe(0, t)

    def observe(self, steps: int, t: float) -> None:
        n = self.n_rows
        if n == len(self.times):
            if self.sink is not None:
                self.flush()
                n = 0
            else:
                self.times = np.resize(self.times, 2 * n + 1)
                self.data = np.resize(self.data, (2 * n + 1, self.data.shape[1]))
        self.times[n] = t
        row = self.row = self.data[n]
        for read, columns in self._readers:
            row[columns] = read()
        self.n_rows = n + 1

    def flush(self) -> None:
        """Hand the rows held to the sink (a recorder without one keeps them)."""
        n = self.n_rows
        if self.sink is None or n == 0:
            return
        self.sink(self.times[:n], self.data[:n])
        self._flushed_rows += n
        self._flushed_time = float(self.times[n - 1])
        self.n_rows = 0

    def finish(self, complete: bool) -> tuple[np.ndarray, dict | None, object]:
        """(rows, figures, csv) of the run: the rows held and no more (no sink), or what the
        sink's ``close(complete)`` returns (its kept rows, figures of merit and file)."""
        if self.sink is None:
            return self.rows(), None, None
        self.flush()
        done = self.sink.close(complete)
        return done.rows, done.figures, done.csv

    @property
    def rows_recorded(self) -> int:
        return self._flushed_rows + self.n_rows

    @property
    def last_time(self) -> float:
        if self.n_rows == 0 and self._flushed_rows:
            return self._flushed_time
        return float(self.times[max(self.n_rows - 1, 0)])

    def rows(self) -> np.ndarray:
        """The rows held as a structured array: "time" and one field per column."""
        rows = np.zeros(self.n_rows, dtype=[("time", np.float64)] + [(q, self.types[q]) for q in self.fields])
        rows["time"] = self.times[:self.n_rows]
        for q, i in self.columns.items():
            rows[q] = self.data[:self.n_rows, i]
        return rows


class DivergenceGuard:
    """Ends the run (status ``diverged``) when the Euclidean norm of the recorded columns
    ``columns`` (e.g. a state vector's elements) exceeds ``bound`` or is not a number."""

    def __init__(self, recorder: Recorder, columns: list[str], bound: float, label: str):
        self.recorder, self.bound, self.label = recorder, bound, label
        self.interval = recorder.interval
        indices = [recorder.columns[c] for c in columns]
        # a slice of the row where the columns lie together (a view), else an index array
        run = contiguous_run(indices)
        self._where = run if run is not None else np.array(indices, dtype=int)

    def start(self, t: float) -> None:
        pass

    def observe(self, steps: int, t: float) -> None:
        values = self.recorder.row[self._where]
        norm = math.sqrt(values.dot(values))  # not np.linalg.norm: a few values, every step
        if not norm <= self.bound:
            raise StopRun(DIVERGED, f"diverged: ||{self.label}|| = {norm:.3g} exceeds max_state_norm = "
                                      f"{self.bound:g} at t = {self.recorder.last_time:g}")


class RowLimit:
    """Ends the run (status ``failed``) when ``recorder`` holds ``max_rows`` rows and more
    are to come: the size guard of a run whose rows are not known before it starts."""

    interval = 1

    def __init__(self, recorder: Recorder, max_rows: int):
        self.recorder, self.max_rows = recorder, max_rows

    def start(self, t: float) -> None:
        pass

    def observe(self, steps: int, t: float) -> None:
        if self.recorder.rows_recorded >= self.max_rows:
            raise StopRun(FAILED, f"stopped at t = {t:g} with {self.max_rows:,} rows recorded, the most allowed: "
                                  "raise the tolerance or allow more rows (--max-rows)")


class Progress:
    """A progress bar (tqdm) that appears after a second, updated every ``interval`` steps
    of ``n_steps``, or by time over ``span`` (start, stop) when the steps are not known
    before the run; when not ``enabled``, no bar at all: a tqdm, even a disabled one, makes
    a multiprocessing lock (a POSIX semaphore) that a sweep worker killed at the sweep's
    end would leave behind, warned about at exit."""

    def __init__(self, n_steps: int, label: str, enabled: bool, interval: int = 100,
                 span: tuple[float, float] | None = None):
        self.interval = max(1, min(interval, n_steps))
        self.span = span
        total, unit = (n_steps, "step") if span is None else (span[1] - span[0], "time")
        self._bar = tqdm(total=total, desc=label, unit=unit, delay=1.0, leave=False) if enabled else None

    def start(self, t: float) -> None:
        pass

    def observe(self, steps: int, t: float) -> None:
        if self._bar is None:
            return
        if self.span is None:
            self._bar.update(self.interval)
        else:
            self._bar.update(t - self.span[0] - self._bar.n)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
