"""Every misuse of the FMI calling sequence is answered with fmi2Error and a logged
message naming the call and the reason; the FMU is unchanged and the host alive.
Each case runs raw fmi2* calls in a subprocess (tests/helpers/fmi_probe.py), so a crash would
show as a signal, not as a silently dead test process."""
from __future__ import annotations

import io
import struct
import zlib

import numpy as np
import pytest
from helpers.fmi_probe import run_probe

ERROR = 3


@pytest.fixture(params=["plant", "controller"])
def fmu(request, plant_fmu, controller_fmu):
    return {"plant": plant_fmu, "controller": controller_fmu}[request.param]


def check(result: dict, *expected: str) -> None:
    """The subprocess lived, the calls failed as fmi2Error, the FMU kept its state,
    and the messages say why (each expected text in some message, no traceback)."""
    assert result["returncode"] == 0, result["stderr"][-3000:]
    assert all(s == ERROR for s in result["statuses"]), result
    assert result.get("unchanged", True), result
    text = "\n".join(result["messages"])
    for part in expected:
        assert part in text, f"{part!r} not in the log:\n{text}"
    assert "Traceback" not in text


def test_unknown_value_references_on_every_getter_and_setter(fmu):
    result = run_probe("""
        probe.initialize()
        before = probe.state_bytes()
        bad = probe.refs(10_000)
        statuses = []
        for kind, ctype in (("Real", fmi2Real), ("Integer", fmi2Integer), ("Boolean", fmi2Boolean)):
            values = (ctype * 1)()
            statuses.append(probe.raw(f"fmi2Get{kind}", bad, 1, values))
            statuses.append(probe.raw(f"fmi2Get{kind}", bad, 1, values))  # twice: once crashed the host
            statuses.append(probe.raw(f"fmi2Set{kind}", bad, 1, values))
        strings = (fmi2String * 1)()
        statuses.append(probe.raw("fmi2GetString", bad, 1, strings))
        statuses.append(probe.raw("fmi2SetString", bad, 1, (fmi2String * 1)(b"x")))
        unchanged = before == probe.state_bytes()
        ok = probe.step(0.0, 0.01) == 0  # still usable
        report(statuses=statuses, unchanged=unchanged and ok)
    """, {"fmu": fmu})
    check(result, "fmi2GetReal: value reference 10000 is not a variable of this FMU",
          "fmi2SetString: value reference 10000", "fmi2GetBoolean", "fmi2SetInteger")


def test_a_value_of_the_wrong_type(plant_fmu):
    result = run_probe("""
        probe.initialize()
        before = probe.state_bytes()
        statuses = [probe.raw("fmi2SetReal", probe.refs("heat_release"), 1, (fmi2Real * 1)(1.0))]
        report(statuses=statuses, unchanged=before == probe.state_bytes())
    """, {"plant": plant_fmu})
    check(result, "fmi2SetReal: value reference", "(heat_release) is a String variable, not Real")


def test_variables_whose_causality_or_variability_forbids_setting_them(plant_fmu):
    result = run_probe("""
        one = (fmi2Real * 1)(0.5)
        assert probe.raw("fmi2SetupExperiment", 0, 0.0, 0.0, 0, 0.0) == 0
        statuses = [probe.raw("fmi2SetReal", probe.refs("pressure[1]"), 1, one),   # an output, before init
                    probe.raw("fmi2SetReal", probe.refs("kings_constant"), 1, one)]  # a calculated parameter
        assert probe.raw("fmi2EnterInitializationMode") == 0
        assert probe.raw("fmi2ExitInitializationMode") == 0
        before, x_f = probe.state_bytes(), probe.real("x_f")
        statuses += [probe.raw("fmi2SetReal", probe.refs("x_f"), 1, one),            # fixed, after init
                     probe.set_string("heat_release", "expanded"),
                     probe.raw("fmi2SetReal", probe.refs("eta[1]"), 1, one)]
        report(statuses=statuses, unchanged=before == probe.state_bytes() and probe.real("x_f") == x_f)
    """, {"plant": plant_fmu})
    check(result, "cannot set pressure[1] (output Real): its causality forbids setting it",
          "cannot set kings_constant (calculatedParameter Real)",
          "cannot set x_f (parameter Real): it is a fixed parameter, settable only before fmi2ExitInitializationMode",
          "cannot set heat_release (parameter String)")


def test_bad_step_sizes_and_communication_points(fmu):
    result = run_probe("""
        probe.initialize()
        before = probe.state_bytes()
        statuses = [probe.step(0.0, h) for h in (0.0, -0.01, float("nan"), float("inf"))]
        statuses += [probe.step(5.0, 0.01), probe.step(float("nan"), 0.01)]
        unchanged = before == probe.state_bytes()
        ok = probe.step(0.0, 0.01) == 0 and probe.step(0.01, 0.01) == 0
        statuses.append(probe.step(0.0, 0.01))  # the last step ended at 0.02
        report(statuses=statuses, unchanged=unchanged and ok)
    """, {"fmu": fmu})
    check(result, "fmi2DoStep: step size 0 at t = 0 must be finite and > 0", "step size -0.01",
          "step size nan", "step size inf",
          "fmi2DoStep: communication point 5 is not where the last step ended (0)",
          "communication point 0 is not where the last step ended (0.02)")


def test_a_communication_point_is_where_the_last_step_ended_to_rounding(plant_fmu):
    """The binary's tolerance is 1e-9 of the time (at least of 1): a host that sums its
    steps (t += h, as OMSimulator does) is within it; twice the tolerance is refused."""
    result = run_probe("""
        probe.initialize()
        t = 0.0
        for _ in range(100):
            assert probe.step(t, 0.01) == 0
            t += 0.01                                  # summed: 1.0000000000000007
        assert t != 1.0
        statuses = [probe.step(1.0 + 2e-9, 0.01),        # outside the tolerance: refused
                    probe.step(1.0 - 2e-9, 0.01),
                    probe.step(1.0 + 0.5e-9, 0.01)]      # inside: accepted
        report(statuses=statuses)
    """, {"fmu": plant_fmu})
    assert result["returncode"] == 0, result["stderr"][-3000:]
    assert result["statuses"] == [ERROR, ERROR, 0]
    assert sum("is not where the last step ended" in m for m in result["messages"]) == 2


def test_calls_out_of_sequence(fmu):
    result = run_probe("""
        statuses = [probe.step(0.0, 0.01),                                  # instantiated
                    probe.raw("fmi2ExitInitializationMode"),
                    probe.raw("fmi2Terminate")]
        assert probe.raw("fmi2SetupExperiment", 0, 0.0, 0.0, 0, 0.0) == 0
        assert probe.raw("fmi2EnterInitializationMode") == 0
        statuses += [probe.step(0.0, 0.01),                                 # initialisation mode
                     probe.raw("fmi2SetupExperiment", 0, 0.0, 0.0, 0, 0.0),
                     probe.raw("fmi2EnterInitializationMode")]
        assert probe.raw("fmi2ExitInitializationMode") == 0
        assert probe.step(0.0, 0.01) == 0
        assert probe.raw("fmi2Terminate") == 0
        before = probe.state_bytes()  # FMI 2.0 allows getters and states after terminate
        one = (fmi2Real * 1)(0.5)
        input_name = [n for n, v in probe.vr.items() if n.endswith("[1]") and
                      next(m for m in probe.md.modelVariables if m.name == n).causality == "input"][0]
        statuses += [probe.step(0.01, 0.01), probe.raw("fmi2Terminate"),
                     probe.raw("fmi2SetReal", probe.refs(input_name), 1, one),
                     probe.raw("fmi2EnterInitializationMode"), probe.raw("fmi2ExitInitializationMode")]
        unchanged = before == probe.state_bytes()
        assert probe.raw("fmi2Reset") == 0  # and back to the start
        probe.initialize()
        report(statuses=statuses, unchanged=unchanged and probe.step(0.0, 0.01) == 0)
    """, {"fmu": fmu})
    check(result, "fmi2DoStep: not allowed when the FMU is instantiated (call fmi2ExitInitializationMode first)",
          "fmi2ExitInitializationMode: not allowed when the FMU is instantiated",
          "fmi2DoStep: not allowed when the FMU is in initialization mode",
          "fmi2SetupExperiment: not allowed when the FMU is in initialization mode",
          "fmi2DoStep: not allowed when the FMU is terminated", "fmi2Terminate: not allowed when the FMU is terminated",
          "the FMU is terminated")


def test_foreign_and_damaged_states_are_refused_whole(plant_fmu, controller_fmu, build):
    plant_n3 = build("RijkePlant", modes=3)
    result = run_probe("""
        plant, controller, other = probes["plant"], probes["controller"], probes["plant_n3"]
        for p in probes.values():
            p.initialize()
        assert plant.step(0.0, 0.01) == 0
        before = plant.state_bytes()
        foreign = fmi2FMUstate()
        assert controller.raw("fmi2GetFMUstate", ctypes.byref(foreign)) == 0
        statuses = [plant.raw("fmi2SetFMUstate", foreign)]
        for data in (controller.state_bytes(), other.state_bytes(), bytes(range(256)) * 8, before[:-10],
                     before[:200] + bytes([before[200] ^ 1]) + before[201:]):
            status, _ = plant.deserialize(data)
            statuses.append(status)
        report(statuses=statuses, unchanged=before == plant.state_bytes())
    """, {"plant": plant_fmu, "controller": controller_fmu, "plant_n3": plant_n3})
    check(result, "fmi2SetFMUstate: the state belongs to another FMU",
          "fmi2DeSerializeFMUstate: the state belongs to another FMU",
          "fmi2DeSerializeFMUstate: the bytes are no serialised state of this FMU",
          "fmi2DeSerializeFMUstate: the serialised state is damaged (size or checksum do not match)")


HEADER = struct.Struct("<I64sIdQI")  # magic, GUID, mode, time, payload size, CRC-32 (fmu_runtime.h)
FIELDS = struct.Struct("<I64sIdQ")  # what the CRC-32 covers, with the payload: the header but itself


def rewritten(data: bytes, change) -> bytes:
    """A serialised state whose payload (numpy .npz) ``change`` edited, with a valid
    header: what only the slave's own validation can refuse."""
    magic, guid, mode, time, _, _ = HEADER.unpack_from(data)
    with np.load(io.BytesIO(data[HEADER.size:])) as npz:
        arrays = {k: npz[k] for k in npz.files}
    change(arrays)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    payload = buffer.getvalue()
    fields = FIELDS.pack(magic, guid, mode, time, len(payload))
    return HEADER.pack(magic, guid, mode, time, len(payload), zlib.crc32(fields + payload)) + payload


@pytest.mark.slow  # a probe process for each entry
@pytest.mark.parametrize("change, message", [
    (lambda a: a.pop("internal:z"), "z"),
    (lambda a: a.__setitem__("internal:z", np.zeros(7)), "z"),
    (lambda a: a.pop("var:x_f"), "missing x_f"),
    (lambda a: a.__setitem__("var:x_f", np.zeros(3)), "x_f has shape (3,)"),
    (lambda a: a.__setitem__("var:heat_release", np.array(2.0)), "heat_release is 2.0, not a string value"),
    (lambda a: a.__setitem__("model", np.array("LearningController")), "the state is one of LearningController"),
    (lambda a: a.__setitem__("surprise", np.array(1.0)), "entries this FMU does not know: surprise"),
])
def test_a_state_with_missing_or_misshaped_entries_is_refused_whole(plant_fmu, change, message):
    data = {}
    probe_code = """
        import base64
        probe.initialize()
        for n in range(3):
            assert probe.step(n * 0.01, 0.01) == 0
        report(state=base64.b64encode(probe.state_bytes()).decode())
    """
    import base64
    saved = base64.b64decode(run_probe(probe_code, {"plant": plant_fmu})["state"])
    data["bad"] = base64.b64encode(rewritten(saved, change)).decode()
    result = run_probe(f"""
        import base64
        probe.initialize()
        before = probe.state_bytes()
        status, state = probe.deserialize(base64.b64decode("{data['bad']}"))
        statuses = [probe.raw("fmi2SetFMUstate", state)] if status == 0 else [status]
        report(statuses=statuses, unchanged=before == probe.state_bytes())
    """, {"plant": plant_fmu})
    check(result, message)


def test_keyboard_interrupts_in_slave_code_never_escape(fmu):
    """While the main thread is inside doStep, a thread sends SIGINT every 50 us
    (Python's default handler raises KeyboardInterrupt). No interrupt escapes the FMU's
    code: an interrupted step is refused as interrupted and rolled back, so stepping on
    from where the FMU says it is ends bit for bit where an undisturbed run ends. A step
    takes microseconds, so the disturbed run is repeated (from the same state) until a
    signal has landed inside one."""
    result = run_probe("""
        import os, signal, threading, time
        inside, stop = False, threading.Event()
        def send():
            while not stop.is_set():
                if inside:
                    os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.00005)
        not_ok = []  # the status of every step that was not fmi2OK: each must be fmi2Error
        def run():
            global inside
            last, refused = fmi2Real(), 0
            while True:
                try:
                    assert probe.raw("fmi2GetRealStatus", 2, ctypes.byref(last)) == 0  # fmi2LastSuccessfulTime
                    if last.value >= 2.0 - 1e-9:
                        return refused
                    inside = True
                    status = probe.step(last.value, 0.01)
                    inside = False
                    refused += status == 3
                    if status != 0:
                        not_ok.append(status)
                except KeyboardInterrupt:  # raised in this loop's own code, next to the call
                    inside = False
        probe.initialize()
        start = probe.state_bytes()
        run()
        clean = probe.state_bytes()
        deadline = time.monotonic() + 120  # a step takes microseconds: a run may see no signal inside one,
        while time.monotonic() < deadline:  # and on a loaded machine the sender thread runs seldom
            status, state = probe.deserialize(start)
            assert status == 0 and probe.raw("fmi2SetFMUstate", state) == 0
            stop.clear()
            sender = threading.Thread(target=send, daemon=True)
            sender.start()
            refused = run()
            stop.set()
            sender.join()
            if refused:
                break
        report(statuses=not_ok, refused=refused, unchanged=probe.state_bytes() == clean)
    """, {"fmu": fmu}, timeout=300)
    check(result, "doStep: interrupted (KeyboardInterrupt); the call was refused and changed nothing")
    assert result["refused"] >= 1, result


def test_a_reused_value_reference_array_is_served_for_what_it_names_now(plant_fmu):
    """The binary keeps the reference lists it served from its block (a host names the
    same ones from the same array every step); a host that writes other references into
    that array gets their values, in its order, and a refusal for one it may not set."""
    result = run_probe("""
        probe.initialize()
        assert probe.step(0.0, 0.01) == 0
        names = [("pressure[1]", "pressure[2]"), ("eta[1]", "eta[2]"), ("eta[2]", "pressure[1]")]
        vr, values, served = probe.refs(*names[0]), (fmi2Real * 2)(), []
        for pair in names + names:  # each list twice: checked, then found kept
            vr[0], vr[1] = probe.vr[pair[0]], probe.vr[pair[1]]
            assert probe.raw("fmi2GetReal", vr, 2, values) == 0
            served.append(list(values) == probe.real(*pair))  # fmpy's fresh array: checked anew
        inputs = probe.refs("actuator[1]", "actuator[2]")
        for _ in range(2):
            assert probe.raw("fmi2SetReal", inputs, 2, (fmi2Real * 2)(1.0, 2.0)) == 0
        before = probe.state_bytes()
        inputs[1] = probe.vr["eta[1]"]  # an output now
        statuses = [probe.raw("fmi2SetReal", inputs, 2, (fmi2Real * 2)(3.0, 4.0))]
        report(statuses=statuses, unchanged=before == probe.state_bytes() and probe.real("actuator[1]") == [1.0],
               served=served)
    """, {"plant": plant_fmu})
    check(result, "fmi2SetReal: cannot set eta[1] (output Real): its causality forbids setting it")
    assert result["served"] == [True] * 6
