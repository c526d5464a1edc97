"""Run a command as on a machine with no Python: in a private mount namespace
(``unshare -m``, as root) where every Python installation is hidden (an empty tmpfs over
each interpreter prefix, standard library and virtual environment; an empty file with no
permissions over each ``python3*`` executable and ``libpython3*`` library) and with an
empty environment but ``PATH=/usr/bin:/bin``."""
from __future__ import annotations

import glob
import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

SYSTEM_PREFIXES = ("/", "/usr", "/usr/local")


def hidden_folders() -> list[str]:
    """Every folder that holds a Python installation of this machine."""
    folders = set(glob.glob("/usr/lib/python3*") + glob.glob("/usr/local/lib/python3*"))
    folders.add(sysconfig.get_paths()["stdlib"])
    for prefix in (sys.base_prefix, sys.prefix, os.environ.get("PYENV_ROOT", "")):
        if prefix and os.path.realpath(prefix) not in SYSTEM_PREFIXES:
            folders.add(os.path.realpath(prefix))
    folders = {f for f in folders if os.path.isdir(f)}
    return sorted(f for f in folders if not any(_inside(f, other) for other in folders if other != f))


def _inside(path: str, folder: str) -> bool:
    return path.startswith(folder.rstrip("/") + "/")


def hidden_files() -> list[str]:
    """Every Python executable and shared library outside the hidden folders."""
    patterns = [f"{folder}/{name}" for folder in ("/usr/bin", "/bin", "/usr/local/bin") for name in ("python3*",)]
    patterns += [f"{folder}/libpython3*" for folder in ("/usr/lib", "/usr/lib/x86_64-linux-gnu", "/usr/local/lib",
                                                         "/lib/x86_64-linux-gnu")]
    folders = hidden_folders()
    return sorted({os.path.realpath(f) for pattern in patterns for f in glob.glob(pattern)
                   if os.path.isfile(os.path.realpath(f))
                   and not any(_inside(os.path.realpath(f), folder) for folder in folders)})


def why_not() -> str | None:
    """Why commands cannot run without Python here (None if they can)."""
    if shutil.which("unshare") is None:
        return "unshare (util-linux) is not installed"
    if os.geteuid() != 0:
        return "hiding every Python needs a private mount namespace, which needs root (CI runs as root)"
    probe = subprocess.run(["unshare", "-m", "true"], capture_output=True, text=True)
    if probe.returncode != 0:
        return f"mount namespaces are not allowed here: {probe.stderr.strip()}"
    return None


def run_without_python(command: list[str], empty: Path, timeout: float = 600,
                       **kwargs) -> subprocess.CompletedProcess:
    """``command`` with every Python hidden; ``empty`` is a file this may create (the
    empty, unreadable file mounted over executables and libraries)."""
    empty.write_bytes(b"")
    empty.chmod(0)
    mounts = ["mount --make-rprivate /"]
    mounts += [f"mount -t tmpfs -o size=1m,mode=000 none {shlex.quote(f)}" for f in hidden_folders()]
    mounts += [f"mount --bind {shlex.quote(str(empty))} {shlex.quote(f)}" for f in hidden_files()]
    script = " && ".join(mounts) + ' && exec env -i PATH=/usr/bin:/bin "$@"'
    return subprocess.run(["unshare", "-m", "sh", "-c", script, "sh", *command], capture_output=True, text=True,
                          timeout=timeout, **kwargs)
