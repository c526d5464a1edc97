"""Building a standalone FMU: what goes in is what a run of the FMU loads, the host's
requirements are read correctly from the bundled binaries, and a build that cannot be
made says in one line what is missing."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from rijke_cosim.fmi_adapter.binary import BinaryBuildError, python_library
from rijke_cosim.orchestration import standalone
from rijke_cosim.orchestration.standalone import RuntimeTrace, StandaloneError, glibc_needed, plan_runtime, soname


def test_the_trace_of_a_built_fmu_holds_what_it_imports_and_nothing_of_the_project_outside_it(plant_fmu):
    trace = standalone.trace_runtime(plant_fmu)
    files = {str(p) for p in trace.modules}
    assert any("/numpy/" in f for f in files) and any("/scipy/linalg/" in f for f in files)
    assert any(f.endswith("/encodings/__init__.py") for f in files)  # the interpreter's start-up modules
    assert not any("/rijke_cosim/" in f or "/orchestration/" in f for f in files)  # the FMU ships its own copy
    assert any(p.name.startswith("libpython3") for p in trace.libraries)
    files_in, system = plan_runtime(trace)
    assert not any("/tests/" in key for key in files_in)  # numpy is bundled whole, less its tests
    assert any(key.endswith("numpy/random/__init__.py") for key in files_in)  # ... with what imports lazily
    assert not any(re.match(r"lib(c|m)\.so", p.name) for p in system)  # glibc is the host's


def test_a_module_from_outside_the_interpreter_and_its_environment_is_refused_by_name(tmp_path):
    stray = tmp_path / "elsewhere" / "helper.py"
    stray.parent.mkdir()
    stray.write_text("")
    with pytest.raises(StandaloneError, match=re.escape(str(stray))):
        plan_runtime(RuntimeTrace((stray,), ()))


def test_a_missing_package_fails_the_build_naming_it(plant_fmu, monkeypatch):
    stdlib = sysconfig.get_paths()["stdlib"]
    monkeypatch.setattr(standalone, "_search_path", lambda: [stdlib, f"{stdlib}/lib-dynload"])
    with pytest.raises(StandaloneError, match="No module named 'numpy'"):
        standalone.trace_runtime(plant_fmu)


def test_an_interpreter_without_a_shared_library_is_refused_with_what_to_do(monkeypatch):
    real = sysconfig.get_config_var
    monkeypatch.setattr(sysconfig, "get_config_var", lambda name: 0 if name == "Py_ENABLE_SHARED" else real(name))
    with pytest.raises(BinaryBuildError, match="has no shared library .*--enable-shared"):
        python_library()


@pytest.mark.skipif(shutil.which("readelf") is None, reason="readelf (binutils) is the independent reader here")
def test_the_glibc_and_soname_read_agree_with_readelf():
    library = python_library().resolve()
    dump = subprocess.run(["readelf", "-V", "-d", "-W", str(library)], capture_output=True, text=True,
                          check=True).stdout
    versions = [tuple(map(int, v.split("."))) for v in re.findall(r"Name: GLIBC_(\d+(?:\.\d+)+)", dump)]
    assert glibc_needed([library]) == ".".join(map(str, max(versions)))
    assert soname(library) == re.search(r"\(SONAME\)\s+Library soname: \[(.+?)\]", dump).group(1)
    assert glibc_needed([Path(__file__)]) == "2.2.5"  # not an ELF file: nothing needed


def test_a_standalone_build_is_refused_in_one_line_when_the_interpreter_has_no_shared_library(tmp_path):
    """As the command line says it (exit 2 or 3 with one line on stderr, never a traceback):
    the same error, through a build in a child whose sysconfig says there is none."""
    code = ("import sysconfig, sys; real = sysconfig.get_config_var; "
            "sysconfig.get_config_var = lambda n: 0 if n == 'Py_ENABLE_SHARED' else real(n); "
            "from rijke_cosim.orchestration.cli import program; sys.argv = ['rijke-cosim', 'build', '--standalone', "
            f"'--fmu-dir', {str(tmp_path / 'fmus')!r}]; program()")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode != 0 and "Traceback" not in done.stderr
    assert done.stderr.count("\n") == 1 and "no shared library" in done.stderr, done.stderr
    assert not (tmp_path / "fmus").exists()
