"""Where things are, for the tests in any of tests/unit, tests/fmu, tests/interop."""
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1]
ROOT = TESTS.parent
"""The clone (the import package's root, see pyproject.toml)."""
THIRD_PARTY = TESTS / "third_party"
"""Plain pythonfmu FMU sources the project did not write, for the master."""
NATIVE_HOST = TESTS / "native_host"
"""The small C hosts."""
SHARED_TOOLS = ROOT.parent / "shared" / "tools"
"""The build scripts of fmusim, fmuCheck and OMSimulator beside a clone (CI's; absent in a user's)."""
