"""Raw FMI 3.0 calls on one FMU, in a subprocess: a crash shows as a signal.

``run_probe3(code, fmu)`` runs ``code`` after a prelude in which ``probe`` (a ``Probe3``:
fmpy's FMU3Slave of ``fmu``, instantiated with logging on) is ready; the code ends with
``report(...)``, whose keyword arguments come back as a dict (plus ``messages``: every
logged text, and ``returncode``). FMI 3.0 passes log messages as text, not formats.
"""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

PRELUDE = r'''
import ctypes, json, shutil, sys, tempfile
from fmpy import extract, read_model_description
from fmpy.fmi3 import (FMU3Slave, fmi3Boolean, fmi3Byte, fmi3Float32, fmi3Float64, fmi3FMUState, fmi3Int32,
                       fmi3Int64, fmi3IntermediateUpdateCallback, fmi3LogMessageCallback, fmi3String, fmi3UInt64,
                       fmi3ValueReference)

FMU = sys.argv[1]
messages = []


class Probe3:
    def __init__(self, path, logger=True, token=None):
        self.md = read_model_description(path)
        self.folder = extract(path)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.size = {v.name: int(v.dimensions[0].start) if v.dimensions else 1 for v in self.md.modelVariables}
        self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=self.folder,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="probe")
        self.dll = self.fmu.dll
        self.callback = fmi3LogMessageCallback(lambda env, status, category, text: messages.append(
            (int(status), text.decode() if text else "")))
        self.component = self.instantiate(token or self.md.guid, self.callback if logger else fmi3LogMessageCallback())

    def instantiate(self, token, callback):
        resources = (str(self.folder) + "/resources/").encode()
        function = self.dll.fmi3InstantiateCoSimulation
        return function(b"probe", token.encode(), resources, fmi3Boolean(False), fmi3Boolean(True),
                        fmi3Boolean(False), fmi3Boolean(False), None, 0, None, callback,
                        fmi3IntermediateUpdateCallback())

    def raw(self, function, *args):
        """The status of one FMI call, never an exception."""
        return int(getattr(self.dll, function)(self.component, *args))

    def refs(self, *names):
        return (fmi3ValueReference * len(names))(*[self.vr[n] if isinstance(n, str) else n for n in names])

    def initialize(self, start=0.0):
        assert self.raw("fmi3EnterInitializationMode", fmi3Boolean(False), fmi3Float64(0.0), fmi3Float64(start),
                        fmi3Boolean(False), fmi3Float64(0.0)) == 0
        assert self.raw("fmi3ExitInitializationMode") == 0

    def floats(self, *names):
        n = sum(self.size[name] for name in names)
        values = (fmi3Float64 * n)()
        status = self.raw("fmi3GetFloat64", self.refs(*names), len(names), values, n)
        return status, list(values)

    def step(self, t, h, poison=None):
        """(status, eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime);
        ``poison`` is written into the output flags first (they must all be written)."""
        flags = [fmi3Boolean(poison is not None), fmi3Boolean(poison is not None), fmi3Boolean(poison is not None)]
        last = fmi3Float64(-1.0 if poison is None else poison)
        status = self.raw("fmi3DoStep", fmi3Float64(t), fmi3Float64(h), fmi3Boolean(True),
                          *[ctypes.byref(f) for f in flags], ctypes.byref(last))
        return [status] + [bool(f.value) for f in flags] + [last.value]

    def state_bytes(self):
        state = fmi3FMUState()
        assert self.raw("fmi3GetFMUState", ctypes.byref(state)) == 0
        size = ctypes.c_size_t()
        assert self.raw("fmi3SerializedFMUStateSize", state, ctypes.byref(size)) == 0
        data = (fmi3Byte * size.value)()
        assert self.raw("fmi3SerializeFMUState", state, data, size) == 0
        assert self.raw("fmi3FreeFMUState", ctypes.byref(state)) == 0
        return bytes(data)

    def deserialize(self, data):
        state = fmi3FMUState()
        buffer = (fmi3Byte * len(data)).from_buffer_copy(data)
        return self.raw("fmi3DeserializeFMUState", buffer, len(data), ctypes.byref(state)), state


def report(**values):
    print(json.dumps({**values, "messages": [m for _, m in messages]}))
    sys.stdout.flush()


probe = Probe3(FMU)
'''


def run_probe3(code: str, fmu: Path, *others: Path, timeout: float = 120) -> dict:
    """Run ``code`` after the prelude in a fresh Python process (see the module docstring);
    ``others`` are further FMUs, as ``sys.argv[2:]``."""
    proc = subprocess.run([sys.executable, "-c", PRELUDE + textwrap.dedent(code), str(fmu), *map(str, others)],
                          capture_output=True, text=True, timeout=timeout)
    lines = [line for line in proc.stdout.splitlines() if line.startswith("{")]
    result = json.loads(lines[-1]) if lines else {}
    result["returncode"] = proc.returncode
    result["stderr"] = proc.stderr
    return result
