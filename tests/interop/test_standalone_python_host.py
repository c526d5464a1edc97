"""Standalone FMUs in a Python host: the slave runs in the FMU's own runtime, started in
a link-map namespace of its own (fmi_adapter/fmu_runtime.c), not in the host's
interpreter. Checked in an ordinary fmpy user's environment (a venv of its own with
numpy 1.26 and no scipy: the normal FMUs cannot start there) and in this one: the
outputs are the normal FMUs' (simulated here by fmpy) to the bit, the host's numpy is
untouched, and nothing of the slave appears in the host's interpreter."""
from __future__ import annotations

import json
import subprocess
import sys
import venv
from dataclasses import replace
from pathlib import Path

import fmpy
import numpy as np
import pytest

from rijke_cosim.orchestration.config.scenario import load_scenario
from rijke_cosim.orchestration.run import run_cosimulation

HOST_SCRIPT = Path(__file__).resolve().parent.parent / "helpers" / "python_host.py"
OLD_NUMPY = "1.26.4"
STOP, STEP = 5.0, 0.01


@pytest.fixture(scope="module")
def old_numpy_python(tmp_path_factory) -> Path:
    """The interpreter of a fresh venv with numpy 1.26 and fmpy, and no scipy."""
    folder = tmp_path_factory.mktemp("numpy126") / "venv"
    venv.create(folder, with_pip=True)
    python = folder / "bin" / "python"
    pip = subprocess.run([str(python), "-m", "pip", "install", "-q", f"numpy=={OLD_NUMPY}", "fmpy"],
                         capture_output=True, text=True)
    if pip.returncode != 0:
        pytest.skip(f"cannot install numpy {OLD_NUMPY} and fmpy into a venv: {pip.stderr.strip()[-300:]}")
    probe = subprocess.run([str(python), "-c", "import numpy, importlib.util; "
                            "print(numpy.__version__, importlib.util.find_spec('scipy') is None)"],
                           capture_output=True, text=True, check=True)
    assert probe.stdout.split() == [OLD_NUMPY, "True"]
    return python


def normal_run(fmu: Path) -> np.ndarray:
    return fmpy.simulate_fmu(str(fmu), stop_time=STOP, output_interval=STEP, step_size=STEP)


def assert_identical(ours: np.ndarray, normal: np.ndarray, what: str) -> None:
    assert ours.dtype.names == normal.dtype.names, what
    for name in normal.dtype.names:
        np.testing.assert_array_equal(ours[name], normal[name], err_msg=f"{what}: {name}")


def test_an_fmpy_host_with_numpy_126_and_no_scipy_runs_standalone_fmus_like_the_normal_ones(
        old_numpy_python, build, tmp_path):
    fmus = [build("RijkePlant", standalone=True), build("LearningController", standalone=True),
            build("RijkePlant", fmi_version="3.0", standalone=True)]
    normals = [build("RijkePlant"), build("LearningController"), build("RijkePlant", fmi_version="3.0")]
    out = tmp_path / "runs.npz"
    proc = subprocess.run([str(old_numpy_python), str(HOST_SCRIPT), str(out), *map(str, fmus)],
                          capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout.splitlines()[-1])
    assert report["before"] == report["after"] and report["before"][0] == OLD_NUMPY
    assert not report["scipy"] and not report["registry"] and report["slave_modules"] == []
    assert report["children"] == 0  # the runtime runs in the host's process: no child to orphan
    runs = np.load(out)
    for i, normal in enumerate(normals):
        assert_identical(runs[f"r{i}"], normal_run(normal), fmus[i].name)
    for k in (0, 1):  # two instances stepped at once from two threads of the host
        assert_identical(runs[f"thread{k}"], runs["r0"], f"thread {k}")


def test_this_interpreter_runs_a_standalone_fmu_in_the_runtime_not_in_itself(build):
    normal = normal_run(build("RijkePlant"))
    numpy_before = (np.__version__, np.__file__)
    standalone = normal_run(build("RijkePlant", standalone=True))
    assert_identical(standalone, normal, "standalone in this interpreter")
    assert (np.__version__, np.__file__) == numpy_before
    assert not hasattr(sys, "_rijke_cosim_binaries")  # registered in the runtime's own sys only


def with_fmus(scenario, fmus: dict[str, Path]):
    """``scenario`` with its built-in models replaced by these FMU files."""
    return replace(scenario, components={name: replace(spec, model=None, fmu=fmus.get(name, spec.fmu))
                                         for name, spec in scenario.components.items()})


def test_this_projects_master_runs_case1_with_standalone_fmus_like_the_normal_ones(build, fmu_dir):
    case1 = load_scenario("case1").with_overrides(stop_time=20.0)
    normal = run_cosimulation(case1, fmu_dir=fmu_dir)
    plant, controller = case1.roles["plant"], case1.roles["controller"]
    standalone = run_cosimulation(with_fmus(case1, {plant: build("RijkePlant", standalone=True),
                                                    controller: build("LearningController", standalone=True)}))
    assert standalone.complete and normal.complete
    assert standalone.rows.dtype.names == normal.rows.dtype.names
    for name in normal.rows.dtype.names:
        np.testing.assert_array_equal(standalone.rows[name], normal.rows[name], err_msg=name)
