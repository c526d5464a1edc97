"""Compile ``status_shim.c`` and put it into a pythonfmu FMU as its linux64 binary.

See status_shim.c for why. Needs a C compiler (``cc``) at build time; the FMU itself
then needs nothing more than a pythonfmu FMU does.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

import fmpy

from .slave import STATUS_VALUE_REFERENCE

SHIM_SOURCE = Path(__file__).with_name("status_shim.c")
REAL_LIBRARY = "pythonfmu-export.so"


class ShimBuildError(RuntimeError):
    """The C compiler is missing or failed."""


def compile_status_shim(output: Path, status_vr: int = STATUS_VALUE_REFERENCE) -> Path:
    """Compile the shim to the shared library ``output`` (Linux)."""
    compiler = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not compiler:
        raise ShimBuildError("no C compiler found (set CC or install gcc); it is needed to build the FMUs")
    headers = Path(fmpy.__file__).parent / "c-code"
    cmd = [
        compiler, "-shared", "-fPIC", "-O2", "-Wall",
        f"-DSTATUS_VR={int(status_vr)}", f'-DREAL_LIBRARY="{REAL_LIBRARY}"',
        f"-I{headers}", str(SHIM_SOURCE), "-o", str(output), "-ldl",
    ]
    result = subprocess.run(cmd, capture_output=True, text=True)
    if result.returncode != 0:
        raise ShimBuildError(f"compiling {SHIM_SOURCE.name} failed:\n{result.stderr.strip()}")
    return output


def install_status_shim(fmu: Path, model_identifier: str) -> None:
    """Replace binaries/linux64/<id>.so of a pythonfmu FMU by the shim, keeping
    pythonfmu's binary beside it as pythonfmu-export.so (rewrites the zip)."""
    binary = f"binaries/linux64/{model_identifier}.so"
    with tempfile.TemporaryDirectory(prefix="rijke_shim_") as tmp:
        shim = compile_status_shim(Path(tmp) / "shim.so")
        rebuilt = Path(tmp) / fmu.name
        with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(rebuilt, "w", zipfile.ZIP_DEFLATED) as dst:
            names = src.namelist()
            if binary not in names:
                raise ShimBuildError(f"{fmu} has no {binary}")
            for item in src.infolist():
                data = src.read(item.filename)
                if item.filename == binary:
                    dst.writestr(f"binaries/linux64/{REAL_LIBRARY}", data)
                    dst.write(shim, binary)
                else:
                    dst.writestr(item, data)
        shutil.move(rebuilt, fmu)
