"""The FMUs' compatibility information in fmus/ (written by tools/fmu_reference.py) holds:
a fresh run of each FMU on its ``_in.csv`` with its ``_ref.opt`` settings gives its
``_ref.csv`` (fmpy, and fmusim: a second tool reading the same files), and the files have
the form the FMI project asks for (time first, quoted names, a ref.opt of four settings,
under 1 MB)."""
from __future__ import annotations

import subprocess

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.util import read_csv
from helpers import paths

from rijke_cosim.orchestration.config.choices import MODEL_NAMES
from rijke_cosim.orchestration.results import numeric

MODELS = MODEL_NAMES
OPTIONS = ("StartTime", "StopTime", "StepSize", "RelTol")


def files(model: str) -> dict[str, object]:
    folder = paths.ROOT / "fmus" / model
    return {kind: folder / f"{model}_{kind}" for kind in ("in.csv", "ref.csv", "ref.opt")}


def options(model: str) -> dict[str, float]:
    pairs = [line.split(",") for line in files(model)["ref.opt"].read_text().splitlines() if line.strip()]
    return {name.strip(): float(value) for name, value in pairs}


def largest_difference(got: np.ndarray, reference: np.ndarray) -> float:
    """Over every column, relative to its range (the outputs' magnitudes differ by 1e4)."""
    assert got.dtype.names == reference.dtype.names and len(got) == len(reference)
    return max(float(np.max(np.abs(got[n] - reference[n]))) / max(float(np.ptp(reference[n])), 1e-300)
               for n in reference.dtype.names)


@pytest.fixture(scope="module")
def fmus(build):
    return {model: build(model) for model in MODELS}


@pytest.mark.parametrize("model", MODELS)
def test_the_files_have_the_form_the_fmi_project_asks_for(model):
    for path in files(model).values():
        assert path.stat().st_size < 1_000_000, path
    for kind in ("in.csv", "ref.csv"):
        header = files(model)[kind].read_text().splitlines()[0].split(",")
        assert header[0] == '"time"' and all(n.startswith('"') and n.endswith('"') for n in header), kind
    assert tuple(options(model)) == OPTIONS


@pytest.mark.parametrize("model", MODELS)
def test_a_fresh_run_of_fmpy_gives_the_reference(fmus, model):
    opt = options(model)
    result = simulate_fmu(str(fmus[model]), start_time=opt["StartTime"], stop_time=opt["StopTime"],
                          output_interval=opt["StepSize"], input=read_csv(str(files(model)["in.csv"])))
    assert largest_difference(numeric(result), read_csv(str(files(model)["ref.csv"]))) <= 1e-12


@pytest.mark.parametrize("model", MODELS)
def test_fmusim_on_the_same_files_gives_the_reference(fmus, fmusim, model, tmp_path):
    opt = options(model)
    out = tmp_path / "out.csv"
    subprocess.run([str(fmusim), "--interface-type", "cs", "--start-time", repr(opt["StartTime"]),
                    "--stop-time", repr(opt["StopTime"]), "--output-interval", repr(opt["StepSize"]),
                    "--input-file", str(files(model)["in.csv"]), "--output-file", str(out), str(fmus[model])],
                   check=True, capture_output=True, env={"PATH": "/usr/bin:/bin"}, timeout=300)
    # fmusim writes 16 significant digits
    assert largest_difference(read_csv(str(out)), read_csv(str(files(model)["ref.csv"]))) <= 1e-12
