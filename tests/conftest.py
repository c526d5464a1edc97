"""Shared fixtures: FMUs are built once per test session into a temporary folder, and
every FMU built is checked by fmpy's validator and by fmutool (FMU Manipulation
Toolbox), two checkers the project did not write."""
from __future__ import annotations

import atexit
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from types import SimpleNamespace

import pytest
from fmpy.validation import validate_fmu
from helpers import paths
from hypothesis import settings
from hypothesis.configuration import set_hypothesis_home_dir

from rijke_cosim.orchestration.build import BuildOptions, build_fmu

# hypothesis keeps no example database, and its caches in a temporary folder, not the
# working folder: tests write under temporary folders only
settings.register_profile("suite", database=None)
settings.load_profile("suite")
_HYPOTHESIS_HOME = tempfile.mkdtemp(prefix="rijke_hypothesis_")
set_hypothesis_home_dir(_HYPOTHESIS_HOME)
atexit.register(shutil.rmtree, _HYPOTHESIS_HOME, True)


def fmutool_problems(fmu: Path) -> list[str]:
    """What ``fmutool -input FMU -check`` reports beyond its INFO lines."""
    exe = Path(sys.executable).with_name("fmutool")
    exe = exe if exe.exists() else shutil.which("fmutool")
    if exe is None:
        pytest.fail("fmutool (fmu-manipulation-toolbox) is not installed; it is a test dependency")
    proc = subprocess.run([str(exe), "-input", str(fmu), "-check"], capture_output=True, text=True)
    out = proc.stdout + proc.stderr
    problems = [line for line in out.splitlines() if line.strip() and not line.startswith("INFO")]
    if proc.returncode != 0:
        problems.append(f"exit code {proc.returncode}")
    if "No semantic error" not in out or "seems to be compliant" not in out:
        problems.append("no compliance verdict in the output")
    return problems


@pytest.fixture(scope="session", autouse=True)
def user_cache(tmp_path_factory):
    """The user's cache folder (where FMUs are built unless a command is told) is a
    temporary one for the whole session, subprocesses included: tests write only under
    their temporary folders."""
    previous = os.environ.get("XDG_CACHE_HOME")
    os.environ["XDG_CACHE_HOME"] = str(tmp_path_factory.mktemp("user_cache"))
    yield Path(os.environ["XDG_CACHE_HOME"])
    if previous is None:
        del os.environ["XDG_CACHE_HOME"]
    else:
        os.environ["XDG_CACHE_HOME"] = previous


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fmus")


@pytest.fixture(scope="session")
def build(fmu_dir):
    """build(model, modes=2, actuators=None, sensors=4, fmi_version="2.0", standalone=False)
    -> path, cached per configuration."""
    cache = {}

    def _build(model: str, modes: int = 2, actuators: int | None = None, sensors: int = 4, fmi_version="2.0",
               standalone: bool = False):
        options = BuildOptions(modes, actuators or modes, sensors, fmi_version=fmi_version, standalone=standalone)
        key = (model, options)
        if key not in cache:
            suffix = ("_fmi3" if fmi_version == "3.0" else "") + ("_standalone" if standalone else "")
            path = build_fmu(model, options, fmu_dir / f"{model}_N{modes}_K{options.actuators}_S{sensors}{suffix}.fmu")
            assert validate_fmu(str(path)) == [], f"fmpy.validation: {path.name}"
            if fmi_version == "2.0":  # fmutool checks FMI 2.0 only
                assert fmutool_problems(path) == [], f"fmutool: {path.name}"
            cache[key] = path
        return cache[key]

    return _build


@pytest.fixture(scope="session")
def plant_fmu(build):
    return build("RijkePlant")


@pytest.fixture(scope="session")
def controller_fmu(build):
    return build("LearningController")


@pytest.fixture(scope="session")
def third_party(tmp_path_factory) -> dict[str, Path]:
    """Plain pythonfmu FMUs the project did not write (tests/third_party), by model name."""
    from pythonfmu.builder import FmuBuilder

    out = tmp_path_factory.mktemp("third_party")
    return {path.stem: FmuBuilder.build_FMU(path, dest=out) for path in sorted(paths.THIRD_PARTY.glob("*.py"))}


SHARED_TOOLS = paths.SHARED_TOOLS
"""Build scripts of third-party FMI tools, beside the repository in CI (not in a user's clone)."""


def third_party_tool(tmp_path_factory, variable: str, script: str, name: str) -> Path:
    """The executable ``$variable`` names, or the one ``shared/tools/<script>`` builds;
    skip, saying why, where there is neither."""
    given = os.environ.get(variable)
    if given:
        return Path(given)
    build_script = SHARED_TOOLS / script
    if not build_script.is_file():
        pytest.skip(f"{name} is not built and {build_script} (shipped beside the repository for CI) is absent; "
                    f"set {variable} to a {name} executable to run this test")
    exe = tmp_path_factory.mktemp(name) / name
    # built as CI builds them, before the virtual environment exists: its bin/ holds the
    # cmake of fmpy's cmake package (CMake 4), which no longer configures the tools'
    # CMake files; the machine's cmake (or the one the script installs) does
    env = dict(os.environ)
    if sys.prefix != sys.base_prefix:  # in a virtual environment: its bin/ off PATH
        venv_bin = Path(sys.executable).parent
        env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep) if p and Path(p) != venv_bin)
    subprocess.run(["bash", str(build_script), str(exe)], check=True, capture_output=True, timeout=1200, env=env)
    return exe


@pytest.fixture(scope="session")
def fmusim(tmp_path_factory) -> Path:
    """fmusim (Reference-FMUs 0.0.39), a third-party C FMI host."""
    return third_party_tool(tmp_path_factory, "FMUSIM", "build-fmusim", "fmusim")


@pytest.fixture(scope="session")
def fmucheck(tmp_path_factory) -> Path:
    """The FMI Compliance Checker (modelica-tools' fmuCheck), a third-party C checker."""
    return third_party_tool(tmp_path_factory, "FMUCHECK", "build-fmucheck", "fmuCheck.linux64")


@pytest.fixture(scope="session")
def omsimulator(tmp_path_factory) -> Path:
    """OpenModelica's OMSimulator (CLI): ``$OMSIMULATOR``, or the one
    ``shared/tools/build-omsimulator`` builds into its cache folder (about 7 minutes the
    first time, at once after that)."""
    given = os.environ.get("OMSIMULATOR")
    if given:
        return Path(given)
    script = SHARED_TOOLS / "build-omsimulator"
    if not script.is_file():
        pytest.skip(f"OMSimulator is not built and {script} (shipped beside the repository for CI) is absent; "
                    "set OMSIMULATOR to an OMSimulator executable to run this test")
    done = subprocess.run(["bash", str(script)], check=True, capture_output=True, text=True, timeout=3600)
    return Path(done.stdout.strip().splitlines()[-1]) / "bin" / "OMSimulator"


@pytest.fixture(scope="session")
def threaded_host(tmp_path_factory) -> Path:
    """tests/native_host/threaded_host.c compiled: a C host that runs instances of one FMU
    from threads (one thread: a plain C host), passing a percent-encoded resource URI."""
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler (cc) to build the C host")
    import fmpy

    exe = tmp_path_factory.mktemp("threaded") / "threaded_host"
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run([compiler, "-O1", "-g", "-Wall", "-Werror", "-pthread", f"-I{headers}",
                    str(paths.NATIVE_HOST / "threaded_host.c"), "-o", str(exe), "-ldl"],
                   check=True)
    return exe


@pytest.fixture(scope="session")
def pair_host(tmp_path_factory) -> Path:
    """tests/native_host/fmi_host.c compiled: a C master (no Python in its process) that
    co-simulates FMUs from a script (helpers/c_host.py writes one for a scenario)."""
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler (cc) to build the C host")
    import fmpy

    exe = tmp_path_factory.mktemp("native") / "fmi_host"
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run([compiler, "-O1", "-g", "-Wall", "-Werror", f"-I{headers}", str(paths.NATIVE_HOST / "fmi_host.c"),
                    "-o", str(exe), "-ldl"], check=True)
    return exe


@pytest.fixture(scope="session")
def cosim():
    """libcosimpy, an independent master: only the tests that use it skip where it is missing."""
    pytest.importorskip("libcosimpy", reason="libcosimpy (a test dependency: pip install -e '.[test]') is missing")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)  # libcosim logs every step otherwise
    return SimpleNamespace(CosimExecution=CosimExecution, CosimObserver=CosimObserver,
                           CosimLocalSlave=CosimLocalSlave)


INTEROP_FIXTURES = {"fmusim", "fmucheck", "omsimulator", "threaded_host", "pair_host"}
"""Fixtures that bring an FMI tool this project did not write."""


def pytest_collection_modifyitems(items):
    """Every test in tests/interop/, and every test anywhere that uses another tool, is
    marked ``interop`` (CONTRIBUTING.md: the fast subset leaves them out)."""
    for item in items:
        if "interop" in item.path.parts or INTEROP_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.interop)

