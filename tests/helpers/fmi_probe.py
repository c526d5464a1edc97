"""Raw FMI 2.0 calls on one or two FMUs, in a subprocess: a crash shows as a signal.

``run_probe(code, fmus)`` runs ``code`` after a prelude in which ``fmus`` (name -> path)
are instantiated with logging on; the code ends with ``report(...)``, whose keyword
arguments come back as a dict (plus ``messages``: every logged text, unescaped as a
printf-formatting host would show it, and ``returncode``).

Prelude names: ``probes[name]`` (a ``Probe``: tests/helpers/fmu_helpers.py's LoadedFMU with raw
calls and FMU-state bytes), ``probe`` (the first), ``report``.
"""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

from . import paths

PRELUDE = r'''
import ctypes, json, sys
sys.path.insert(0, TESTS)
from fmpy.fmi2 import fmi2Boolean, fmi2FMUstate, fmi2Integer, fmi2Real, fmi2String, fmi2ValueReference
from helpers.fmu_helpers import LoadedFMU

class Probe(LoadedFMU):
    def raw(self, function, *args):
        """The status of one FMI call, never an exception."""
        return int(getattr(self.fmu.dll, function)(self.fmu.component, *args))

    def refs(self, *names):
        return (fmi2ValueReference * len(names))(*[self.vr[n] if isinstance(n, str) else n for n in names])

    def set_string(self, name, text):
        return self.raw("fmi2SetString", self.refs(name), 1, (fmi2String * 1)(text.encode()))

    def step(self, t, h):
        return self.raw("fmi2DoStep", fmi2Real(t), fmi2Real(h), 1)

    def state_bytes(self):
        """The serialised FMU state: equal bytes, equal state."""
        state = fmi2FMUstate()
        assert self.raw("fmi2GetFMUstate", ctypes.byref(state)) == 0
        size = ctypes.c_size_t()
        assert self.raw("fmi2SerializedFMUstateSize", state, ctypes.byref(size)) == 0
        data = (ctypes.c_char * size.value)()
        assert self.raw("fmi2SerializeFMUstate", state, data, size) == 0
        assert self.raw("fmi2FreeFMUstate", ctypes.byref(state)) == 0
        return bytes(data)

    def deserialize(self, data):
        state = fmi2FMUstate()
        buffer = (ctypes.c_char * len(data)).from_buffer_copy(data)
        status = self.raw("fmi2DeSerializeFMUstate", buffer, len(data), ctypes.byref(state))
        return status, state

probes = {name: Probe(path) for name, path in json.loads(sys.argv[1]).items()}
probe = next(iter(probes.values()))

def report(**values):
    # the messages as a printf-formatting host shows them
    messages = [m.replace("%%", "%") for p in probes.values() for _, m in p.messages]
    print(json.dumps({**values, "messages": messages}))
    sys.stdout.flush()
'''


def run_probe(code: str, fmus: dict[str, Path], timeout: float = 120) -> dict:
    """Run ``code`` after the prelude in a fresh Python process (see the module docstring)."""
    proc = subprocess.run(
        [sys.executable, "-c", f"TESTS = {str(paths.TESTS)!r}\n" + PRELUDE + textwrap.dedent(code),
         json.dumps({k: str(v) for k, v in fmus.items()})],
        capture_output=True, text=True, timeout=timeout,
    )
    lines = [line for line in proc.stdout.splitlines() if line.startswith("{")]
    result = json.loads(lines[-1]) if lines else {}
    result["returncode"] = proc.returncode
    result["stderr"] = proc.stderr
    return result
