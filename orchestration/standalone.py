"""Standalone FMUs: an FMU that carries the Python runtime it needs under
``resources/runtime/``, so that a host with no Python on its machine can run it.

What goes in is measured, not guessed: a child of the building interpreter, started
isolated and without ``site``, runs the built FMU through its own binary for a host's
whole life (orchestration/standalone_trace.py) and reports every module it imported and
every shared library it mapped. The runtime is then

- ``lib/libpython3.X.so.1.0``: the interpreter's shared library (debug sections stripped
  where ``strip`` exists);
- ``lib/python3.X/``: the standard-library modules and ``lib-dynload`` extensions the run
  imported (the interpreter's start-up modules among them);
- ``lib/python3.X/site-packages/``: numpy whole (less its tests, headers and typing stubs)
  with ``numpy.libs`` (its OpenBLAS), and of every other package (scipy) only the
  modules and libraries the run loaded, with each distribution's metadata;
- ``MANIFEST.txt``: every file of the runtime, which the binary checks before starting it.

The C library and the other system libraries the runtime maps (libstdc++, libz,
libffi, ...) are not bundled: they are the host's, as for any native FMU. The build reads
the newest glibc symbol version the bundled binaries need and the sonames of the other
system libraries, writes them into ``resources/python_environment.txt`` (which the binary
checks before loading anything) and into ``documentation/standalone.md``; the licences of
what is bundled go to ``documentation/licenses/``.
"""
from __future__ import annotations

import importlib.metadata
import importlib.util
import json
import os
import py_compile
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from ..fmi_adapter.binary import BINARY_FOLDERS, ENVIRONMENT_RECORD, BinaryBuildError, python_library

RUNTIME = "runtime"
"""The bundled runtime's folder under the FMU's resources."""
WHOLE_PACKAGES = ("numpy",)
"""Packages bundled whole, less what the run did not import of SKIPPED_PARTS: numpy
imports submodules lazily."""
SKIPPED_PARTS = re.compile(r"(^|/)(tests|_pyinstaller|typing|doc|include|__pycache__)(/|$)|\.(pyi|pxd|h|a|c)$")
GLIBC_FAMILY = re.compile(r"^(libc|libm|libpthread|libdl|librt|libutil|libresolv|ld-linux[-\w]*)\.so")
"""The C library's own objects: the host's, whatever its version (checked by symbol versions)."""
TRACE_SCRIPT = Path(__file__).with_name("standalone_trace.py")


class StandaloneError(BinaryBuildError):
    """The runtime cannot be bundled (a missing shared library or package, a failed trace)."""


@dataclass(frozen=True)
class RuntimeTrace:
    """What one run of the FMU loaded: module files and mapped shared libraries."""

    modules: tuple[Path, ...]
    libraries: tuple[Path, ...]


@dataclass(frozen=True)
class RuntimeReport:
    """What a standalone build put in, for the build's output and the FMU's documentation."""

    files: int
    runtime_bytes: int
    glibc: str
    system_libraries: tuple[str, ...]
    packages: tuple[tuple[str, str], ...]  # (distribution, version)


def trace_runtime(fmu: Path) -> RuntimeTrace:
    """Run the built (normal) FMU once through its binary in an isolated child interpreter
    and return what it loaded."""
    from fmpy import extract, read_model_description

    description = read_model_description(str(fmu))
    with tempfile.TemporaryDirectory(prefix="rijke_trace_") as tmp:
        unzipped = Path(extract(str(fmu), tmp))
        job = {"unzipped": str(unzipped), "model": description.coSimulation.modelIdentifier,
               "token": description.guid or description.instantiationToken,
               "fmi_version": description.fmiVersion, "path": _search_path()}
        done = subprocess.run([sys.executable, "-I", "-S", str(TRACE_SCRIPT), json.dumps(job)],
                              capture_output=True, text=True, timeout=600)
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["no message"])[-1]
            raise StandaloneError(f"running {fmu.name} to find what it imports failed: {last}")
        report = json.loads(done.stdout)
    inside = (str(unzipped), str(TRACE_SCRIPT))
    return RuntimeTrace(*(tuple(Path(p) for p in report[kind] if not p.startswith(inside))
                          for kind in ("modules", "libraries")))


def _search_path() -> list[str]:
    """The interpreter's standard library and this environment's packages: not this
    process's sys.path, which holds whatever was put there (a Python host puts the
    resources of every FMU it loaded)."""
    paths = sysconfig.get_paths()
    folders = [paths["stdlib"], paths["platstdlib"], sysconfig.get_config_var("DESTSHARED") or "",
               *map(str, _site_folders())]
    return list(dict.fromkeys(f for f in folders if Path(f).is_dir()))


def _site_folders() -> list[Path]:
    paths = sysconfig.get_paths()
    return sorted({Path(paths["purelib"]).resolve(), Path(paths["platlib"]).resolve()})


def _stdlib() -> Path:
    return Path(sysconfig.get_paths()["stdlib"]).resolve()


def _python_tag() -> str:
    return f"python{sys.version_info.major}.{sys.version_info.minor}"


def plan_runtime(trace: RuntimeTrace) -> tuple[dict[str, Path], list[Path]]:
    """(destination under runtime/ -> source file, system libraries the runtime needs)."""
    stdlib, sites, libpython = _stdlib(), _site_folders(), python_library().resolve()
    files: dict[str, Path] = {f"lib/{libpython.name}": libpython}
    system, whole = [], set()
    for path in (*trace.modules, *trace.libraries):
        path = path.resolve()
        site = next((s for s in sites if path.is_relative_to(s)), None)
        if path == libpython:
            continue
        if path.is_relative_to(stdlib):
            files[f"lib/{_python_tag()}/{path.relative_to(stdlib).as_posix()}"] = path
        elif site is not None:
            relative = path.relative_to(site).as_posix()
            files[f"lib/{_python_tag()}/site-packages/{relative}"] = path
            top = relative.split("/")[0].removesuffix(".libs")
            if top in WHOLE_PACKAGES:
                whole.add((site, top))
        elif path.suffix != ".py" and ".so" in path.name:
            system.append(path)
        else:
            raise StandaloneError(f"the FMU imports {path}, which is neither in the standard library of "
                                  f"{sys.base_prefix} nor in this environment's packages; install it there")
    for site, top in sorted(whole):
        for folder in (site / top, site / f"{top}.libs"):
            for source in sorted(folder.rglob("*")) if folder.is_dir() else ():
                relative = source.relative_to(site).as_posix()
                if source.is_file() and not SKIPPED_PARTS.search(relative):
                    files[f"lib/{_python_tag()}/site-packages/{relative}"] = source
    for site, relative in _distribution_files(files):
        files[f"lib/{_python_tag()}/site-packages/{relative}"] = site / relative
    return files, [p for p in system if not GLIBC_FAMILY.match(p.name)]


def _distribution_files(files: dict[str, Path]) -> list[tuple[Path, str]]:
    """The .dist-info files of every distribution bundled (importlib.metadata reads them)."""
    prefix = f"lib/{_python_tag()}/site-packages/"
    tops = {key[len(prefix):].split("/")[0].split(".")[0] for key in files if key.startswith(prefix)}
    names = {d for top in tops for d in importlib.metadata.packages_distributions().get(top, [])}
    found = []
    for name in sorted(names):
        dist = importlib.metadata.distribution(name)
        root = Path(str(dist.locate_file(""))).resolve()
        found += [(root, str(f)) for f in dist.files or [] if ".dist-info/" in str(f) and (root / str(f)).is_file()]
    return found


def _distributions(files: dict[str, Path]) -> list[tuple[str, str]]:
    seen = {}
    for key in files:
        match = re.search(r"site-packages/([^/]+)-([^/-]+)\.dist-info/METADATA$", key)
        if match:
            seen[match.group(1)] = match.group(2)
    return sorted(seen.items())


def glibc_needed(paths: Iterable[Path]) -> str:
    """The newest GLIBC_x.y symbol version any of these ELF files needs ("2.17" ...)."""
    from elftools.elf.elffile import ELFFile
    from elftools.elf.gnuversions import GNUVerNeedSection

    newest: tuple[int, ...] = (2, 2, 5)  # the oldest x86_64 symbol version
    for path in paths:
        with open(path, "rb") as stream:
            if stream.read(4) != b"\x7fELF":
                continue
            stream.seek(0)
            for section in ELFFile(stream).iter_sections():
                if isinstance(section, GNUVerNeedSection):
                    for _, auxiliaries in section.iter_versions():
                        for aux in auxiliaries:
                            match = re.fullmatch(r"GLIBC_(\d+(?:\.\d+)+)", aux.name)
                            if match:
                                newest = max(newest, tuple(map(int, match.group(1).split("."))))
    return ".".join(map(str, newest))


def soname(path: Path) -> str:
    """The DT_SONAME of a shared library, else its file name."""
    from elftools.elf.dynamic import DynamicSection
    from elftools.elf.elffile import ELFFile

    with open(path, "rb") as stream:
        for section in ELFFile(stream).iter_sections():
            if isinstance(section, DynamicSection):
                for tag in section.iter_tags():
                    if tag.entry.d_tag == "DT_SONAME":
                        return str(tag.soname)  # type: ignore[attr-defined]  # pyelftools sets it per tag
    return path.name


def _copy(source: Path, target: Path, strip: str | None) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    if strip and ".so" in source.name and source.is_relative_to(Path(sys.base_prefix).resolve()):
        # the interpreter's own libraries carry debug sections where it was built from source
        if subprocess.run([strip, "--strip-debug", "-o", str(target), str(source)],
                          capture_output=True).returncode == 0:
            return
    shutil.copyfile(source, target)


def _compile(root: Path) -> None:
    """Bytecode beside every bundled source, trusted without checking: the runtime's files
    never change, and an FMU unpacked afresh would otherwise compile them at every start."""
    for source in sorted(root.rglob("*.py")):
        py_compile.compile(str(source), importlib.util.cache_from_source(str(source)), dfile=source.name,
                           doraise=True, invalidation_mode=py_compile.PycInvalidationMode.UNCHECKED_HASH)


def _licenses(files: dict[str, Path]) -> dict[str, Path]:
    """documentation/licenses/<name> -> the licence file of CPython and of each bundled distribution."""
    found = {"CPython-LICENSE.txt": _stdlib() / "LICENSE.txt"}
    for key, source in files.items():
        match = re.search(r"site-packages/([^/]+)-[^/-]+\.dist-info/(?:licenses/)?(.*(LICEN[CS]E|COPYING)[^/]*)$", key)
        if match:
            found[f"{match.group(1)}-{match.group(2).replace('/', '-')}"] = source
    missing = [name for name, path in found.items() if not path.is_file()]
    if missing:
        raise StandaloneError(f"the licence files {', '.join(missing)} are missing from this Python installation")
    return found


def bundle_runtime(fmu: Path, fmi_version: str) -> RuntimeReport:
    """Put the runtime the FMU needs into ``fmu`` (rewrites the zip)."""
    files, system = plan_runtime(trace_runtime(fmu))
    missing = [str(p) for p in files.values() if not p.is_file()]
    if missing:
        raise StandaloneError(f"files of the runtime are missing: {', '.join(missing[:5])}")
    strip = shutil.which("strip")
    with tempfile.TemporaryDirectory(prefix="rijke_runtime_") as tmp:
        root = Path(tmp) / RUNTIME
        for key, source in files.items():
            _copy(source, root / key, strip)
        _compile(root)
        listed = sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())
        (root / "MANIFEST.txt").write_text("".join(f"{name}\n" for name in listed))
        with zipfile.ZipFile(fmu) as z:
            binaries = [n for n in z.namelist() if n.startswith(f"binaries/{BINARY_FOLDERS[fmi_version]}/")]
            z.extractall(tmp, binaries)
        elves = [p for p in root.rglob("*") if p.is_file() and ".so" in p.name] + [Path(tmp) / n for n in binaries]
        report = RuntimeReport(len(listed) + 1, sum(p.stat().st_size for p in root.rglob("*") if p.is_file()),
                               glibc_needed(elves), tuple(sorted({soname(p) for p in system})),
                               tuple(_distributions(files)))
        _rewrite(fmu, root, report, _licenses(files), f"lib/{python_library().resolve().name}")
    return report


def environment_record(report: RuntimeReport, library: str) -> str:
    """resources/python_environment.txt of a standalone FMU: the bundled runtime and what
    the host must have, both checked by the binary before it loads anything."""
    return (
        "# This FMU carries its Python runtime (resources/runtime); the binary starts it,\n"
        "# isolated from the host's environment, in hosts that run no Python of their own.\n"
        f"version = {sys.version_info.major}.{sys.version_info.minor}\n"
        f"runtime = {RUNTIME}\n"
        f"library = {RUNTIME}/{library}\n"
        f"glibc = {report.glibc}\n"
        f"system = {' '.join(report.system_libraries)}\n"
    )


def documentation(report: RuntimeReport) -> str:
    """documentation/standalone.md: what the FMU carries and what a host needs."""
    packages = "\n".join(f"- {name} {version}" for name, version in report.packages)
    return f"""# The Python runtime this FMU carries

This FMU runs in hosts with no Python: `resources/{RUNTIME}/` holds CPython {sys.version.split()[0]}'s
shared library, the part of its standard library the FMU imports, and these packages:

{packages}

({report.files} files, {report.runtime_bytes / 1e6:.1f} MB unpacked). The binary starts this runtime isolated
from the host's environment (PYTHONHOME, PYTHONPATH and the like are ignored) when no Python runs
in the host's process. In a host that runs Python (fmpy, libcosimpy) the FMU runs in that
interpreter, which must be Python {sys.version_info.major}.{sys.version_info.minor} and have numpy and scipy.

What the host must have (checked before anything is loaded; a host without them gets an
error naming what is missing):

- Linux x86_64 with glibc {report.glibc} or newer;
- the system libraries {', '.join(report.system_libraries) or '(none)'}.

The licences of what is bundled are in `documentation/licenses/`.
"""


def _rewrite(fmu: Path, root: Path, report: RuntimeReport, licenses: dict[str, Path], library: str) -> None:
    rebuilt = fmu.with_name(fmu.name + ".standalone")
    try:
        with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(rebuilt, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as dst:
            for item in src.infolist():
                if item.filename != f"resources/{ENVIRONMENT_RECORD}":
                    dst.writestr(item, src.read(item.filename))
            dst.writestr(f"resources/{ENVIRONMENT_RECORD}", environment_record(report, library))
            dst.writestr("documentation/standalone.md", documentation(report))
            for name, source in licenses.items():
                dst.write(source, f"documentation/licenses/{name}")
            for path in sorted(root.rglob("*")):
                if path.is_file():
                    info = zipfile.ZipInfo.from_file(path, f"resources/{RUNTIME}/{path.relative_to(root).as_posix()}")
                    info.compress_type = zipfile.ZIP_DEFLATED
                    with open(path, "rb") as data:
                        dst.writestr(info, data.read(), compresslevel=9)
        os.replace(rebuilt, fmu)
    finally:
        rebuilt.unlink(missing_ok=True)


def host_needs(fmu: Path) -> str:
    """What a host needs to run a standalone FMU, as its environment record says."""
    with zipfile.ZipFile(fmu) as z:
        record = z.read(f"resources/{ENVIRONMENT_RECORD}").decode()
    values = dict(line.split(" = ", 1) for line in record.splitlines() if " = " in line and not line.startswith("#"))
    return f"needs Linux x86_64 with glibc >= {values['glibc']} and {values['system'] or 'no other libraries'}"
