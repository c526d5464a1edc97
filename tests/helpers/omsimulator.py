"""Reading OMSimulator's result CSV."""
import csv
from pathlib import Path

import numpy as np


def first_row_per_step(path: Path, step: float, stop: float) -> dict[str, np.ndarray]:
    """OMSimulator writes a row before and after each exchange; the first of each step n
    (its time advances by adding h, so t_n is found by rounding)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    names, seen = rows[0], {}
    for row in rows[1:]:
        seen.setdefault(int(round(float(row[0]) / step)), row)
    steps = sorted(seen)
    assert steps == list(range(int(round(stop / step)) + 1)), (steps[:3], steps[-3:])
    return {name: np.array([float(seen[n][i]) for n in steps]) for i, name in enumerate(names)}
