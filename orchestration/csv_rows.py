"""A run's rows as CSV text in fmpy's result format (what ``fmpy.util.write_csv`` writes:
each float as Python's repr, the shortest text that reads back to the same double;
Integers and Booleans as integers), block by block as the run records them.

Formatting a double as its shortest repr costs as much as a good part of a macro step
for a row of case1's width, so a long run has it done by a writer process beside it
(:class:`RowWriterProcess`, on another core), fed the raw doubles through a pipe; a short
one writes in its own process (:class:`RowWriter`). Both append to a file whose header
the caller wrote.
"""
from __future__ import annotations

import signal
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np

_COUNT = struct.Struct("<q")


def format_rows(times: np.ndarray, block: np.ndarray, integral: list[int]) -> str:
    """The CSV lines of ``block`` (shape (rows, columns)) at ``times``; the columns in
    ``integral`` are written as integers."""
    columns = [times.tolist(), *(block[:, j].tolist() for j in range(block.shape[1]))]
    for j in integral:
        columns[j + 1] = block[:, j].astype(np.int64).tolist()
    return "".join(",".join(map(repr, row)) + "\n" for row in zip(*columns, strict=True))


class RowWriter:
    """Appends formatted rows to ``path`` in this process."""

    def __init__(self, path: Path | str, integral: list[int]):
        self._file = open(path, "a")
        self._integral = integral

    def write(self, times: np.ndarray, block: np.ndarray) -> None:
        self._file.write(format_rows(times, block, self._integral))

    def close(self) -> None:
        self._file.close()


class RowWriterProcess:
    """Appends formatted rows to ``path`` from a writer process (this module run as a
    script), fed each block's doubles through its stdin. It runs in its own session, so
    the Ctrl-C that stops a run does not stop it before it has written every row."""

    def __init__(self, path: Path | str, n_columns: int, integral: list[int]):
        self._process = subprocess.Popen(
            [sys.executable, __file__, str(path), str(n_columns), *map(str, integral)],
            stdin=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)

    def write(self, times: np.ndarray, block: np.ndarray) -> None:
        data = np.ascontiguousarray(block, dtype=np.float64)
        assert self._process.stdin is not None  # opened with a pipe
        self._process.stdin.write(_COUNT.pack(len(times)) + np.ascontiguousarray(times).tobytes() + data.tobytes())

    def close(self) -> None:
        """Wait until every row is written; OSError if the writer failed."""
        assert self._process.stdin is not None and self._process.stderr is not None  # opened with pipes
        self._process.stdin.close()
        error = self._process.stderr.read().decode(errors="replace").strip()
        if self._process.wait() != 0:
            raise OSError(f"the CSV writer process failed: {error.splitlines()[-1] if error else 'no message'}")


def _serve(path: str, n_columns: int, integral: list[int]) -> None:
    """The writer process: blocks from stdin (a row count, then the times and the rows
    as doubles), appended to ``path`` as CSV lines until stdin ends."""
    source = sys.stdin.buffer
    with open(path, "a", buffering=1 << 20) as out:
        while header := source.read(_COUNT.size):
            (n,) = _COUNT.unpack(header)
            raw = np.frombuffer(source.read(n * 8 * (1 + n_columns)), dtype=np.float64)
            out.write(format_rows(raw[:n], raw[n:].reshape(n, n_columns), integral))


if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the run it writes for decides when it ends
    _serve(sys.argv[1], int(sys.argv[2]), [int(j) for j in sys.argv[3:]])
