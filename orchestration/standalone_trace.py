"""Run one unpacked FMU through its own binary and report what it loaded: the modules
(their files) and the shared libraries (from /proc/self/maps). Run by
orchestration/standalone.py in a child interpreter started with ``-I -S`` and its
``sys.path`` set by hand, so that what it reports is what the FMU's binary and its
Python slave import, plus only the few modules this script needs itself (json, ctypes;
the FMU imports both anyway).

The calls are those of a host's whole life: instantiate, initialise, step, save,
restore and serialise the state, a refused call (its message path), terminate, free.
Argument: a JSON object {"unzipped", "model", "token", "fmi_version", "path"}; the
report is one JSON object on standard output.
"""
import ctypes
import json
import sys

STEPS = 20
STEP = 0.01
ERROR = 3  # the status of fmi2Error and fmi3Error; Fatal is 4
MESSAGES: list[tuple[int, str]] = []
"""What the FMU logged (logging on), for the message of a failed call."""


def _fail(call: str) -> None:
    problems = [text for status, text in MESSAGES if status >= ERROR]
    raise SystemExit(f"{call} failed" + (f": {'; '.join(problems)}" if problems else ""))


def _check(status: int, call: str) -> None:
    if status > 1:  # Warning is fine
        _fail(f"{call} (status {status})")


def _log(status: int, message: bytes | None) -> None:
    MESSAGES.append((status, " ".join((message or b"").decode(errors="replace").split())))


STATE_CALLS = {
    "2.0": ("fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate",
            "fmi2DeSerializeFMUstate", "fmi2FreeFMUstate"),
    "3.0": ("fmi3GetFMUState", "fmi3SetFMUState", "fmi3SerializedFMUStateSize", "fmi3SerializeFMUState",
            "fmi3DeserializeFMUState", "fmi3FreeFMUState"),
}
"""Each version's names of get, set, size, serialize, deserialize and free of a state."""


def _steps_and_states(lib, c, names: tuple[str, ...], do_step) -> None:
    """STEPS steps (``do_step(t, h)`` -> status), the state taken half-way and set back,
    serialised and read again, freed; then a refused step (a negative one)."""
    get, set_state, size_of, serialize, deserialize, free = (getattr(lib, name) for name in names)
    state, size = ctypes.c_void_p(), ctypes.c_size_t()
    for i in range(STEPS):
        _check(do_step(i * STEP, STEP), "doStep")
        if i == STEPS // 2:
            _check(get(c, ctypes.byref(state)), names[0])
    _check(set_state(c, state), names[1])
    _check(size_of(c, state, ctypes.byref(size)), names[2])
    data = ctypes.create_string_buffer(size.value)
    _check(serialize(c, state, data, size), names[3])
    _check(deserialize(c, data, size, ctypes.byref(state)), names[4])
    _check(free(c, ctypes.byref(state)), names[5])
    do_step(0.0, -1.0)


def _fmi2(lib, model: str, token: str, uri: bytes) -> None:
    logger = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                              ctypes.c_char_p)(lambda env, name, status, category, message: _log(status, message))
    libc = ctypes.CDLL(None)

    class Callbacks(ctypes.Structure):
        _fields_ = [("logger", ctypes.c_void_p), ("allocate", ctypes.c_void_p), ("free", ctypes.c_void_p),
                    ("step_finished", ctypes.c_void_p), ("environment", ctypes.c_void_p)]

    callbacks = Callbacks(ctypes.cast(logger, ctypes.c_void_p), ctypes.cast(libc.calloc, ctypes.c_void_p),
                          ctypes.cast(libc.free, ctypes.c_void_p), None, None)
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    lib.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                                    ctypes.POINTER(Callbacks), ctypes.c_int, ctypes.c_int]
    c = lib.fmi2Instantiate(b"trace", 1, token.encode(), uri, ctypes.byref(callbacks), 0, 1)
    if not c:
        _fail("fmi2Instantiate")
    c = ctypes.c_void_p(c)
    lib.fmi2SetupExperiment.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_double,
                                        ctypes.c_int, ctypes.c_double]
    _check(lib.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), "fmi2SetupExperiment")
    _check(lib.fmi2EnterInitializationMode(c), "fmi2EnterInitializationMode")
    _check(lib.fmi2ExitInitializationMode(c), "fmi2ExitInitializationMode")
    lib.fmi2DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    _steps_and_states(lib, c, STATE_CALLS["2.0"], lambda t, h: lib.fmi2DoStep(c, t, h, 1))
    _check(lib.fmi2Terminate(c), "fmi2Terminate")
    lib.fmi2FreeInstance(c)


def _fmi3(lib, model: str, token: str, resources: bytes) -> None:
    logger = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)(
        lambda env, status, category, message: _log(status, message))
    lib.fmi3InstantiateCoSimulation.restype = ctypes.c_void_p
    lib.fmi3InstantiateCoSimulation.argtypes = [
        ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_bool, ctypes.c_bool, ctypes.c_bool,
        ctypes.c_bool, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    c = lib.fmi3InstantiateCoSimulation(b"trace", token.encode(), resources, False, True, False, False, None, 0,
                                        None, ctypes.cast(logger, ctypes.c_void_p), None)
    if not c:
        _fail("fmi3InstantiateCoSimulation")
    c = ctypes.c_void_p(c)
    lib.fmi3EnterInitializationMode.argtypes = [ctypes.c_void_p, ctypes.c_bool, ctypes.c_double, ctypes.c_double,
                                                ctypes.c_bool, ctypes.c_double]
    _check(lib.fmi3EnterInitializationMode(c, False, 0.0, 0.0, False, 0.0), "fmi3EnterInitializationMode")
    _check(lib.fmi3ExitInitializationMode(c), "fmi3ExitInitializationMode")
    flag = ctypes.c_bool()
    last = ctypes.c_double()
    lib.fmi3DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_bool,
                               *[ctypes.POINTER(ctypes.c_bool)] * 3, ctypes.POINTER(ctypes.c_double)]
    _steps_and_states(lib, c, STATE_CALLS["3.0"],
                      lambda t, h: lib.fmi3DoStep(c, t, h, True, *[ctypes.byref(flag)] * 3, ctypes.byref(last)))
    _check(lib.fmi3Terminate(c), "fmi3Terminate")
    lib.fmi3FreeInstance(c)


def _mapped_libraries() -> list[str]:
    with open("/proc/self/maps") as maps:
        paths = {line.split(None, 5)[5].strip() for line in maps if len(line.split(None, 5)) == 6}
    return sorted(p for p in paths if p.startswith("/") and ".so" in p.rsplit("/", 1)[-1])


def main() -> None:
    job = json.loads(sys.argv[1])
    sys.path[:] = job["path"]
    from pathlib import Path

    unzipped = Path(job["unzipped"])
    if job["fmi_version"] == "3.0":
        lib = ctypes.CDLL(str(unzipped / "binaries" / "x86_64-linux" / f"{job['model']}.so"))
        _fmi3(lib, job["model"], job["token"], str(unzipped / "resources").encode())
    else:
        lib = ctypes.CDLL(str(unzipped / "binaries" / "linux64" / f"{job['model']}.so"))
        _fmi2(lib, job["model"], job["token"], (unzipped / "resources").as_uri().encode())
    files = [getattr(m, "__file__", None) for m in list(sys.modules.values())]
    modules = sorted({str(Path(f).resolve()) for f in files if isinstance(f, str)})
    print(json.dumps({"modules": modules, "libraries": _mapped_libraries()}))


if __name__ == "__main__":
    main()
