"""Results: a structured array (fmpy's result format, columns ``component.variable``),
its CSV (``fmpy.util.write_csv``), a JSON summary, and PNG figures. Every file is
written to a temporary name and renamed into place, so a reader never sees half a file;
a run that stopped early is written all the same, marked incomplete.
"""
from __future__ import annotations

import csv
import fcntl
import json
import os
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
from fmpy.util import write_csv

from ..controller.performance import controller_figures, modal_figures
from ..fmi_adapter.names import expand

COMPLETE, FAILED, DIVERGED, INTERRUPTED = "complete", "failed", "diverged", "interrupted"


@dataclass
class RunResult:
    """One run: its samples, its status, and what the summary needs to know.

    Attributes:
        name: the run's name (file stem)
        scenario: the scenario's name
        rows: structured array with a 'time' field and one field per recorded variable
        status: "complete", "failed", "diverged" or "interrupted"
        error: why it stopped early ("" when complete)
        wall_time: seconds spent stepping
        steps: communication steps taken
        settings: step, algorithm, plant variant... (copied into the summary)
        roles: role -> component name ("plant", "controller")
    """

    name: str
    scenario: str
    rows: np.ndarray
    status: str = COMPLETE
    error: str = ""
    wall_time: float = 0.0
    steps: int = 0
    settings: dict[str, Any] = field(default_factory=dict)
    roles: dict[str, str] = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        return self.status == COMPLETE

    def columns(self, prefix: str) -> list[str]:
        """The fields ``prefix[1]``, ``prefix[2]``, ... (an array), in index order."""
        return [n for n in expand(prefix, self.rows.dtype.names) if n != prefix]

    def matrix(self, prefix: str) -> np.ndarray:
        """The array variable ``prefix`` as shape (rows, elements)."""
        cols = self.columns(prefix)
        return np.column_stack([self.rows[c] for c in cols]) if cols else np.empty((len(self.rows), 0))

    def state_norm(self) -> np.ndarray | None:
        """||eta|| of the plant role over time, if recorded."""
        plant = self.roles.get("plant")
        if plant is None or not self.columns(f"{plant}.eta"):
            return None
        return np.linalg.norm(self.matrix(f"{plant}.eta"), axis=1)


def summarize(result: RunResult) -> dict[str, Any]:
    """The JSON summary: status, timing, and the closed loop's figures of merit (the
    plant role's ||eta|| settling, the controller role's peak |actuator|, final gains and
    d_hat, the stability condition; controller/performance.py computes them)."""
    rows = result.rows
    summary: dict[str, Any] = {
        "name": result.name,
        "scenario": result.scenario,
        "status": result.status,
        "complete": result.complete,
        "error": result.error or None,
        **result.settings,
        "time_reached": float(rows["time"][-1]) if len(rows) else None,
        "steps": result.steps,
        "wall_time_s": result.wall_time,
        "steps_per_second": result.steps / result.wall_time if result.wall_time > 0 else None,
    }
    plant, controller = result.roles.get("plant"), result.roles.get("controller")
    if plant is not None and len(rows) and result.columns(f"{plant}.eta"):
        summary.update(modal_figures(rows["time"], result.matrix(f"{plant}.eta"), result.complete))
    if controller is not None and len(rows):
        final = {n: float(rows[f"{controller}.{n}"][-1]) for n in ("k1", "k2", "cost")
                 if f"{controller}.{n}" in rows.dtype.names}
        stability = f"{controller}.stability_condition_met"
        summary.update(controller_figures(result.matrix(f"{controller}.actuator"), final,
                                          result.matrix(f"{controller}.d_hat"),
                                          bool(rows[stability][0]) if stability in rows.dtype.names else None))
    return summary


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextmanager
def output_lock(out_dir: Path) -> Iterator[None]:
    """Hold ``out_dir`` for one run: a second run that targets it meanwhile is refused
    (an advisory lock on ``out_dir/.rijke-cosim.lock``, released when the run ends)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / ".rijke-cosim.lock", "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OutputBusy(f"{out_dir} is in use by another rijke-cosim run; wait for it or choose another "
                             "--out") from None
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


class OutputBusy(RuntimeError):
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
    from .plots import plot_run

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
        files += plot_run(result, out_dir, atomic_write, fmt, dpi)
    return files
