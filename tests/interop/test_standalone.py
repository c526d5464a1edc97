"""Standalone FMUs (``rijke-cosim build --standalone``) on a machine with no Python: in a
mount namespace where every Python installation is hidden and the environment is empty
(helpers/no_python.py), fmusim, the Compliance Checker, the project's C hosts and
OMSimulator run them and compute what the normal FMUs compute where Python is. Then the
refusals: a host whose glibc is too old, a missing system library, a damaged runtime,
each named in an error, never a crash. Needs root for the namespace (CI runs as root);
skips saying so elsewhere."""
from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import extract
from helpers.c_host import EMPTY_ENVIRONMENT, host_script, rows_of
from helpers.no_python import run_without_python, why_not
from helpers.omsimulator import first_row_per_step

from rijke_cosim.orchestration.config.choices import MODEL_NAMES
from rijke_cosim.orchestration.config.scenario import load_scenario
from rijke_cosim.orchestration.run import run
from rijke_cosim.orchestration.ssp import export_ssp

MODELS = MODEL_NAMES
MAX_FMU_BYTES = 60e6  # the budget for one FMU
VERSIONS = ("2.0", "3.0")


@pytest.fixture(scope="module")
def no_python(tmp_path_factory):
    """run(command, **kwargs) with every Python of the machine hidden."""
    reason = why_not()
    if reason:
        pytest.skip(reason)
    empty = tmp_path_factory.mktemp("hide") / "empty"
    return lambda command, **kwargs: run_without_python([str(c) for c in command], empty, **kwargs)


def numbers_of(csv: Path) -> np.ndarray:
    """fmusim's CSV as numbers, an FMI 3.0 array's values (one cell, space-separated) spread out."""
    lines = csv.read_text().splitlines()[1:]
    return np.array([[float(x) for cell in line.split(",") for x in cell.split()] for line in lines])


def assert_same_run(theirs: np.ndarray, ours: np.ndarray, what: str) -> None:
    assert theirs.shape == ours.shape, what
    scale = np.maximum(np.ptp(ours, axis=0), 1.0)
    assert np.all(np.abs(theirs - ours) <= 1e-12 * scale), f"{what}: {np.max(np.abs(theirs - ours) / scale):.3g}"


def fmusim_run(fmusim: Path, fmu: Path, out: Path) -> list[str]:
    return [str(fmusim), "--interface-type", "cs", "--stop-time", "10", "--output-interval", "0.01",
            "--output-file", str(out), str(fmu)]


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("model", MODELS)
def test_fmusim_runs_each_standalone_fmu_without_python_like_the_normal_one(no_python, fmusim, build, model, version,
                                                                           tmp_path):
    normal, standalone = build(model, fmi_version=version), build(model, fmi_version=version, standalone=True)
    probe = no_python(["sh", "-c", "python3 -c 1 || python3.11 -c 1 || echo hidden"])
    assert probe.stdout.strip().endswith("hidden"), probe.stdout  # the namespace hides every Python
    done = no_python(fmusim_run(fmusim, standalone, tmp_path / "standalone.csv"))
    assert done.returncode == 0, (done.stdout + done.stderr)[-3000:]
    reference = subprocess.run(fmusim_run(fmusim, normal, tmp_path / "normal.csv"), capture_output=True, text=True,
                               timeout=300)
    assert reference.returncode == 0, reference.stderr[-2000:]
    assert_same_run(numbers_of(tmp_path / "standalone.csv"), numbers_of(tmp_path / "normal.csv"), model)


@pytest.mark.parametrize("model", MODELS)
def test_the_compliance_checker_finds_nothing_in_a_standalone_fmu_without_python(no_python, fmucheck, build, model,
                                                                                 tmp_path):
    proc = no_python([fmucheck, "-h", "0.01", "-s", "10", "-l", "4", build(model, standalone=True)], cwd=tmp_path)
    report = proc.stdout + proc.stderr
    assert proc.returncode == 0, report[-3000:]
    assert "\t0 Warning(s)\n\t0 Error(s)" in report, report[-3000:]


@pytest.fixture(scope="module")
def case1_reference(tmp_path_factory):
    scenario = load_scenario("case1").with_overrides(stop_time=10.0)
    fmu_dir = tmp_path_factory.mktemp("fmus")
    [reference] = run(scenario, fmu_dir=fmu_dir)
    return scenario, fmu_dir, reference


def test_a_c_host_runs_case1_with_two_standalone_fmus_in_one_process(no_python, pair_host, build, case1_reference,
                                                                      tmp_path):
    """The first FMU starts its runtime; the second uses it (two libpython copies loaded
    globally would clash): the closed loop equals ``rijke-cosim run case1``."""
    scenario, fmu_dir, reference = case1_reference
    standalone = {"plant": build("RijkePlant", standalone=True),
                  "controller": build("LearningController", standalone=True)}
    script, columns = host_script(scenario, fmu_dir, tmp_path, 1000, fmus=standalone)
    proc = no_python([pair_host], input=script)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = rows_of(proc)
    ours = np.column_stack([reference.rows["time"], *[reference.rows[c] for c in columns]])
    assert_same_run(rows, ours, "case1")


def test_eight_threads_start_standalone_instances_at_once_without_python(no_python, threaded_host, build, tmp_path):
    fmu = build("RijkePlant", standalone=True)
    md = fmpy.read_model_description(str(fmu))
    folder = extract(str(fmu), str(tmp_path / "unzipped"))
    outputs = [str(v.valueReference) for v in md.modelVariables if v.causality == "output" and v.type == "Real"]

    def host_run(threads: int) -> list[str]:
        proc = no_python([threaded_host, folder, "RijkePlant", md.guid, threads, 100, 0.01, *outputs])
        assert proc.returncode == 0, f"{threads} threads: exit {proc.returncode}\n{proc.stderr[-2000:]}"
        return proc.stdout.splitlines()

    [alone] = host_run(1)
    for attempt in range(5):
        assert host_run(8) == [alone] * 8, f"run {attempt}"


def test_omsimulator_runs_an_ssp_of_standalone_fmus_without_python(no_python, omsimulator, fmu_dir, tmp_path):
    ssp = export_ssp(load_scenario("case1"), tmp_path / "case1.ssp", standalone=True)
    ours = run(load_scenario("case1").with_overrides(algorithm="jacobi", stop_time=10.0), fmu_dir=fmu_dir)[0]
    out = tmp_path / "omsimulator.csv"
    proc = no_python([omsimulator, ssp, "--stopTime=10", "--stepSize=0.01", f"--resultFile={out}"], cwd=tmp_path)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0 and "info:    0 errors" in log and "error:" not in log, log[-3000:]
    theirs = first_row_per_step(out, 0.01, 10.0)
    for j in (1, 2):
        np.testing.assert_allclose(theirs[f"case1.case1.plant.eta[{j}]"], ours.rows[f"plant.eta[{j}]"], rtol=0,
                                   atol=1e-9, err_msg=f"eta[{j}]")


@pytest.mark.parametrize("version", VERSIONS)
def test_a_standalone_fmu_says_what_it_carries_and_stays_within_budget(build, version):
    fmu = build("RijkePlant", fmi_version=version, standalone=True)
    assert fmu.stat().st_size <= MAX_FMU_BYTES
    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
        description = z.read("modelDescription.xml").decode()
        documentation = z.read("documentation/standalone.md").decode()
    assert 'needsExecutionTool="false"' in description
    licences = [n for n in names if n.startswith("documentation/licenses/")]
    for owner in ("CPython", "numpy", "scipy"):
        assert any(Path(n).name.startswith(owner) for n in licences), (owner, licences)
    assert "glibc 2." in documentation and "libstdc++" in documentation
    assert any(n.endswith("/libpython3.11.so.1.0") for n in names)


def unpacked(fmu: Path, folder: Path) -> Path:
    return Path(extract(str(fmu), str(folder)))


def edit_record(folder: Path, key: str, value: str) -> None:
    record = folder / "resources" / "python_environment.txt"
    lines = [f"{key} = {value}" if line.startswith(f"{key} =") else line for line in record.read_text().splitlines()]
    record.write_text("\n".join(lines) + "\n")


def threaded_run(threaded_host: Path, folder: Path, fmu: Path) -> subprocess.CompletedProcess:
    md = fmpy.read_model_description(str(fmu))
    return subprocess.run([str(threaded_host), str(folder), md.coSimulation.modelIdentifier, md.guid, "1", "10",
                           "0.01", "0"], env=EMPTY_ENVIRONMENT, capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("key, value, message", [
    ("glibc", "99.0", "needs glibc 99.0 or newer"),
    ("system", "libz.so.1 libnot-on-this-host.so.7", "needs the system library libnot-on-this-host.so.7"),
])
def test_a_host_without_what_the_runtime_needs_gets_an_error_naming_it(threaded_host, build, tmp_path, key, value,
                                                                        message):
    fmu = build("RijkePlant", standalone=True)
    folder = unpacked(fmu, tmp_path / "unzipped")
    edit_record(folder, key, value)
    proc = threaded_run(threaded_host, folder, fmu)
    assert proc.returncode != 0 and proc.returncode > 0, proc.returncode  # refused, not a crash (a signal)
    assert message in proc.stdout + proc.stderr, (proc.stdout + proc.stderr)[-2000:]


def test_a_damaged_runtime_is_named_by_its_missing_file(threaded_host, build, tmp_path):
    fmu = build("RijkePlant", standalone=True)
    folder = unpacked(fmu, tmp_path / "unzipped")
    removed = next((folder / "resources" / "runtime").rglob("_multiarray_umath*.so"))
    removed.unlink()
    proc = threaded_run(threaded_host, folder, fmu)
    assert proc.returncode > 0
    assert f"{removed} is missing" in proc.stdout + proc.stderr, (proc.stdout + proc.stderr)[-2000:]
