"""Result files: a run's rows as CSV (fmpy's result format), its JSON summary
(rijke/summary.py) and its figures (rijke/plots.py). Every file is written to a
temporary name and renamed into place, so a reader never sees half a file; a run that
stopped early is written all the same, marked incomplete. A run with an output folder
streams its rows (:class:`ResultStream`): the CSV is written as they are recorded, the
summary's figures are computed on the way, and only the rows the figures need are kept,
so a run of any length takes the same memory. Also the lock that keeps two runs out of
one folder, and a reader of any FMI tool's result CSV.
"""
from __future__ import annotations

import csv
import fcntl
import json
import math
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .cosim.errors import CosimError
from .cosim.observers import Recorder
from .cosim.result import RunResult
from .csv_rows import RowWriter, write_table
from .figure_workers import FigureWorkers
from .files import atomic_write, new_file_mode
from .rijke.summary import RunFigures, summarize

LOCK_NAME = ".rijke-cosim.lock"


@contextmanager
def output_lock(out_dir: Path) -> Iterator[None]:
    """Hold ``out_dir`` for one run: a second run that targets it meanwhile is refused
    (an advisory lock on ``out_dir/.rijke-cosim.lock``). When the run ends the lock file
    goes, and so do ``out_dir`` and the folders above it that this created, if nothing was
    written there (a refused command leaves nothing behind)."""
    out_dir = Path(out_dir)
    created = [folder for folder in (out_dir, *out_dir.parents) if not folder.exists()]  # innermost first
    out_dir.mkdir(parents=True, exist_ok=True)
    lock = out_dir / LOCK_NAME
    try:
        handle = _take(lock, out_dir)
        try:
            yield
        finally:
            lock.unlink(missing_ok=True)  # while still held: a run that opened it before cannot win it
            fcntl.flock(handle, fcntl.LOCK_UN)
            handle.close()
    finally:
        for folder in created:
            try:
                folder.rmdir()  # only if empty
            except OSError:
                break


def _take(lock: Path, out_dir: Path):
    """The open ``lock`` file, locked; OutputBusy if another run holds it. A run that
    ends removes the file while it holds it: a lock won on such a removed file is let go
    and the path opened again (a few times, then it counts as busy)."""
    for _ in range(5):
        handle = open(lock, "a")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            break
        try:
            if os.stat(lock).st_ino == os.fstat(handle.fileno()).st_ino:
                return handle
        except FileNotFoundError:
            pass
        handle.close()  # the file it locked was removed meanwhile: try the path again
    raise OutputBusy(f"{out_dir} is in use by another rijke-cosim run; wait for it or choose another --out")


class OutputBusy(CosimError, RuntimeError):
    """Another run writes to the same output folder."""


def read_result_csv(path: Path) -> np.ndarray:
    """A result CSV of any FMI tool (FMI cross-check format: a quoted header, a time column,
    one number per cell) as a structured float array. Unlike fmpy's read_csv it also takes
    the True/False that fmpy's own writer puts for Booleans, and the FMI 3.0 arrays it
    writes in one cell, values apart by spaces (a column ``x`` of n values becomes
    ``x[1]`` ... ``x[n]``, as the master names elements). ValueError names the line."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        names = next(reader, None)
        if not names or names[0] != "time":
            raise ValueError("the first column must be time")
        rows, widths = [], None
        for number, row in enumerate(reader, start=2):
            if len(row) != len(names):
                raise ValueError(f"line {number} has {len(row)} values for {len(names)} columns")
            cells = [cell.split() for cell in row]
            if widths is None:
                widths = [len(cell) for cell in cells]
            elif [len(cell) for cell in cells] != widths:
                raise ValueError(f"line {number}: an array has another number of values than on line 2")
            try:
                rows.append(tuple(_BOOLEAN_TEXT[v] if v in _BOOLEAN_TEXT else float(v) for cell in cells for v in cell))
            except ValueError:
                raise ValueError(f"line {number}: a value is not a number") from None
    if not rows or widths is None:
        raise ValueError("no rows after the header")
    columns = [name if width == 1 else f"{name}[{i}]" for name, width in zip(names, widths, strict=True)
               for i in range(1, width + 1)]
    return np.array(rows, dtype=[(name, np.float64) for name in columns])


_BOOLEAN_TEXT = {"True": 1.0, "False": 0.0, "true": 1.0, "false": 0.0}


def numeric(rows: np.ndarray) -> np.ndarray:
    """``rows`` with Boolean fields as 0/1: fmpy's write_csv writes True/False, which its
    own read_csv (and most CSV readers of simulation results) cannot read back."""
    dtype = [(name, np.int8 if rows.dtype[name] == np.bool_ else rows.dtype[name]) for name in rows.dtype.names or ()]
    return rows.astype(dtype)


KEEP_ALL_ROWS = 50_000
"""A streamed run keeps every row for its figures up to this many rows (a few MB at a
few tens of columns); a longer one keeps those of :data:`FIGURE_BUCKETS` time buckets'
envelopes."""
FIGURE_BUCKETS = 2000
"""Buckets of a long run's figures: in each, the rows where a column or ||eta|| is
smallest or largest, and its first and last (some 1000 pixels wide: no visible change)."""


def check_run_name(name: str, out_dir: Path) -> None:
    if Path(name).name != name or name in ("", ".", ".."):
        raise ValueError(f"run name {name!r} is not a plain file name; it would write outside {out_dir}")


class ResultStream:
    """A recorder's sink (cosim/observers.py) that writes the run's CSV as the rows come
    (a temporary file beside ``path``, renamed into place by :meth:`close`, whatever the
    run's end), feeds the summary's figures of merit, and keeps the rows its figures need.

    Args:
        path: the CSV to write.
        recorder: the run's recorder (its columns; made with a block of rows and no sink).
        capacity: the rows the run will record at most (to size the figures' buckets).
        roles: the scenario's roles (for the figures of merit and ||eta||'s envelope).
    """

    def __init__(self, path: Path, recorder: Recorder, capacity: int, roles: dict[str, str]):
        self.path = Path(path)
        self.fields = list(recorder.fields)
        self.types = [recorder.types[q] for q in self.fields]
        self._order = np.array([recorder.columns[q] for q in self.fields], dtype=int)
        self._integral = [j for j, kind in enumerate(self.types) if kind != np.float64]
        self.figures = RunFigures(roles, self.fields)
        self._bucket = 1 if capacity <= KEEP_ALL_ROWS else math.ceil(capacity / FIGURE_BUCKETS)
        self._kept: list[tuple[np.ndarray, np.ndarray]] = []
        self.rows = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, self._tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", dir=self.path.parent)
        self._writer = RowWriter(fd, ["time", *self.fields], self._integral)
        recorder.sink = self

    def __call__(self, times: np.ndarray, data: np.ndarray) -> None:
        block = data[:, self._order]  # the result's column order (a copy: the recorder reuses data)
        self._writer.write(times, block)
        self._keep(times.copy(), block)
        self.figures.update(times, block)
        self.rows += len(times)

    def _keep(self, times: np.ndarray, block: np.ndarray) -> None:
        if self._bucket == 1:
            self._kept.append((times, block))
            return
        eta = self.figures.eta
        norm = np.linalg.norm(block[:, eta], axis=1)[:, None] if eta else np.empty((len(times), 0))
        values = np.hstack([block, norm])
        buckets = (self.rows + np.arange(len(times))) // self._bucket
        edges = np.flatnonzero(np.diff(buckets)) + 1
        chosen = []
        for a, b in zip(np.r_[0, edges], np.r_[edges, len(times)], strict=True):
            segment = values[a:b]
            chosen += [a, b - 1, *(a + np.nanargmin(segment, axis=0)), *(a + np.nanargmax(segment, axis=0))] \
                if np.isfinite(segment).any(axis=0).all() else list(range(a, b))
        rows = np.unique(chosen)
        self._kept.append((times[rows], block[rows]))

    def close(self, complete: bool) -> RunResult:
        """Finish the CSV (whole, up to the last row recorded) and move it into place;
        returns a RunResult stub with the kept rows, the figures and the CSV's path."""
        self._writer.close()
        os.chmod(self._tmp, new_file_mode())
        os.replace(self._tmp, self.path)
        times = np.concatenate([t for t, _ in self._kept]) if self._kept else np.zeros(0)
        block = np.vstack([b for _, b in self._kept]) if self._kept else np.zeros((0, len(self.fields)))
        rows = np.zeros(len(times), dtype=[("time", np.float64)] + list(zip(self.fields, self.types, strict=True)))
        rows["time"] = times
        for j, name in enumerate(self.fields):
            rows[name] = block[:, j]
        return RunResult("", "", rows, figures=self.figures.figures(complete) if self._bucket > 1 else None,
                         csv=self.path)


def write_results(result: RunResult, out_dir: Path, plots: bool = True, fmt: str = "png", dpi: int = 120,
                  workers: FigureWorkers | None = None) -> list[Path]:
    """Write <name>.csv (unless the run streamed it there), <name>.json and (optionally)
    the figures (``fmt``: png, pdf, svg; ``dpi`` for png), drawn by ``workers`` if given,
    else in this process; return the paths."""
    out_dir = Path(out_dir)
    check_run_name(result.name, out_dir)
    summary = result.summary if result.summary is not None else summarize(result)
    csv_path = out_dir / f"{result.name}.csv"
    files = [
        csv_path if result.csv == csv_path else
        atomic_write(csv_path, lambda p: write_table(p, result.rows)),
        atomic_write(out_dir / f"{result.name}.json",
                lambda p: p.write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")),
    ]
    if plots and len(result.rows) > 1:
        if workers is not None:
            return files + workers.plot_run(result, out_dir, fmt, dpi)
        from .rijke.plots import plot_run  # matplotlib (slow to import) only when figures are drawn

        files += plot_run(result, out_dir, atomic_write, fmt, dpi)
    return files
