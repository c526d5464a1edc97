"""Lint and type-check the project as CI does: ruff over the tree, mypy over the package.

The import package ``rijke_cosim`` is the repository's root (pyproject.toml's
package-dir), which mypy cannot find through an editable install: the clone is shown to
it under that name, as a link in a temporary folder.

    python tools/check.py            # both
    python tools/check.py ruff       # one of them
    python tools/check.py mypy
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def ruff() -> int:
    return subprocess.run([sys.executable, "-m", "ruff", "check", str(ROOT)]).returncode


def mypy() -> int:
    with tempfile.TemporaryDirectory(prefix="rijke_mypy_") as tmp:
        (Path(tmp) / "rijke_cosim").symlink_to(ROOT, target_is_directory=True)
        return subprocess.run(
            [sys.executable, "-m", "mypy", "--config-file", str(ROOT / "pyproject.toml"),
             "--cache-dir", str(ROOT / ".mypy_cache"), "-p", "rijke_cosim"],
            cwd=tmp).returncode


def main(argv: list[str]) -> int:
    checks = {"ruff": ruff, "mypy": mypy}
    chosen = argv or list(checks)
    unknown = [name for name in chosen if name not in checks]
    if unknown:
        print(f"check.py: unknown check {unknown[0]!r}; the checks: {', '.join(checks)}", file=sys.stderr)
        return 2
    failed = [name for name in chosen if checks[name]() != 0]
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
