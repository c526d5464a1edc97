"""Build the project's FMUs: FMI 2.0 with pythonfmu (the default), FMI 3.0 with pythonfmu3,
from the same model classes.

Each FMU ships the packages it needs (plant, controller, fmi_adapter) under one parent
package named after a hash of their sources, ``rijke_<hash>`` (their imports among
themselves are relative, so they run there unchanged); the slave script's module
is ``rijke_<model>_<hash>``. pythonfmu FMUs share ``sys.modules`` within a process, so
FMUs built from different sources can never pick up each other's code, and FMUs built
from the same sources share identical modules. N, K and S go into
``resources/rijke_build.json``, read by the slave at instantiation.

FMUs are rebuilt when missing or stale (other sources or other options), under a lock
on their folder, so that runs started together neither build twice nor read an FMU
another run is replacing.
"""
from __future__ import annotations

import ast
import contextlib
import fcntl
import functools
import hashlib
import importlib
import importlib.metadata
import importlib.util
import json
import os
import py_compile
import shutil
import sys
import tempfile
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path

import pythonfmu
from pythonfmu.builder import FmuBuilder

from ..fmi_adapter.binary import BinaryBuildError, install_binary
from ..fmi_adapter.build_config import BUILD_CONFIG
from .config.choices import FMI_VERSIONS
from .config.scenario import Scenario
from .cosim.errors import EXIT_FAILED, CosimError

PACKAGE = "rijke_cosim"
SHIPPED_PACKAGES = ("plant", "controller", "fmi_adapter")
"""Subpackages of rijke_cosim that the FMUs ship (orchestration stays out)."""


def default_fmu_dir() -> Path:
    """Where FMUs are built and found unless a command is told (``--fmu-dir``): the
    user's cache folder by the platform's convention (``$XDG_CACHE_HOME`` or
    ``~/.cache/rijke-cosim`` on Linux), one folder per Python environment, since an FMU
    records the interpreter that built it (``fmus/<tag>-<hash of sys.prefix>``). Never the
    current folder: a command run from anywhere leaves nothing there but what it was
    asked to write."""
    from platformdirs import user_cache_path

    environment = hashlib.sha256(str(Path(sys.prefix).resolve()).encode()).hexdigest()[:10]
    return user_cache_path("rijke-cosim", appauthor=False) / "fmus" / f"{sys.implementation.cache_tag}-{environment}"


def package_dir(package: str) -> Path:
    """Where the sources of ``rijke_cosim.<package>`` are (a clone or site-packages)."""
    return Path(str(importlib.import_module(f"{PACKAGE}.{package}").__file__)).resolve().parent


@dataclass(frozen=True)
class ModelRecipe:
    """What one FMU is made of: its slave script and class (= model identifier)."""

    model_identifier: str
    package: str  # the package holding the slave script
    script: str  # the slave script's file name in that package
    short_name: str


RECIPES = {
    "RijkePlant": ModelRecipe("RijkePlant", "plant", "fmu.py", "plant"),
    "LearningController": ModelRecipe("LearningController", "controller", "fmu.py", "controller"),
    "FixedGainController": ModelRecipe("FixedGainController", "controller", "fmu.py", "fixed_gain"),
    "LqrController": ModelRecipe("LqrController", "controller", "fmu.py", "lqr"),
}
"""The built-in models by name: config/choices.py's MODEL_NAMES (tests/unit/test_layers.py
checks that the two agree)."""


@dataclass(frozen=True)
class BuildOptions:
    """Build-time sizes: N modes, K actuators, S sensors; and optionally start values
    (``defaults``: (parameter, value) pairs) baked into the FMU, for hosts that do not set
    parameters (an .ssp for fmpy's runner, which cannot set String parameters)."""

    modes: int = 2
    actuators: int = 2
    sensors: int = 4
    defaults: tuple[tuple[str, object], ...] = ()
    fmi_version: str = "2.0"
    standalone: bool = False  # carry the Python runtime (orchestration/standalone.py)

    def validate(self) -> None:
        if self.fmi_version not in FMI_VERSIONS:
            raise ValueError(f"--fmi-version must be one of {', '.join(FMI_VERSIONS)}, got {self.fmi_version!r}")
        for name in ("modes", "actuators", "sensors"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"--{name} must be an integer >= 1, got {value!r}")
        if self.sensors < self.modes:
            raise ValueError(f"--sensors must be >= --modes = {self.modes} (S >= N), got {self.sensors}")


class BuildError(CosimError, RuntimeError):
    """An FMU could not be built."""

    exit_code = EXIT_FAILED
    label = "build failed"


def _source_files() -> list[tuple[str, str, str]]:
    """(package, path within it with '/', full path) of every shipped source file, in a
    fixed order. With os.walk and strings: a sweep asks at every run (through
    source_hash), and the same walk with Path objects cost three times as much."""
    files = []
    for package in SHIPPED_PACKAGES:
        root = str(package_dir(package))
        found = []
        for folder, folders, names in os.walk(root):
            folders[:] = [f for f in folders if f != "__pycache__"]
            found += [os.path.join(folder, n) for n in names if n.endswith((".py", ".c", ".h"))]
        files += sorted((package, path[len(root) + 1:].replace(os.sep, "/"), path) for path in found)
    return files


def _library_versions() -> str:
    try:
        pythonfmu3 = importlib.metadata.version("pythonfmu3")
    except importlib.metadata.PackageNotFoundError:
        pythonfmu3 = "absent"
    return f"pythonfmu {pythonfmu.__version__}, pythonfmu3 {pythonfmu3}"


def source_hash() -> str:
    """A hash of every shipped source file and the versions of pythonfmu and pythonfmu3
    (12 hex digits). Computed again only when a file's size or modification time changed
    (a sweep asks for it at every run)."""
    files = []
    for package, relative, path in _source_files():
        status = os.stat(path)
        files.append((package, relative, status.st_mtime_ns, status.st_size))
    return _hash_of(tuple(files), tuple(str(package_dir(p)) for p in SHIPPED_PACKAGES))


@functools.lru_cache(maxsize=4)
def _hash_of(files: tuple, roots: tuple) -> str:
    digest = hashlib.sha256(_library_versions().encode())
    folders = dict(zip(SHIPPED_PACKAGES, map(Path, roots), strict=True))
    for package, relative, _, _ in files:
        digest.update(f"{package}/{relative}".encode())
        digest.update((folders[package] / relative).read_bytes())
    return digest.hexdigest()[:12]


def check_relocatable(source: str, filename: str = "<source>") -> None:
    """Refuse shipped code that imports the project by its installed name: inside an FMU
    it must import its own copy, through relative imports (``from ..plant import x``)."""
    for node in ast.walk(ast.parse(source, filename)):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
            [node.module or ""] if isinstance(node, ast.ImportFrom) and node.level == 0 else [])
        for name in names:
            if name.split(".")[0] in (PACKAGE, *SHIPPED_PACKAGES, "orchestration"):
                raise BuildError(f"{filename}:{getattr(node, 'lineno', '?')}: code shipped in an FMU imports {name!r}; "
                                 "import the project's modules relatively (from ..plant import ...)")


# pythonfmu 0.7 finds the model class by running this script again for every instance
# (in the module's own globals) and picking the class whose MRO reaches Fmi2Slave
# deepest. It keeps a reference to everything it inspects (a full adapter script: a new
# class and its functions per instance) and releases one reference to the
# globals that it never took (the namespace is freed after a few instances, and the
# process crashes). So the script only fetches the slave class, made once per process
# by fmi2_slave (no new class per run), and holds one more reference to its globals
# each time it runs.
# FMUs built from the same sources share their modules in a process; the first FMU that
# loaded them may come from a folder that its host has deleted since (fmpy's
# simulate_fmu does), so the script first lets those packages look in its own copy too.
ENTRY_POINT = '''"""pythonfmu entry point of {model}, generated by rijke-cosim's builder.

The model lives in {module}; orchestration/build.py says why this file is so small.
"""
import os as _os
import sys as _sys

for _name in [n for n in _sys.modules if n == "{prefix}" or n.startswith("{prefix}.")]:
    _paths = getattr(_sys.modules[_name], "__path__", None)
    _folder = _os.path.join(_os.path.dirname(_os.path.abspath(__file__)), *_name.split("."))
    if _paths is not None and _folder not in _paths:
        _paths.append(_folder)

from {prefix}.fmi_adapter.fmi2 import fmi2_slave as _fmi2_slave  # noqa: E402
from {module} import {model} as _model  # noqa: E402

{model} = _fmi2_slave(_model)  # the class pythonfmu instantiates: the model and the FMI 2.0 glue

globals().setdefault("_references_released_by_pythonfmu", []).append(globals())
'''

# pythonfmu3 imports this script once per process and finds the slave class by reading
# its text for "class X(... Fmi3Slave ...):", so the class is defined here.
ENTRY_POINT_FMI3 = '''"""pythonfmu3 entry point of {model}, generated by rijke-cosim's builder.

The model lives in {module}, the FMI 3.0 glue in {prefix}.fmi_adapter.fmi3.
"""
import os as _os
import sys as _sys

for _name in [n for n in _sys.modules if n == "{prefix}" or n.startswith("{prefix}.")]:
    _paths = getattr(_sys.modules[_name], "__path__", None)
    _folder = _os.path.join(_os.path.dirname(_os.path.abspath(__file__)), *_name.split("."))
    if _paths is not None and _folder not in _paths:
        _paths.append(_folder)

from pythonfmu3 import Fmi3Slave  # noqa: E402
from {prefix}.fmi_adapter.fmi3 import Fmi3Glue  # noqa: E402
from {module} import {model} as _model  # noqa: E402


class {model}(_model, Fmi3Glue, Fmi3Slave):
    """{model} as an FMI 3.0 co-simulation slave: the model and the FMI 3.0 glue."""
'''


def _stage(staging: Path, recipe: ModelRecipe, options: BuildOptions, digest: str) -> tuple[Path, list[Path]]:
    prefix = f"rijke_{digest}"
    package_root = staging / prefix
    package_root.mkdir()
    (package_root / "__init__.py").write_text(f'"""rijke-cosim sources {digest}, shipped inside an FMU."""\n')
    for package, relative, path in _source_files():
        src = Path(path)
        if src.suffix != ".py":  # the binary's C source is compiled, not shipped
            continue
        dst = package_root / package / relative
        dst.parent.mkdir(parents=True, exist_ok=True)
        source = src.read_text()
        check_relocatable(source, str(src))
        dst.write_text(source)
    fmi3 = options.fmi_version == "3.0"
    script = staging / f"rijke_{recipe.short_name}{'3' if fmi3 else ''}_{digest}.py"  # apart in sys.modules
    script.write_text((ENTRY_POINT_FMI3 if fmi3 else ENTRY_POINT).format(
        model=recipe.model_identifier, module=f"{prefix}.{recipe.package}.{Path(recipe.script).stem}", prefix=prefix,
    ))
    config = staging / BUILD_CONFIG
    config.write_text(json.dumps(_config(options, digest, recipe.model_identifier), indent=1))
    return script, [package_root, config]


def _config(options: BuildOptions, digest: str, model: str) -> dict:
    config = {**asdict(options), "source_hash": digest, "model": model}
    config["defaults"] = {name: value for name, value in options.defaults}
    return config


def fmu_build_info(fmu: Path) -> dict | None:
    """The build configuration recorded in an FMU, or None if it has none."""
    try:
        stat = Path(fmu).stat()
    except OSError:
        return None
    return _build_info(str(Path(fmu).resolve()), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=64)
def _build_info(fmu: str, mtime_ns: int, size: int) -> dict | None:
    try:
        with zipfile.ZipFile(fmu) as z:
            return json.loads(z.read(f"resources/{BUILD_CONFIG}"))
    except (OSError, KeyError, zipfile.BadZipFile, json.JSONDecodeError):
        return None


def is_current(fmu: Path, model: str, options: BuildOptions, digest: str | None = None) -> bool:
    """True if ``fmu`` exists and was built from these sources (whose source_hash() is
    ``digest``, if known) with these options."""
    info = fmu_build_info(fmu)
    expected = _config(options, digest or source_hash(), model)
    return info is not None and all(info.get(k) == v for k, v in expected.items())


def build_fmu(model: str, options: BuildOptions = BuildOptions(), dest: Path | None = None) -> Path:
    """Build one FMU (``model`` is a key of RECIPES) and return its path.

    ``dest`` is the .fmu file to write (default: ``<model>.fmu`` in default_fmu_dir()). Written to a
    temporary file beside it first and renamed into place, so a failed build never
    leaves a half-written FMU and a reader sees the old file or the new one.
    """
    if model not in RECIPES:
        raise BuildError(f"unknown model {model!r}; known: {', '.join(RECIPES)}")
    options.validate()
    recipe = RECIPES[model]
    dest = Path(dest) if dest is not None else default_fmu_dir() / f"{model}.fmu"
    digest = source_hash()
    modules_before = set(sys.modules)
    path_before = list(sys.path)
    with tempfile.TemporaryDirectory(prefix="rijke_build_") as tmp:
        staging = Path(tmp) / "stage"
        staging.mkdir()
        script, project_files = _stage(staging, recipe, options, digest)
        try:
            tmp_fmu = _package(script, Path(tmp), project_files, model, options.fmi_version)
        except Exception as exc:  # the libraries raise bare exceptions; say which model failed
            library = "pythonfmu3" if options.fmi_version == "3.0" else "pythonfmu"
            raise BuildError(f"{library} could not build {model} (FMI {options.fmi_version}): {exc}") from exc
        finally:
            # pythonfmu imported the staged modules into this process: forget them, so
            # that loading the built FMU here imports the FMU's own copy.
            for name in set(sys.modules) - modules_before:
                if name.startswith("rijke_"):
                    del sys.modules[name]
            sys.path[:] = path_before
        try:
            install_binary(tmp_fmu, recipe.model_identifier, options.fmi_version)
        except BinaryBuildError as exc:
            raise BuildError(str(exc)) from exc
        add_bytecode(tmp_fmu)
        if options.standalone:
            from .standalone import bundle_runtime  # only when asked for: it traces a run of the FMU

            try:
                bundle_runtime(tmp_fmu, options.fmi_version)
            except BinaryBuildError as exc:
                raise BuildError(f"{model} (standalone): {exc}") from exc
        dest.parent.mkdir(parents=True, exist_ok=True)  # only now: a failed build leaves no folder
        beside = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
        try:
            shutil.copyfile(tmp_fmu, beside)
            os.replace(beside, dest)  # atomic within one folder
        finally:
            beside.unlink(missing_ok=True)
    return dest


def add_bytecode(fmu: Path) -> None:
    """Add the compiled form of every Python file in the FMU's resources beside it, as
    the interpreter caches it (``__pycache__/<name>.<tag>.pyc``), checked by the
    source's hash, not its time: an FMU is unzipped afresh for every run, so without
    them each instantiation compiled its modules again (half the time of instantiating
    case1's two FMUs). An interpreter of another version ignores
    them and compiles, as does one that finds a source edited since."""
    with zipfile.ZipFile(fmu) as z:
        sources = {name: z.read(name) for name in z.namelist()
                   if name.startswith("resources/") and name.endswith(".py")}
    with (
        tempfile.TemporaryDirectory(prefix="rijke_bytecode_") as tmp,
        zipfile.ZipFile(fmu, "a", zipfile.ZIP_DEFLATED) as z,
    ):
        source, compiled = Path(tmp) / "source.py", Path(tmp) / "compiled.pyc"
        for name, text in sources.items():
            source.write_bytes(text)
            py_compile.compile(str(source), str(compiled), dfile=name, doraise=True,
                               invalidation_mode=py_compile.PycInvalidationMode.CHECKED_HASH)
            z.write(compiled, importlib.util.cache_from_source(name))


def _package(script: Path, tmp: Path, project_files: list[Path], model: str, fmi_version: str) -> Path:
    """The FMU as the library of ``fmi_version`` packages it (before the binary goes in)."""
    if fmi_version == "3.0":
        from pythonfmu3 import FmuBuilder as Fmi3Builder  # only when asked for: FMI 2.0 builds need no pythonfmu3

        # pythonfmu3's options; CoSimulation's other flags are written by fmi_adapter/fmi3.py
        return Fmi3Builder.build_FMU(script, dest=tmp / "fmi3", project_files=project_files,
                                     needsExecutionTool=False, canGetAndSetFMUState=True, canSerializeFMUState=True,
                                     canHandleVariableCommunicationStepSize=True,
                                     canBeInstantiatedOnlyOncePerProcess=False)
    fmu = tmp / f"{model}.fmu"
    FmuBuilder.build_FMU(
        script, dest=fmu, project_files=project_files,
        canGetAndSetFMUstate=True, canSerializeFMUstate=True,
        # the model ships in the FMU; it needs a Python runtime, as it needs libc
        needsExecutionTool=False, canHandleVariableCommunicationStepSize=True,
        canInterpolateInputs=False, canBeInstantiatedOnlyOncePerProcess=False,
    )
    return fmu


@contextmanager
def build_lock(folder: Path) -> Iterator[None]:
    """Hold the FMU folder's build lock: a lock on the folder itself, so that no lock
    file is left behind (released on exit, also when the process dies). A folder this
    call made is removed again if the build leaves it empty (a failed build)."""
    made = not folder.exists()
    folder.mkdir(parents=True, exist_ok=True)
    descriptor = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX)
        yield
    finally:
        os.close(descriptor)  # releases the lock
        if made:
            with contextlib.suppress(OSError):  # not empty (the build succeeded), or gone
                folder.rmdir()


def ensure_fmu(model: str, options: BuildOptions = BuildOptions(), dest: Path | None = None,
               digest: str | None = None) -> Path:
    """Build ``model`` unless an up-to-date FMU is already at ``dest`` (of runs started
    together, one builds under the folder's build lock and the others wait for it; an
    FMU found current needs no lock, since a build renames a whole file into place).
    ``digest``: source_hash(), if known."""
    dest = Path(dest) if dest is not None else default_fmu_dir() / f"{model}.fmu"
    digest = digest or source_hash()
    if not is_current(dest, model, options, digest):
        with build_lock(dest.parent):
            if not is_current(dest, model, options, digest):
                build_fmu(model, options, dest)
    return dest


def fmu_file_name(model: str, options: BuildOptions) -> str:
    """``RijkePlant.fmu`` for the default sizes, ``RijkePlant_N3_K3_S4.fmu`` for others;
    then ``_fmi3`` for FMI 3.0 and ``_standalone`` for an FMU that carries its runtime."""
    default = BuildOptions()
    sizes = (options.modes, options.actuators, options.sensors)
    suffix = "" if sizes == (default.modes, default.actuators, default.sensors) else "_N{}_K{}_S{}".format(*sizes)
    return f"{model}{suffix}{'_fmi3' if options.fmi_version == '3.0' else ''}{'_standalone' * options.standalone}.fmu"


def fmu_paths(scenario: Scenario, fmu_dir: Path | None = None) -> dict[str, Path]:
    """Component -> FMU file; built-in models are built on demand when missing or stale."""
    fmu_dir = Path(fmu_dir) if fmu_dir is not None else default_fmu_dir()
    paths, digest = {}, None
    for name, spec in scenario.components.items():
        if spec.fmu is not None:
            paths[name] = Path(spec.fmu)
        elif spec.model is None:
            raise BuildError(f"component {name}: names neither a model nor an fmu")
        else:
            options = BuildOptions(**scenario.build_options, fmi_version=spec.fmi_version or "2.0")
            digest = digest or source_hash()  # one walk of the sources for every component
            paths[name] = ensure_fmu(spec.model, options, fmu_dir / fmu_file_name(spec.model, options), digest)
    return paths
