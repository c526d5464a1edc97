"""A run's rows as CSV text in fmpy's result format (a header of quoted names, then each
row: every Real as the shortest text that reads back to the same double, Integers and
Booleans as integers), written block by block as the run records them, or at once.

The text of a double is orjson's (the Ryu algorithm): the same digits as Python's repr,
which costs as much as a good part of a macro step for a row of case1's width, at a
tenth of the cost; only the spelling of some exponents differs (``0.00001`` for repr's
``1e-05``). orjson writes NaN and infinities as ``null``, so a block holding one is
written with repr instead.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import orjson


def format_rows(times: np.ndarray, block: np.ndarray, integral: list[int]) -> bytes:
    """The CSV lines of ``block`` (shape (rows, columns)) at ``times``; the columns in
    ``integral`` are written as integers."""
    columns = [times.tolist(), *(block[:, j].tolist() for j in range(block.shape[1]))]
    for j in integral:
        columns[j + 1] = block[:, j].astype(np.int64).tolist()
    rows = list(zip(*columns, strict=True))
    if not rows:
        return b""
    if np.isfinite(times).all() and np.isfinite(block).all():
        return orjson.dumps(rows)[2:-2].replace(b"],[", b"\n") + b"\n"
    return "".join(",".join(map(repr, row)) + "\n" for row in rows).encode()


def write_table(path: Path | str, rows: np.ndarray) -> None:
    """Write the structured array ``rows`` (its first field the time) as a whole CSV."""
    names = list(rows.dtype.names or ())
    integral = [j - 1 for j, n in enumerate(names) if j > 0 and rows.dtype[n].kind in "biu"]
    block = np.column_stack([rows[n].astype(np.float64) for n in names[1:]]) if len(names) > 1 \
        else np.zeros((len(rows), 0))
    writer = RowWriter(path, names, integral)
    try:
        writer.write(rows[names[0]].astype(np.float64), block)
    finally:
        writer.close()


class RowWriter:
    """Writes a CSV to ``target`` (a path, or a file descriptor it then owns): the header
    of the columns ``names`` (the time first), then the rows as they are written; the
    columns in ``integral`` (indices after the time) as integers."""

    def __init__(self, target: Path | str | int, names: list[str], integral: list[int]):
        self._file = open(target, "wb", buffering=1 << 20)
        self._file.write((",".join(f'"{n}"' for n in names) + "\n").encode())
        self._integral = integral

    def write(self, times: np.ndarray, block: np.ndarray) -> None:
        self._file.write(format_rows(times, block, self._integral))

    def close(self) -> None:
        self._file.close()
