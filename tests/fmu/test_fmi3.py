"""The FMI 3.0 FMUs (rijke-cosim build --fmi-version 3.0): the same models as the FMI 2.0
FMUs, with array ports, checked against the FMI 2.0 FMUs (fmpy and this master), a
third-party C host (fmusim, empty environment) and raw FMI 3.0 calls for every misuse
(tests/helpers/fmi3_probe.py, in a subprocess, so a crash shows)."""
from __future__ import annotations

import dataclasses
import subprocess

import fmpy
import numpy as np
import pytest
from helpers.fmi3_probe import run_probe3

from rijke_cosim.orchestration.config.choices import MODEL_NAMES
from rijke_cosim.orchestration.config.scenario import load_scenario
from rijke_cosim.orchestration.run import run_cosimulation

MODELS = MODEL_NAMES
EMPTY_ENVIRONMENT = {"PATH": "/usr/bin:/bin"}


@pytest.fixture(scope="module", params=MODELS)
def model(request):
    return request.param


@pytest.fixture(scope="module")
def fmi3(build):
    """model -> its FMI 3.0 FMU (the build fixture asserts that fmpy validates it)."""
    return {m: build(m, fmi_version="3.0") for m in MODELS}


def as_elements(rows: np.ndarray) -> dict[str, np.ndarray]:
    """fmpy's FMI 3.0 result (an array variable is one field of shape (n,)) by element
    names x[i], as the FMI 2.0 FMU's result names them."""
    out = {}
    for name in rows.dtype.names:
        column = np.asarray(rows[name], dtype=float)
        if column.ndim == 2:
            out.update({f"{name}[{i + 1}]": column[:, i] for i in range(column.shape[1])})
        else:
            out[name] = column
    return out


def test_fmpys_fmi3_simulation_equals_the_fmi2_fmus(fmi3, build, model):
    """The same model code behind both versions: fmpy's run of each, every output (the
    arithmetic is the same, so equal to the bit; the issue allows 1e-12)."""
    kwargs = dict(stop_time=5.0, output_interval=0.01)
    three = as_elements(fmpy.simulate_fmu(str(fmi3[model]), **kwargs))
    two = fmpy.simulate_fmu(str(build(model)), **kwargs)
    assert set(three) == set(two.dtype.names)
    for name in two.dtype.names:
        assert np.max(np.abs(three[name] - two[name].astype(float))) <= 1e-12, name
    assert len(two) == 501


@pytest.mark.parametrize("versions", [("3.0", "3.0"), ("3.0", "2.0"), ("2.0", "3.0")])
def test_case1_through_this_master_equals_the_fmi2_run_bit_for_bit(fmi3, build, versions):
    case1 = load_scenario("case1").with_overrides(stop_time=10.0)
    reference = run_cosimulation(case1)
    fmus = {"2.0": {m: build(m) for m in MODELS}, "3.0": fmi3}
    components = {name: dataclasses.replace(spec, model=None, fmu=fmus[version][spec.model])
                  for (name, spec), version in zip(case1.components.items(), versions, strict=True)}
    mixed = run_cosimulation(dataclasses.replace(case1, components=components))
    assert mixed.status == reference.status == "complete"
    assert mixed.rows.dtype.names == reference.rows.dtype.names
    for name in reference.rows.dtype.names:
        assert mixed.rows[name].tolist() == reference.rows[name].tolist(), name


def test_fmusim_runs_each_fmu_in_an_empty_environment_like_fmpy(fmusim, fmi3, model, tmp_path):
    """fmusim (FMI 3.0 co-simulation, a C host without Python): 10 runs, exit 0, every
    value as fmpy computes it (fmusim writes 16 significant digits)."""
    expected = as_elements(fmpy.simulate_fmu(str(fmi3[model]), stop_time=2.0, output_interval=0.01))
    for attempt in range(10):
        out = tmp_path / f"run{attempt}.csv"
        proc = subprocess.run([str(fmusim), "--interface-type", "cs", "--stop-time", "2", "--output-interval",
                               "0.01", "--output-file", str(out), str(fmi3[model])],
                              env=EMPTY_ENVIRONMENT, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, f"run {attempt}: exit {proc.returncode}\n{proc.stderr[-2000:]}"
        lines = out.read_text().splitlines()
        header = [h.strip('"') for h in lines[0].split(",")]
        rows = [[np.array(cell.split(), dtype=float) for cell in line.split(",")] for line in lines[1:]]
        assert len(rows) == 201
        for column, name in enumerate(header):
            values = np.array([row[column] for row in rows])
            got = {name: values[:, 0]} if values.shape[1] == 1 else {
                f"{name}[{i + 1}]": values[:, i] for i in range(values.shape[1])}
            for element, series in got.items():
                np.testing.assert_allclose(series, expected[element], rtol=1e-15, atol=1e-15,
                                           err_msg=f"run {attempt}: {element}")


def check(result: dict, statuses: list[int], *expected: str) -> None:
    """The probe ran to its end, every call got its status, the messages say why."""
    assert result["returncode"] == 0, result["stderr"][-3000:]
    assert result["statuses"] == statuses, result
    assert result.get("unchanged", True), result
    text = "\n".join(result["messages"])
    for part in expected:
        assert part in text, f"{part!r} not in the log:\n{text}"
    assert "Traceback" not in text


def test_unknown_value_references_and_wrong_counts_are_refused(fmi3, model):
    port = "pressure" if model == "RijkePlant" else "actuator"
    result = run_probe3(f"""
        probe.initialize()
        before = probe.state_bytes()
        n = probe.size["{port}"]
        statuses = [probe.raw("fmi3GetFloat64", probe.refs(10_000), 1, (fmi3Float64 * 1)(), 1),
                    probe.raw("fmi3SetFloat64", probe.refs(10_000), 1, (fmi3Float64 * 1)(), 1),
                    probe.raw("fmi3GetFloat64", probe.refs("{port}"), 1, (fmi3Float64 * (n + 3))(), n + 3),
                    probe.raw("fmi3GetFloat64", probe.refs("{port}"), 1, (fmi3Float64 * (n - 1))(), n - 1),
                    probe.raw("fmi3SetFloat64", probe.refs("x_sensor"), 1, (fmi3Float64 * 1)(), 1),
                    probe.raw("fmi3GetInt32", probe.refs("{port}"), 1, (fmi3Int32 * n)(), n)]
        report(statuses=statuses, unchanged=before == probe.state_bytes(), usable=probe.step(0.0, 0.01)[0])
    """, fmi3[model])
    check(result, [3] * 6, "value reference 10000 is not a variable of this FMU",
          "values given for 1 value references that hold", "is a Float64 variable, not Int32")
    assert result["usable"] == 0


def test_a_reused_value_reference_array_is_served_for_what_it_names_now(fmi3):
    """As in FMI 2.0 (test_fmi_calling_sequence.py): the binary keeps the reference lists
    it served from its block, here with arrays (a list runs over each array's values). A
    host that writes other references into a kept array, or gives another count, gets
    the values of what it names now (checked against a fresh array), in its order, and
    a refusal for what it may not do."""
    result = run_probe3("""
        probe.initialize()
        assert probe.step(0.0, 0.01)[0] == 0
        assert probe.step(0.01, 0.01)[0] == 0
        names = [("pressure", "velocity"), ("eta", "eta_dot"), ("eta_dot", "pressure"), ("acoustic_energy", "eta")]
        vr, served, statuses = probe.refs(*names[0]), [], []
        for pair in names + names:  # each list twice: checked, then found kept
            vr[0], vr[1] = probe.vr[pair[0]], probe.vr[pair[1]]
            n = probe.size[pair[0]] + probe.size[pair[1]]
            values = (fmi3Float64 * n)()
            assert probe.raw("fmi3GetFloat64", vr, 2, values, n) == 0
            served.append(list(values) == probe.floats(*pair)[1])  # fmpy's fresh array: checked anew
        # the same kept array with one value too few: refused, not served
        statuses.append(probe.raw("fmi3GetFloat64", vr, 2, (fmi3Float64 * 8)(), n - 1))
        inputs = probe.refs("actuator", "disturbance")
        k, n_modes = probe.size["actuator"], probe.size["disturbance"]
        for _ in range(2):
            values = (fmi3Float64 * (k + n_modes))(*range(1, k + n_modes + 1))
            assert probe.raw("fmi3SetFloat64", inputs, 2, values, k + n_modes) == 0
        set_back = probe.floats("actuator", "disturbance")[1] == list(map(float, range(1, k + n_modes + 1)))
        before = probe.state_bytes()
        inputs[1] = probe.vr["eta"]  # an output now
        statuses.append(probe.raw("fmi3SetFloat64", inputs, 2, (fmi3Float64 * (k + n_modes))(), k + n_modes))
        report(statuses=statuses, unchanged=before == probe.state_bytes(), served=served, set_back=set_back)
    """, fmi3["RijkePlant"])
    check(result, [3, 3], "values given for 2 value references that hold",
          "fmi3SetFloat64: cannot set eta (output Float64): its causality forbids setting it")
    assert result["served"] == [True] * 8 and result["set_back"]


def test_calls_the_state_machine_forbids_are_refused(fmi3):
    result = run_probe3("""
        statuses = [probe.floats("pressure")[0],                                  # a get before initialisation
                    probe.step(0.0, 0.01)[0],                                      # a step before it
                    probe.raw("fmi3ExitInitializationMode"),
                    probe.raw("fmi3SetFloat64", probe.refs("pressure"), 1, (fmi3Float64 * 4)(), 4)]  # an output
        probe.initialize()
        before = probe.state_bytes()
        statuses += [probe.raw("fmi3SetFloat64", probe.refs("x_f"), 1, (fmi3Float64 * 1)(0.5), 1),  # fixed
                     probe.raw("fmi3EnterInitializationMode", fmi3Boolean(False), fmi3Float64(0.0),
                               fmi3Float64(0.0), fmi3Boolean(False), fmi3Float64(0.0))]
        report(statuses=statuses, unchanged=before == probe.state_bytes())
    """, fmi3["RijkePlant"])
    check(result, [3] * 6, "fmi3GetFloat64: not allowed when the FMU is instantiated",
          "fmi3DoStep: not allowed when the FMU is instantiated (call fmi3ExitInitializationMode first)",
          "cannot set pressure (output Float64): its causality forbids setting it",
          "cannot set x_f (parameter Float64): it is a fixed parameter",
          "fmi3EnterInitializationMode: not allowed when the FMU is in step mode")


def test_types_and_functions_this_fmu_does_not_have_are_refused_not_aborted(fmi3):
    """pythonfmu3 aborts the host on these (exit 134); the FMU's binary answers fmi3Error."""
    result = run_probe3("""
        probe.initialize()
        before = probe.state_bytes()
        p = probe.refs("pressure")
        statuses = [probe.raw("fmi3GetFloat32", p, 1, (fmi3Float32 * 4)(), 4),
                    probe.raw("fmi3SetInt64", probe.refs("x_f"), 1, (fmi3Int64 * 1)(), 1),
                    probe.raw("fmi3GetUInt64", p, 1, (fmi3UInt64 * 4)(), 4),
                    probe.raw("fmi3GetClock", p, 1, (fmi3Boolean * 1)()),
                    probe.raw("fmi3EnterEventMode"),
                    probe.raw("fmi3EnterConfigurationMode"),
                    probe.raw("fmi3GetNumberOfVariableDependencies", 30, ctypes.byref(ctypes.c_size_t())),
                    probe.raw("fmi3GetDirectionalDerivative", p, 1, p, 1, (fmi3Float64 * 1)(), 1,
                              (fmi3Float64 * 1)(), 1),
                    probe.raw("fmi3SetTime", fmi3Float64(1.0))]
        none = probe.raw("fmi3GetFloat32", probe.refs(), 0, (fmi3Float32 * 1)(), 0)  # no variable: nothing to refuse
        report(statuses=statuses, none=none, unchanged=before == probe.state_bytes())
    """, fmi3["RijkePlant"])
    check(result, [3] * 9, "(pressure) is a Float64 variable, not Float32", "(x_f) is a Float64 variable, not Int64",
          "fmi3GetClock: value reference", "fmi3EnterEventMode: not supported by this FMU",
          "fmi3EnterConfigurationMode: not supported by this FMU: it has no structural parameters",
          "fmi3GetDirectionalDerivative: not supported", "fmi3SetTime: not supported")
    assert result["none"] == 0


def test_bad_steps_are_refused_and_every_do_step_output_is_written(fmi3, model):
    result = run_probe3("""
        probe.initialize(start=2.5)
        before = probe.state_bytes()
        refused = [probe.step(2.5, h, poison=9.0) for h in (0.0, -0.01, float("nan"), float("inf"))]
        refused += [probe.step(2.4, 0.01, poison=9.0), probe.step(3.0, 0.01, poison=9.0)]
        unchanged = before == probe.state_bytes()
        done = probe.step(2.5, 0.01, poison=9.0)
        report(statuses=[r[0] for r in refused], refused=refused, done=done, unchanged=unchanged)
    """, fmi3[model])
    check(result, [3] * 6, "fmi3DoStep: step size 0 at t = 2.5 must be finite and > 0",
          "communication point 2.3999999999999999 is not where the last step ended (2.5)")
    # no event, no stop, no early return, and the time reached: written over the poison every time
    assert all(r[1:] == [False, False, False, 2.5] for r in result["refused"])
    assert result["done"] == [0, False, False, False, pytest.approx(2.51, abs=1e-15)]


def test_the_start_time_is_honoured(fmi3):
    """pythonfmu3 drops it; the plant starts its clock (and its delay history) there."""
    result = run_probe3("""
        probe.initialize(start=7.25)
        first = probe.floats("time")[1]
        probe.step(7.25, 0.5)
        report(statuses=[], first=first, after=probe.floats("time")[1], eta=probe.floats("eta")[1])
    """, fmi3["RijkePlant"])
    check(result, [])
    shifted = run_probe3("""
        probe.initialize(start=0.0)
        probe.step(0.0, 0.5)
        report(statuses=[], eta=probe.floats("eta")[1])
    """, fmi3["RijkePlant"])
    assert result["first"] == [7.25] and result["after"] == [7.75]
    np.testing.assert_allclose(result["eta"], shifted["eta"], rtol=1e-12)  # an autonomous plant, shifted


def test_the_instantiation_token_is_checked_and_a_null_logger_is_accepted(fmi3):
    result = run_probe3("""
        wrong = probe.instantiate("{00000000-0000-0000-0000-000000000000}", probe.callback)
        silent = Probe3(FMU, logger=False)
        # a refusal on the instance without a logger: nothing to log to, no crash
        status = silent.raw("fmi3DoStep", fmi3Float64(0.0), fmi3Float64(0.01), fmi3Boolean(True),
                            None, None, None, None)
        silent.initialize()
        report(statuses=[status], wrong=bool(wrong), stepped=silent.step(0.0, 0.01)[0])
    """, fmi3["RijkePlant"])
    check(result, [3], "instantiation token {00000000-0000-0000-0000-000000000000} does not match this FMU's")
    assert result["wrong"] is False and result["stepped"] == 0


def test_fmu_states_round_trip_bit_for_bit_and_foreign_or_damaged_ones_are_refused(fmi3):
    result = run_probe3("""
        import ctypes
        probe.initialize()
        probe.step(0.0, 0.01)
        saved = probe.state_bytes()
        state = fmi3FMUState()
        probe.raw("fmi3GetFMUState", ctypes.byref(state))
        outputs = probe.floats("pressure", "velocity", "eta", "eta_dot")[1]
        for k in range(5):
            probe.step(0.01 + 0.01 * k, 0.01)
        restored = probe.raw("fmi3SetFMUState", state)
        same = probe.floats("pressure", "velocity", "eta", "eta_dot")[1] == outputs and probe.state_bytes() == saved
        fresh = Probe3(FMU)
        status, copy = fresh.deserialize(saved)
        moved = fresh.raw("fmi3SetFMUState", copy)
        same_fresh = fresh.state_bytes() == saved and fresh.step(0.01, 0.01)[0] == 0
        damaged = bytearray(saved)
        damaged[len(damaged) // 2] ^= 0x40
        other = Probe3(sys.argv[2])
        other.initialize()
        before = probe.state_bytes()
        statuses = [probe.deserialize(bytes(damaged))[0], probe.deserialize(saved[:50])[0],
                    probe.deserialize(other.state_bytes())[0]]
        report(statuses=statuses, ok=[restored, status, moved], same=same, same_fresh=same_fresh,
               unchanged=before == probe.state_bytes())
    """, fmi3["RijkePlant"], fmi3["LearningController"])
    check(result, [3, 3, 3], "the serialised state is damaged", "bytes are no serialised state of this FMU",
          "the state belongs to another FMU")
    assert result["ok"] == [0, 0, 0] and result["same"] and result["same_fresh"]


def test_omsimulator_reads_fmi3_arrays_as_scalars_and_the_fmu_refuses_that(omsimulator, fmi3, tmp_path):
    """OMSimulator (the build of ../shared/tools/build-omsimulator) imports FMI 3.0
    co-simulation FMUs but gets every variable with one value: for an array port that is
    a wrong count, which the FMU refuses with fmi3Error and a message (never garbage),
    and OMSimulator goes on without crashing. Its results of these FMUs are therefore not
    usable; the FMI 2.0 FMUs are the ones to give it (test_omsimulator.py)."""
    proc = subprocess.run([str(omsimulator), str(fmi3["RijkePlant"]), "--stopTime=0.05", "--stepSize=0.01",
                           f"--resultFile={tmp_path / 'out.csv'}"], env=EMPTY_ENVIRONMENT, cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    log = proc.stdout + proc.stderr
    assert proc.returncode >= 0, f"killed by signal {-proc.returncode}"
    assert "fmi3GetFloat64: 1 values given for 1 value references that hold 4" in log


def test_the_model_description_is_honest_about_arrays_units_flags_and_dependencies(fmi3):
    """Every array of the FMI 2.0 FMUs is one variable with its dimension (the FMI 2.0
    FMU's elements, in order); units as in FMI 2.0; the capabilities the binary has; the
    actuator depends on the sensor inputs directly, the plant's outputs on none."""
    from fmpy import read_model_description

    for model in MODELS:
        three = read_model_description(str(fmi3[model]))
        assert (three.defaultExperiment.startTime, three.defaultExperiment.stopTime,
                three.defaultExperiment.stepSize) == ("0.0", "50.0", "0.01")
        cs = three.coSimulation
        assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate and cs.canHandleVariableCommunicationStepSize
        assert not cs.needsExecutionTool and not cs.hasEventMode
        arrays = {v.name: int(v.dimensions[0].start) for v in three.modelVariables if v.dimensions}
        assert arrays, model
        variables = {v.name: v for v in three.modelVariables}
        assert all(variables[name].type == "Float64" for name in arrays)
        assert {v.unit for v in three.modelVariables if v.type == "Float64"} >= {"1"}
        assert [v.name for v in three.modelVariables if v.causality == "independent"] == ["time"]
        feedthrough = {u.variable.name: sorted(d.name for d in u.dependencies) for u in three.outputs}
        if model == "RijkePlant":
            assert arrays == {"zeta": 2, "x_actuator": 2, "alpha_actuator": 2, "x_sensor": 4, "eta_start": 2,
                              "eta_dot_start": 2, "actuator": 2, "disturbance": 2, "pressure": 4, "velocity": 4,
                              "eta": 2, "eta_dot": 2}
            assert variables["p0"].unit == "Pa" and variables["pressure"].causality == "output"
            assert all(deps == [] for deps in feedthrough.values())
        else:
            assert feedthrough["actuator"] == ["eta", "eta_dot", "pressure", "velocity"]
            assert all(deps == [] for name, deps in feedthrough.items() if name != "actuator")


def test_a_moved_fmu_finds_another_python_as_the_fmi2_fmus_do(fmusim, fmi3, tmp_path):
    """The recorded interpreter gone: RIJKE_COSIM_PYTHON names another of the same version
    (the shared runtime of both binaries, fmu_runtime.c); without one the FMU says what it
    tried, and the C host gets no instance, not a crash."""
    import sys
    import zipfile

    moved = tmp_path / "moved.fmu"
    with zipfile.ZipFile(fmi3["RijkePlant"]) as src, zipfile.ZipFile(moved, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "resources/python_environment.txt":
                data = b"\n".join(b"executable = /gone/venv/bin/python3" if line.startswith(b"executable") else line
                                  for line in data.splitlines()) + b"\n"
            dst.writestr(item, data)

    def run(fmu, **environment):
        out = tmp_path / f"{fmu.stem}_{environment.get('RIJKE_COSIM_PYTHON', 'home').replace('/', '_')}.csv"
        proc = subprocess.run([str(fmusim), "--interface-type", "cs", "--stop-time", "0.5", "--output-file",
                               str(out), str(fmu)], env={**EMPTY_ENVIRONMENT, **environment},
                              capture_output=True, text=True, timeout=300)
        return proc, out

    home, home_csv = run(fmi3["RijkePlant"])
    found, found_csv = run(moved, RIJKE_COSIM_PYTHON=sys.executable)
    lost, _ = run(moved, RIJKE_COSIM_PYTHON="/nowhere/python")
    assert home.returncode == 0 and found.returncode == 0, found.stderr[-2000:]
    assert found_csv.read_text() == home_csv.read_text()
    assert lost.returncode > 0, f"killed by signal {-lost.returncode}"
    assert "/gone/venv/bin/python3" in lost.stdout + lost.stderr and "/nowhere/python" in lost.stdout + lost.stderr


@pytest.mark.slow
def test_the_command_line_runs_a_scenario_with_fmi3_fmus(tmp_path, tmp_path_factory, monkeypatch):
    """``run --fmi-version 3.0`` builds and uses the FMI 3.0 FMUs (in the user's cache
    folder, beside the FMI 2.0 ones; nothing in the working folder but the results) and
    writes the CSV an FMI 2.0 run writes."""
    import sys
    from pathlib import Path

    from rijke_cosim.orchestration.build import default_fmu_dir

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path_factory.mktemp("cache")))  # a cache of this test's own

    exe = Path(sys.executable).with_name("rijke-cosim")
    for version in ("2.0", "3.0"):
        proc = subprocess.run([str(exe), "run", "case1", "--stop-time", "1", "--fmi-version", version,
                               "--out", str(tmp_path / version)], cwd=tmp_path, capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in default_fmu_dir().glob("*.fmu")) == [
        "LearningController.fmu", "LearningController_fmi3.fmu", "RijkePlant.fmu", "RijkePlant_fmi3.fmu"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["2.0", "3.0"]
    assert (tmp_path / "3.0" / "case1.csv").read_text() == (tmp_path / "2.0" / "case1.csv").read_text()


@pytest.mark.parametrize("component, message", [
    ({"model": "RijkePlant", "fmi_version": "1.0"}, "fmi_version"),
    ({"fmu": "x.fmu", "fmi_version": "3.0"}, "fmi_version is for built-in models; an fmu file says its own"),
])
def test_a_scenarios_fmi_version_is_checked(component, message):
    from rijke_cosim.orchestration.config.scenario import ScenarioError, parse_scenario

    with pytest.raises(ScenarioError) as refused:
        parse_scenario({"name": "s", "components": {"plant": component}})
    assert message in str(refused.value) and "plant" in str(refused.value)
