"""The FMUs in fmusim (Reference-FMUs 0.0.39), a third-party C FMI host, started with an
empty environment as a user of a C tool would: no LD_PRELOAD, PYTHONHOME or PYTHONPATH.

The ``fmusim`` fixture (conftest.py) is FMUSIM, or fmusim built by
../shared/tools/build-fmusim, which ships beside this repository for CI; without either,
these tests skip and say why.
"""
from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.util import read_csv

from rijke_cosim.orchestration.config.choices import MODEL_NAMES

EMPTY_ENVIRONMENT = {"PATH": "/usr/bin:/bin"}
RUNS = 10


@pytest.fixture(scope="module", params=MODEL_NAMES)
def fmu(request, build):
    return build(request.param)


def run_fmusim(fmusim: Path, fmu: Path, out: Path, *options: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(fmusim), "--interface-type", "cs", *options, "--output-file", str(out), str(fmu)],
                          env=EMPTY_ENVIRONMENT, capture_output=True, text=True, timeout=300)


def test_fmusim_runs_the_default_experiment_like_fmpy(fmusim, fmu, tmp_path):
    """No options: the DefaultExperiment (0 to 50 at 0.01) is run, every time."""
    expected = fmpy.simulate_fmu(str(fmu), output_interval=0.01)
    for attempt in range(RUNS):
        out = tmp_path / f"run{attempt}.csv"
        proc = run_fmusim(fmusim, fmu, out)
        assert proc.returncode == 0, f"run {attempt}: exit {proc.returncode}\n{proc.stderr[-2000:]}"
        rows = read_csv(str(out))
        assert len(rows) == len(expected) == 5001
        for name in expected.dtype.names:
            np.testing.assert_allclose(rows[name].astype(float), expected[name].astype(float), rtol=0, atol=1e-12,
                                       err_msg=f"run {attempt}: {name}")


def test_printf_directives_in_a_logged_value_are_harmless(fmusim, fmu, tmp_path):
    """The FMU refuses the value and says so in a message that echoes it; the host
    formats that message as printf would, and must neither crash nor print garbage."""
    name = "heat_release" if "RijkePlant" in fmu.name else "feedback"
    proc = run_fmusim(fmusim, fmu, tmp_path / "out.csv", "--logging-on", "--stop-time", "1",
                      "--start-value", name, "%s%s%n")
    assert proc.returncode > 0, f"killed by signal {-proc.returncode}"
    assert "got '%s%s%n'" in proc.stdout + proc.stderr


def moved_copy(fmu: Path, dest: Path, library: str | None = None, executable: str | None = None) -> Path:
    """A copy of the FMU whose environment record names other paths."""
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(dest, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "resources/python_environment.txt":
                lines = data.decode().splitlines()
                lines = [f"library = {library}" if library and line.startswith("library") else
                         f"executable = {executable}" if executable and line.startswith("executable") else line
                         for line in lines]
                data = ("\n".join(lines) + "\n").encode()
            dst.writestr(item, data)
    return dest


@pytest.mark.parametrize("what", ["library", "executable"])
def test_a_moved_fmu_whose_python_is_missing_says_so(fmusim, plant_fmu, tmp_path, what):
    missing = "/nonexistent/libpython3.11.so.1.0" if what == "library" else "/nonexistent/venv/bin/python"
    fmu = moved_copy(plant_fmu, tmp_path / "RijkePlant.fmu", **{what: missing})
    proc = run_fmusim(fmusim, fmu, tmp_path / "out.csv", "--stop-time", "1")
    assert proc.returncode > 0, f"killed by signal {-proc.returncode}"
    text = proc.stdout + proc.stderr
    assert "fmi2Instantiate:" in text and missing in text and "python_environment.txt" in text, text
    assert "rebuild the FMU" in text


def test_an_unreadable_record_says_so(fmusim, plant_fmu, tmp_path):
    fmu = tmp_path / "RijkePlant.fmu"
    with zipfile.ZipFile(plant_fmu) as src, zipfile.ZipFile(fmu, "w") as dst:
        for item in src.infolist():
            if item.filename != "resources/python_environment.txt":
                dst.writestr(item, src.read(item.filename))
    proc = run_fmusim(fmusim, fmu, tmp_path / "out.csv", "--stop-time", "1")
    assert proc.returncode > 0, f"killed by signal {-proc.returncode}"
    assert "cannot read" in proc.stdout + proc.stderr and "python_environment.txt" in proc.stdout + proc.stderr


def test_the_record_names_this_environment(plant_fmu):
    with zipfile.ZipFile(plant_fmu) as z:
        record = z.read("resources/python_environment.txt").decode()
    assert f"executable = {Path(sys.executable).absolute()}\n" in record  # this test's environment
    assert f"version = {sys.version_info.major}.{sys.version_info.minor}\n" in record
    library = next(line.split("=", 1)[1].strip() for line in record.splitlines() if line.startswith("library"))
    assert Path(library).is_file()
