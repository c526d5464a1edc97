"""A minimal fmpy driver for tests: one FMU, logging on, messages kept.

Deliberately independent of orchestration/cosim/, so the FMU tests do not trust the
code they are meant to check the FMUs against.
"""
from __future__ import annotations

import csv
import shutil

import numpy as np
from fmpy import extract, read_model_description
from fmpy.simulation import instantiate_fmu
from fmpy.util import read_csv


def read_fmpy_csv(path) -> dict[str, np.ndarray]:
    """The columns of a CSV written by ``fmpy simulate``, as floats. fmpy's writer puts
    Booleans as True/False, which its own read_csv refuses; here they are 1 and 0."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        names = next(reader)
        values = np.array([[{"True": 1.0, "False": 0.0}[x] if x in ("True", "False") else float(x) for x in row]
                           for row in reader])
    return {name: values[:, i] for i, name in enumerate(names)}


def same_csv_table(ours, fmpys) -> bool:
    """The two CSVs (``fmpys`` written by fmpy's write_csv) have one header line and read
    back by fmpy's read_csv to the same columns, of one type, bit for bit."""
    if ours.read_text().splitlines()[0] != fmpys.read_text().splitlines()[0]:
        return False
    a, b = read_csv(str(ours)), read_csv(str(fmpys))
    return a.dtype == b.dtype and len(a) == len(b) and all(a[n].tobytes() == b[n].tobytes() for n in a.dtype.names)


class LoadedFMU:
    """An instantiated co-simulation FMU with name-based access."""

    def __init__(self, path, unzip_dir=None):
        self.md = read_model_description(str(path))
        self._extracted = unzip_dir is None  # ours to delete when freed
        self.unzip_dir = unzip_dir or extract(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []
        self.fmu = instantiate_fmu(self.unzip_dir, self.md, "CoSimulation", debug_logging=True, logger=self._log)

    def _log(self, env, name, status, category, message):
        self.messages.append((status, message.decode(errors="replace")))

    def errors(self) -> list[str]:
        return [m for s, m in self.messages if s >= 3]

    def set(self, values: dict) -> None:
        for name, value in values.items():
            vr, kind = [self.vr[name]], self.types[name]
            if kind == "Real":
                self.fmu.setReal(vr, [float(value)])
            elif kind == "Integer":
                self.fmu.setInteger(vr, [int(value)])
            elif kind == "Boolean":
                self.fmu.setBoolean(vr, [bool(value)])
            else:
                self.fmu.setString(vr, [str(value)])

    def real(self, *names: str) -> list[float]:
        return self.fmu.getReal([self.vr[n] for n in names])

    def initialize(self, parameters: dict | None = None, start_time: float = 0.0) -> None:
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        self.set(parameters or {})
        self.fmu.exitInitializationMode()

    def free(self) -> None:
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()
            if self._extracted:
                shutil.rmtree(self.unzip_dir, ignore_errors=True)
