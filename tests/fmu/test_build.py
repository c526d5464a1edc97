"""The FMU builder: unique module names, relocatable sources, staleness, and two FMUs
built from different sources running side by side in one process."""
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from helpers.fmu_helpers import LoadedFMU

from rijke_cosim.orchestration.build import (
    BuildError,
    BuildOptions,
    check_relocatable,
    fmu_build_info,
    is_current,
    package_dir,
    source_hash,
)


@pytest.mark.parametrize("source", [
    "from rijke_cosim.plant.modes import a\n", "import rijke_cosim\n", "if x:\n    from plant import c\n",
    "import fmi_adapter.slave\n", "from orchestration import run\n",
])
def test_shipped_code_must_import_the_project_relatively(source):
    with pytest.raises(BuildError, match="import the project's modules relatively"):
        check_relocatable(source, "x.py")


def test_relative_and_third_party_imports_ship_unchanged():
    check_relocatable("from ..plant.modes import a\nfrom . import d\nimport numpy\nfrom plantx import b\n")


def test_fmu_records_its_build_and_is_current(plant_fmu):
    info = fmu_build_info(plant_fmu)
    assert info == {"modes": 2, "actuators": 2, "sensors": 4, "defaults": {}, "source_hash": source_hash(),
                    "model": "RijkePlant", "fmi_version": "2.0", "standalone": False}
    assert is_current(plant_fmu, "RijkePlant", BuildOptions())
    assert not is_current(plant_fmu, "RijkePlant", BuildOptions(modes=3, actuators=3))
    assert not is_current(plant_fmu, "RijkePlant", BuildOptions(fmi_version="3.0"))
    names = zipfile.ZipFile(plant_fmu).namelist()
    assert f"resources/rijke_{source_hash()}/plant/dynamics.py" in names
    assert f"resources/rijke_plant_{source_hash()}.py" in names


COMPILES_ON_INSTANTIATE = """
import os, sys
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
compiled = []
sys.addaudithook(lambda event, args: event == "compile" and "resources" in str(args[1]) and compiled.append(args[1]))
folder = os.path.abspath(sys.argv[1])
md = read_model_description(folder)
fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName="probe")
fmu.instantiate()
fmu.freeInstance()
print(len(compiled))
"""


def modules_compiled_on_instantiating(folder: Path) -> int:
    """How many of the unzipped FMU's Python files the interpreter compiles when an
    fmpy instance of it is made (audit events 'compile' on its resources)."""
    probe = subprocess.run([sys.executable, "-c", COMPILES_ON_INSTANTIATE, str(folder)], capture_output=True,
                           text=True, check=True)
    return int(probe.stdout.split()[-1])


def test_an_fmu_brings_its_modules_compiled(plant_fmu, tmp_path):
    """Unzipped afresh for every run, an FMU would otherwise compile all its modules at
    each instantiation: its compiled files are used (checked against the sources)."""
    with zipfile.ZipFile(plant_fmu) as z:
        z.extractall(tmp_path / "as_built")
        z.extractall(tmp_path / "without")
    removed = [p for p in (tmp_path / "without").rglob("*.pyc")]
    for pyc in removed:
        pyc.unlink()
    assert len(removed) >= 40  # the project's modules and the library's
    assert modules_compiled_on_instantiating(tmp_path / "as_built") == 0
    assert modules_compiled_on_instantiating(tmp_path / "without") >= 30  # what the slave imports


def build_from_modified_copy(tmp_path: Path) -> Path:
    """Build RijkePlant from a copy of the sources whose damping law differs (0.08 j^2)."""
    src = tmp_path / "src"
    (src / "rijke_cosim").mkdir(parents=True)
    shutil.copy(package_dir("plant").parent / "__init__.py", src / "rijke_cosim" / "__init__.py")
    for package in ("plant", "controller", "fmi_adapter", "orchestration"):
        shutil.copytree(
            package_dir(package), src / "rijke_cosim" / package, ignore=shutil.ignore_patterns("__pycache__")
        )
    params = src / "rijke_cosim" / "plant" / "parameters.py"
    params.write_text(params.read_text().replace("0.04 * j**2 + 0.004", "0.08 * j**2 + 0.004"))
    fmu = tmp_path / "Modified.fmu"
    code = ("from rijke_cosim.orchestration.build import build_fmu, BuildOptions;"
            f"build_fmu('RijkePlant', BuildOptions(), dest={str(fmu)!r})")
    env = {**os.environ, "PYTHONPATH": str(src)}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd=tmp_path)
    return fmu


@pytest.mark.slow  # builds the FMU again from a copy of the sources
def test_fmus_from_different_sources_do_not_collide(plant_fmu, tmp_path):
    modified = build_from_modified_copy(tmp_path)
    assert fmu_build_info(modified)["source_hash"] != source_hash()

    def zeta1_and_final_eta(path):
        fmu = LoadedFMU(path)
        fmu.initialize({"heat_release": "expanded"})
        for n in range(100):
            fmu.fmu.doStep(n * 0.01, 0.01)
        result = fmu.real("zeta[1]", "eta[1]", "eta[2]")
        fmu.free()
        return result

    original_first = zeta1_and_final_eta(plant_fmu)
    modified_result = zeta1_and_final_eta(modified)  # loaded second, in the same process
    original_again = zeta1_and_final_eta(plant_fmu)
    assert original_first[0] == pytest.approx(0.044)
    assert modified_result[0] == pytest.approx(0.084)
    assert original_again == original_first
    assert not np.allclose(modified_result[1:], original_first[1:])
    start = {v.name: v.start for v in read_model_description(str(modified)).modelVariables}
    assert float(start["zeta[1]"]) == pytest.approx(0.084)


@pytest.mark.slow
def test_runs_started_together_build_the_fmus_once(tmp_path):
    # without the folder's build lock, a run could read the model description of one
    # build and the binary of another (the GUIDs then differ) or a half-copied file
    exe = Path(sys.executable).with_name("rijke-cosim")
    fmus = tmp_path / "fmus"
    procs = [subprocess.Popen([str(exe), "run", "case1", "--stop-time", "0.1", "--fmu-dir", str(fmus),
                               "--out", str(tmp_path / f"out{i}")], cwd=tmp_path,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for i in range(4)]
    for proc in procs:
        _, stderr = proc.communicate(timeout=600)
        assert proc.returncode == 0, stderr
    built = {p.name: fmu_build_info(p) for p in fmus.glob("*.fmu")}
    assert sorted(built) == ["LearningController.fmu", "RijkePlant.fmu"]
    # only the FMUs: no temporary file and no lock file is left beside them
    assert sorted(p.name for p in fmus.iterdir()) == ["LearningController.fmu", "RijkePlant.fmu"]


@pytest.mark.slow  # the command line in subprocesses
@pytest.mark.parametrize("folder_exists", [False, True])
def test_a_failed_build_leaves_nothing_behind(tmp_path, folder_exists):
    exe = Path(sys.executable).with_name("rijke-cosim")
    fmus = tmp_path / "fmus"
    if folder_exists:
        fmus.mkdir()
    env = {**os.environ, "CC": "/bin/false"}  # a compiler that fails: the binary cannot be built
    result = subprocess.run([str(exe), "run", "case1", "--stop-time", "0.1", "--fmu-dir", str(fmus),
                             "--out", str(tmp_path / "out")], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert result.returncode != 0
    assert "compiling" in result.stderr and "Traceback" not in result.stderr
    assert fmus.exists() == folder_exists and (not folder_exists or list(fmus.iterdir()) == [])
