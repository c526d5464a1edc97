"""What users install: the sdist and the wheel carry every file the FMU build compiles or
includes (an editable install, as the suite's, reads them from the clone and hides a
file missing from the package data). CI goes further: .ci/run installs the wheel into a
fresh venv and runs the main job outside the clone."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest
from helpers import paths

pytestmark = pytest.mark.slow  # builds the sdist and the wheel

ROOT = paths.ROOT
ADAPTER = ROOT / "fmi_adapter"
GENERATED = {"model_table.h"}  # written by fmi_adapter/binary.py at build time
FROM_FMPY = {"fmi2Functions.h", "fmi3Functions.h"}  # fmpy's c-code folder, an installed dependency


def files_the_binary_build_reads() -> set[str]:
    """The C sources in fmi_adapter/ and, transitively, every local header they include."""
    wanted = {p.name for p in ADAPTER.glob("*.c")}
    todo = list(wanted)
    while todo:
        text = (ADAPTER / todo.pop()).read_text()
        for name in re.findall(r'#include\s+"([^"]+)"', text):
            if name in GENERATED or name in FROM_FMPY or name in wanted:
                continue
            assert (ADAPTER / name).is_file(), f"fmi_adapter includes {name}, which is not in fmi_adapter/"
            wanted.add(name)
            todo.append(name)
    return wanted


def test_the_include_closure_is_found():
    # the closure is computed, not listed: check it finds what it must
    expected = {"fmi2_entry.c", "fmi3_entry.c", "fmu_core.c", "fmu_core.h", "fmu_runtime.c", "fmu_runtime.h"}
    assert expected <= files_the_binary_build_reads()


@pytest.fixture(scope="module")
def dist(tmp_path_factory) -> Path:
    pytest.importorskip("build", reason="the packaging test needs the 'build' package (pip install build)")
    # built from a copy, so that setuptools' build/ and egg-info stay out of the clone
    source = tmp_path_factory.mktemp("source") / "rijke-cosim"
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "*.egg-info", "__pycache__", "fmus", "results", ".ci", "*.so"))
    out = tmp_path_factory.mktemp("dist")
    result = subprocess.run([sys.executable, "-m", "build", "--outdir", str(out), str(source)],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return out


def test_the_wheel_carries_every_file_the_fmu_build_reads(dist):
    [wheel] = dist.glob("*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    missing = sorted(f for f in files_the_binary_build_reads() if f"rijke_cosim/fmi_adapter/{f}" not in names)
    assert missing == []


def test_the_sdist_carries_every_file_the_fmu_build_reads(dist):
    [sdist] = dist.glob("*.tar.gz")
    with tarfile.open(sdist) as archive:
        names = {name.split("/", 1)[1] for name in archive.getnames() if "/" in name}
    missing = sorted(f for f in files_the_binary_build_reads() if f"fmi_adapter/{f}" not in names)
    assert missing == []


def package_files() -> set[str]:
    """Every file of the import package that a user needs: its modules, type stubs and
    marker, the FMU build's C sources and headers, the shipped scenarios and studies."""
    wanted = {"py.typed"}
    for package in ("plant", "controller", "fmi_adapter", "orchestration"):
        for path in (ROOT / package).rglob("*"):
            sources = (".c", ".h") if package == "fmi_adapter" else ()  # the extension's C is compiled in
            if "__pycache__" not in path.parts and path.suffix in (".py", ".pyi", ".toml", *sources):
                wanted.add(path.relative_to(ROOT).as_posix())
    wanted |= {p.name for p in ROOT.glob("*.py")}  # the package's __init__.py
    return wanted


def test_the_wheel_carries_every_module_and_data_file_of_the_package(dist):
    [wheel] = dist.glob("*.whl")
    names = {name.removeprefix("rijke_cosim/") for name in zipfile.ZipFile(wheel).namelist()}
    assert sorted(package_files() - names) == []

