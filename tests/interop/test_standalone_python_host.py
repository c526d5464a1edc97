"""Standalone FMUs in a Python host: the slave runs in the FMU's own runtime, started in
a link-map namespace of its own (fmi_adapter/fmu_runtime.c), not in the host's
interpreter. Checked in an ordinary fmpy user's environment (a venv of its own with
numpy 1.26 and no scipy: the normal FMUs cannot start there), in a venv of another
Python version (3.13 or 3.12, where one is installed) and in this one: the
outputs are the normal FMUs' (simulated here by fmpy) to the bit, the host's numpy is
untouched, and nothing of the slave appears in the host's interpreter."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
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


def host_venv(folder: Path, base: str, packages: list[str]) -> Path:
    """The interpreter of a fresh venv made by ``base`` with ``packages`` installed;
    skips, naming pip's error, where they cannot be installed."""
    made = subprocess.run([base, "-m", "venv", str(folder)], capture_output=True, text=True)
    if made.returncode != 0:
        pytest.skip(f"{base} cannot make a venv: {made.stderr.strip()[-300:]}")
    python = folder / "bin" / "python"
    pip = subprocess.run([str(python), "-m", "pip", "install", "-q", *packages], capture_output=True, text=True)
    if pip.returncode != 0:
        pytest.skip(f"cannot install {' '.join(packages)} into a venv: {pip.stderr.strip()[-300:]}")
    return python


@pytest.fixture(scope="module")
def old_numpy_python(tmp_path_factory) -> Path:
    """The interpreter of a fresh venv with numpy 1.26 and fmpy, and no scipy."""
    python = host_venv(tmp_path_factory.mktemp("numpy126") / "venv", sys.executable, [f"numpy=={OLD_NUMPY}", "fmpy"])
    probe = subprocess.run([str(python), "-c", "import numpy, importlib.util; "
                            "print(numpy.__version__, importlib.util.find_spec('scipy') is None)"],
                           capture_output=True, text=True, check=True)
    assert probe.stdout.split() == [OLD_NUMPY, "True"]
    return python


@pytest.fixture(scope="module")
def other_version_python(tmp_path_factory) -> Path:
    """A venv of another Python version than the FMUs' (3.13 or 3.12: on PATH, or one
    pyenv installed) with fmpy."""
    ours = f"{sys.version_info.major}.{sys.version_info.minor}"
    pyenv = Path(os.environ.get("PYENV_ROOT", Path.home() / ".pyenv")) / "versions"
    others = [c for v in ("3.13", "3.12") if v != ours
              for c in (shutil.which(f"python{v}"), *sorted(map(str, pyenv.glob(f"{v}.*/bin/python{v}"))))]
    found = [o for o in others if o and subprocess.run([o, "-c", ""], capture_output=True).returncode == 0]
    if not found:
        pytest.skip("no Python 3.12 or 3.13 (on PATH or installed by pyenv) to host the FMUs")
    return host_venv(tmp_path_factory.mktemp("other_python") / "venv", found[0], ["fmpy"])


def normal_run(fmu: Path) -> np.ndarray:
    return fmpy.simulate_fmu(str(fmu), stop_time=STOP, output_interval=STEP, step_size=STEP)


def assert_identical(ours: np.ndarray, normal: np.ndarray, what: str) -> None:
    assert ours.dtype.names == normal.dtype.names, what
    for name in normal.dtype.names:
        np.testing.assert_array_equal(ours[name], normal[name], err_msg=f"{what}: {name}")


def run_in_host(python: Path, fmus: list[Path], folder: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """What helpers/python_host.py reports of ``fmus`` in ``python``, and its runs."""
    out = folder / "runs.npz"
    proc = subprocess.run([str(python), str(HOST_SCRIPT), str(out), *map(str, fmus)],
                          capture_output=True, text=True, timeout=600, cwd=folder)
    assert proc.returncode == 0, proc.stderr[-3000:]
    runs = np.load(out)
    return json.loads(proc.stdout.splitlines()[-1]), {k: runs[k] for k in runs.files}


def assert_host_untouched(report: dict) -> None:
    assert report["before"] == report["after"]
    assert not report["scipy"] and not report["registry"] and report["slave_modules"] == []
    assert report["children"] == 0  # the runtime runs in the host's process: no child to orphan


def test_an_fmpy_host_with_numpy_126_and_no_scipy_runs_standalone_fmus_like_the_normal_ones(
        old_numpy_python, build, tmp_path):
    fmus = [build("RijkePlant", standalone=True), build("LearningController", standalone=True),
            build("RijkePlant", fmi_version="3.0", standalone=True)]
    normals = [build("RijkePlant"), build("LearningController"), build("RijkePlant", fmi_version="3.0")]
    report, runs = run_in_host(old_numpy_python, fmus, tmp_path)
    assert report["before"][0] == OLD_NUMPY
    assert_host_untouched(report)
    for i, normal in enumerate(normals):
        assert_identical(runs[f"r{i}"], normal_run(normal), fmus[i].name)
    for k in (0, 1):  # two instances stepped at once from two threads of the host
        assert_identical(runs[f"thread{k}"], runs["r0"], f"thread {k}")


def test_a_host_of_another_python_version_runs_the_standalone_fmus_like_the_normal_ones(
        other_version_python, build, tmp_path):
    """The runtime is the FMU's own: the host's Python version does not matter."""
    fmus = [build("RijkePlant", standalone=True), build("LearningController", standalone=True)]
    report, runs = run_in_host(other_version_python, fmus, tmp_path)
    assert_host_untouched(report)
    for i, model in enumerate(("RijkePlant", "LearningController")):
        assert_identical(runs[f"r{i}"], normal_run(build(model)), model)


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
