"""Result files: a run's rows as CSV (``fmpy.util.write_csv``), its JSON summary
(rijke/summary.py) and its figures (rijke/plots.py). Every file is written to a
temporary name and renamed into place, so a reader never sees half a file; a run that
stopped early is written all the same, marked incomplete. Also the lock that keeps two
runs out of one folder, and a reader of any FMI tool's result CSV.
"""
from __future__ import annotations

import csv
import fcntl
import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
from fmpy.util import write_csv

from .cosim.errors import CosimError
from .cosim.result import RunResult
from .rijke.summary import summarize

def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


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


def atomic_write(path: Path, write: Callable[[Path], None]) -> Path:
    """Call ``write`` on a temporary file beside ``path``, then rename it into place: the
    file is whole or absent, never half-written, and gets the mode the user's umask
    gives a new file (0644 under 022; mkstemp's own is 0600)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_result_csv(path: Path) -> np.ndarray:
    """A result CSV of any FMI tool (FMI cross-check format: a quoted header, a time column,
    one number per cell) as a structured float array. Unlike fmpy's read_csv it also takes
    the True/False that fmpy's own writer puts for Booleans. ValueError names the line."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        names = next(reader, None)
        if not names or names[0] != "time":
            raise ValueError("the first column must be time")
        rows = []
        for number, row in enumerate(reader, start=2):
            if len(row) != len(names):
                raise ValueError(f"line {number} has {len(row)} values for {len(names)} columns")
            try:
                rows.append(tuple(_BOOLEAN_TEXT[cell] if cell in _BOOLEAN_TEXT else float(cell) for cell in row))
            except ValueError:
                raise ValueError(f"line {number}: a value is not a number") from None
    if not rows:
        raise ValueError("no rows after the header")
    return np.array(rows, dtype=[(name, np.float64) for name in names])


_BOOLEAN_TEXT = {"True": 1.0, "False": 0.0, "true": 1.0, "false": 0.0}


def numeric(rows: np.ndarray) -> np.ndarray:
    """``rows`` with Boolean fields as 0/1: fmpy's write_csv writes True/False, which its
    own read_csv (and most CSV readers of simulation results) cannot read back."""
    dtype = [(name, np.int8 if rows.dtype[name] == np.bool_ else rows.dtype[name]) for name in rows.dtype.names]
    return rows.astype(dtype)


def write_results(result: RunResult, out_dir: Path, plots: bool = True, fmt: str = "png", dpi: int = 120) -> list[Path]:
    """Write <name>.csv, <name>.json and (optionally) the figures (``fmt``: png, pdf,
    svg; ``dpi`` for png); return the paths."""
    out_dir = Path(out_dir)
    if Path(result.name).name != result.name or result.name in ("", ".", ".."):
        raise ValueError(f"run name {result.name!r} is not a plain file name; it would write outside {out_dir}")
    summary = summarize(result)
    files = [
        atomic_write(out_dir / f"{result.name}.csv", lambda p: write_csv(str(p), numeric(result.rows))),
        atomic_write(out_dir / f"{result.name}.json",
                lambda p: p.write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")),
    ]
    if plots and len(result.rows) > 1:
        from .rijke.plots import plot_run  # matplotlib (0.8 s to import) only when figures are drawn

        files += plot_run(result, out_dir, atomic_write, fmt, dpi)
    return files
