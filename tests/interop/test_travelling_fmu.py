"""An FMU moved away from the environment it was built in (its recorded interpreter gone,
as after the venv was removed or on another machine) finds another Python of the same
version whose environment imports numpy and scipy: the one RIJKE_COSIM_PYTHON names (an
interpreter or an environment's folder), else pythonX.Y on PATH; one that lacks numpy, or
is of another version, is refused with a message naming it; never a crash. Run by a C
host with an empty environment, the moved FMU computes what it did where it was built."""
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import fmpy
import pytest
from fmpy import extract

VERSION = f"{sys.version_info.major}.{sys.version_info.minor}"


def moved(fmu: Path, folder: Path) -> str:
    """The FMU unpacked in ``folder`` with its recorded interpreter pointing nowhere."""
    unzipped = Path(extract(str(fmu), str(folder)))
    record = unzipped / "resources" / "python_environment.txt"
    lines = record.read_text().splitlines()
    record.write_text("\n".join("executable = /gone/venv/bin/python3" if line.startswith("executable") else line
                                for line in lines) + "\n")
    return str(unzipped)


def environment(folder: Path, with_numpy: bool) -> Path:
    """A fresh venv of this Python; with numpy and scipy by a .pth onto this one's packages."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(folder)], check=True)
    if with_numpy:
        site = next(folder.glob("lib/python*/site-packages"))
        (site / "this_projects_packages.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return folder


def run_host(threaded_host, unzipped: str, fmu: Path, **environment: str) -> subprocess.CompletedProcess:
    md = fmpy.read_model_description(str(fmu))
    refs = [str(v.valueReference) for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    return subprocess.run([str(threaded_host), unzipped, md.coSimulation.modelIdentifier, md.guid, "1", "100", "0.01",
                           *refs], env={"PATH": "/usr/bin:/bin", **environment}, capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def setting(tmp_path_factory, build, threaded_host):
    root = tmp_path_factory.mktemp("travel")
    fmu = build("RijkePlant")
    home = run_host(threaded_host, str(extract(str(fmu), str(root / "home"))), fmu)
    assert home.returncode == 0, home.stderr
    return {"root": root, "fmu": fmu, "expected": home.stdout, "good": environment(root / "good", True),
            "bare": environment(root / "bare", False)}


def test_the_variable_names_an_environment_or_an_interpreter(setting, threaded_host):
    good = setting["good"]
    for given in (str(good), str(good / "bin" / "python3")):
        unzipped = moved(setting["fmu"], setting["root"] / f"moved_{len(given)}")
        proc = run_host(threaded_host, unzipped, setting["fmu"], RIJKE_COSIM_PYTHON=given)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert proc.stdout == setting["expected"]


def test_the_same_version_first_on_path_is_taken(setting, threaded_host):
    unzipped = moved(setting["fmu"], setting["root"] / "moved_path")
    proc = run_host(threaded_host, unzipped, setting["fmu"], PATH=f"{setting['good'] / 'bin'}:/usr/bin:/bin")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout == setting["expected"]


def test_an_interpreter_without_numpy_or_of_another_version_is_refused_by_name(setting, threaded_host, tmp_path):
    bare = setting["bare"] / "bin" / "python3"
    impostor = tmp_path / "bin" / f"python{VERSION}"  # answers like another Python would
    impostor.parent.mkdir()
    impostor.write_text(textwrap.dedent("""\
        #!/bin/sh
        echo 3.9
        echo /nowhere
        echo libpython3.9.so
        echo ok
    """))
    impostor.chmod(0o755)
    unzipped = moved(setting["fmu"], setting["root"] / "moved_refused")
    proc = run_host(
        threaded_host, unzipped, setting["fmu"], RIJKE_COSIM_PYTHON=str(bare), PATH=f"{impostor.parent}:/bin"
    )
    assert proc.returncode == 1, (proc.returncode, proc.stderr[-2000:])  # a refusal, not a signal
    assert f"{bare}: its environment cannot import numpy and scipy" in proc.stderr
    assert f"{impostor}: Python 3.9, not {VERSION}" in proc.stderr
    assert "set RIJKE_COSIM_PYTHON to one" in proc.stderr
