"""`rijke-cosim plot`: figures from a result CSV of any FMI tool (here fmpy's own writer
and this project's), in PNG, PDF or SVG."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import fmpy
import matplotlib.image
import numpy as np

EXE = Path(sys.executable).with_name("rijke-cosim")


def plot(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(EXE), "plot", *args], cwd=cwd, capture_output=True, text=True, timeout=120)


def test_plot_of_an_fmpy_result_in_each_format(plant_fmu, tmp_path):
    result = fmpy.simulate_fmu(str(plant_fmu), stop_time=5.0, output_interval=0.01)
    fmpy.util.write_csv(str(tmp_path / "plant.csv"), result)
    proc = plot("plant.csv", "--variables", "eta", "acoustic_energy", "--dpi", "100", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    image = matplotlib.image.imread(tmp_path / "plant.png")
    assert image.shape[0] > 300 and image.shape[1] == 800  # 8 in at 100 dpi
    assert np.ptp(image) > 0.5  # not blank
    for fmt, magic in (("pdf", b"%PDF"), ("svg", b"<?xml")):
        proc = plot("plant.csv", "--format", fmt, "-o", f"figure.{fmt}", cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        assert (tmp_path / f"figure.{fmt}").read_bytes().startswith(magic)


def test_plot_names_a_missing_column_or_an_unreadable_file(tmp_path):
    (tmp_path / "r.csv").write_text('"time","x[1]","x[2]"\n0,1,2\n1,2,3\n')
    proc = plot("r.csv", "--variables", "y", cwd=tmp_path)
    assert proc.returncode == 2 and proc.stderr.strip() == "rijke-cosim: error: r.csv has no column 'y'; it has x[1], x[2]"
    (tmp_path / "bad.csv").write_text("not a result\n")
    proc = plot("bad.csv", cwd=tmp_path)
    assert proc.returncode == 2 and "cannot read it as a result CSV" in proc.stderr and "Traceback" not in proc.stderr
    proc = plot("r.csv", cwd=tmp_path)  # every column by default
    assert proc.returncode == 0 and (tmp_path / "r.png").is_file()
