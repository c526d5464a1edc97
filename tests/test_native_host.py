"""The plant FMU in a host that is not a Python process: a small C program
(native_host/fmi_host.c) that loads the FMU's binary with dlopen. pythonfmu then starts
its own interpreter, which needs libpython preloaded and the environment's packages on
PYTHONPATH (the README's recipe)."""
import os
import shutil
import site
import subprocess
import sys
import sysconfig
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import extract, read_model_description

from plant import DuctSimulation, default_initial_eta, duct_parameters

HERE = Path(__file__).parent / "native_host"
STEPS, H = 100, 0.01


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler")
    exe = tmp_path_factory.mktemp("native") / "fmi_host"
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run([compiler, "-O1", "-Wall", f"-I{headers}", str(HERE / "fmi_host.c"), "-o", str(exe), "-ldl"],
                   check=True)
    return exe


def native_environment() -> dict[str, str]:
    """What a C/C++ FMI tool needs to run a pythonfmu FMU (see README)."""
    libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
    return {
        "PATH": "/usr/bin:/bin",
        "LD_PRELOAD": str(libpython),
        "PYTHONHOME": sys.base_prefix,
        "PYTHONPATH": os.pathsep.join(site.getsitepackages()),
    }


def run_native(host, fmu, unzip_dir):
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    args = [str(host), extract(str(fmu), str(unzip_dir)), md.coSimulation.modelIdentifier, md.guid, str(STEPS), str(H),
            f"s:{vr['heat_release']}=expanded", f"o:{vr['eta[1]']}", f"o:{vr['eta[2]']}", f"o:{vr['pressure[1]']}"]
    return subprocess.run(args, env=native_environment(), capture_output=True, text=True, timeout=120)


def test_native_host_reproduces_the_library(host, plant_fmu, tmp_path):
    proc = run_native(host, plant_fmu, tmp_path)
    rows = np.array([[float(x) for x in line.split(",")] for line in proc.stdout.splitlines()])
    assert rows.shape == (STEPS + 1, 4), proc.stderr

    sim = DuctSimulation(duct_parameters(2, heat_release="expanded"), default_initial_eta(2))
    expected = [np.r_[sim.eta, sim.pressures()[0]]]
    for _ in range(STEPS):
        sim.step(H, np.zeros(2))
        expected.append(np.r_[sim.eta, sim.pressures()[0]])
    np.testing.assert_array_equal(rows[:, 1:], np.array(expected))


@pytest.mark.xfail(strict=False, reason=(
    "known: after the host has finished, the process can abort in the exit handler of the libgfortran "
    "bundled with numpy's wheel ('free(): corrupted unsorted chunks' in _gfortrani_close_units); "
    "reproduced with a plain pythonfmu FMU calling numpy.linalg.pinv, so not in this project's code"))
def test_native_host_exits_cleanly(host, plant_fmu, tmp_path):
    proc = run_native(host, plant_fmu, tmp_path)
    assert proc.returncode == 0, proc.stderr[-500:]
