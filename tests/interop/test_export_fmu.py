"""The closed loop as one FMU (rijke-cosim export-fmu): run by fmpy (Python and its
command line) and by libcosim, against `rijke-cosim run` of the same scenario."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu
from helpers.fmu_helpers import read_fmpy_csv

from rijke_cosim.orchestration.config.scenario import ScenarioError, load_scenario
from rijke_cosim.orchestration.container import export_fmu
from rijke_cosim.orchestration.run import run

STOP = 20.0  # case1 settles to 1 % by t = 5.9
MESSAGES: list = []


def keep_message(env, name, status, category, message) -> None:
    """A logger for fmpy that outlives every call. fmpy forwards all messages to the last
    logger any instantiation registered, even after that one is freed, and the container
    logs when it starts: with fmpy's default logger after another test's, it would crash."""
    MESSAGES.append((status, message))


def simulate(path, **options):
    return simulate_fmu(str(path), logger=keep_message, **options)
# the one documented difference (orchestration/container.py): the command output at t = 0
FIRST_ROW_DIFFERS = {"controller.actuator[1]", "controller.actuator[2]"}


@pytest.fixture(scope="module")
def case1(fmu_dir):
    return load_scenario("case1").with_overrides(stop_time=STOP)


@pytest.fixture(scope="module")
def ours(case1, fmu_dir):
    return run(case1, fmu_dir=fmu_dir)[0].rows


@pytest.fixture(scope="module")
def case1_fmu(case1, fmu_dir, tmp_path_factory):
    return export_fmu(case1, tmp_path_factory.mktemp("container") / "case1.fmu", fmu_dir=fmu_dir)


def assert_equal_to_ours(theirs: dict[str, np.ndarray], ours: np.ndarray, rows: np.ndarray) -> None:
    """Every column of ours, at the given row indices, equals theirs within 1e-12 (the
    documented t = 0 columns from the second row on)."""
    for name in ours.dtype.names:
        expected = ours[name].astype(float)[rows]
        got = np.asarray(theirs[name], dtype=float)
        start = 1 if name in FIRST_ROW_DIFFERS and rows[0] == 0 else 0
        assert np.abs(got[start:] - expected[start:]).max() <= 1e-12, name


def test_the_fmu_describes_the_scenario(case1_fmu):
    assert validate_fmu(str(case1_fmu)) == []
    md = read_model_description(str(case1_fmu))
    experiment = md.defaultExperiment
    assert (float(experiment.startTime), float(experiment.stopTime), float(experiment.stepSize)) == (0.0, STOP, 0.01)
    outputs = {v.name for v in md.modelVariables if v.causality == "output"}
    assert {"plant.eta[1]", "controller.actuator[2]", "controller.k1", "controller.held_commands"} <= outputs
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    assert inputs == {"plant.disturbance[1]", "plant.disturbance[2]"}  # case1's free inputs


def test_fmpy_runs_it_with_no_options_as_rijke_cosim_run_does(case1_fmu, ours):
    theirs = simulate(case1_fmu, output_interval=0.01)  # stop time and step: the FMU's own
    assert len(theirs) == len(ours)
    np.testing.assert_array_equal(theirs["time"], ours["time"])
    assert_equal_to_ours(theirs, ours, np.arange(len(ours)))
    first = {name: theirs[name][0] for name in FIRST_ROW_DIFFERS}
    assert first == {name: 0.0 for name in FIRST_ROW_DIFFERS}  # the command for zero feedback


def test_fmpy_command_line_writes_the_closed_loop(case1_fmu, ours, tmp_path):
    out = tmp_path / "out.csv"
    proc = subprocess.run([sys.executable, "-m", "fmpy", "simulate", str(case1_fmu), "--output-file", str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    theirs = read_fmpy_csv(out)
    rows = np.rint(theirs["time"] / 0.01).astype(int)  # fmpy's default output interval: every few steps
    assert theirs["time"][-1] == STOP and len(rows) > 100
    assert_equal_to_ours(theirs, ours, rows)


def test_libcosim_runs_it_as_rijke_cosim_run_does(cosim, case1_fmu, ours):
    steps = round(STOP / 0.01)
    execution = cosim.CosimExecution.from_step_size(10_000_000)  # 0.01 in libcosim's nanoseconds
    index = execution.add_local_slave(cosim.CosimLocalSlave(str(case1_fmu), "case1"))
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
    watched = [name for name in ours.dtype.names if name != "time" and ours.dtype[name] == np.float64]
    observer = cosim.CosimObserver.create_last_value()
    execution.add_observer(observer)
    rows = []
    for _ in range(steps):
        execution.step(1)
        rows.append(observer.last_real_values(index, [refs[name] for name in watched]))
    rows = np.array(rows)
    assert_equal_to_ours({name: rows[:, i] for i, name in enumerate(watched)},
                         ours[watched], np.arange(1, steps + 1))


@pytest.mark.parametrize("scenario, overrides, message", [
    ("case2", {}, "timed events"),
    ("case3", {}, "has 2 runs"),
    ("case1", {"algorithm": "jacobi"}, "Gauss-Seidel only"),
])
def test_what_a_container_cannot_express_is_refused(scenario, overrides, message, tmp_path, fmu_dir):
    with pytest.raises(ScenarioError, match=message):
        export_fmu(load_scenario(scenario).with_overrides(**overrides), tmp_path / "x.fmu", fmu_dir=fmu_dir)
    assert not (tmp_path / "x.fmu").exists()


def test_the_command_line_exports_one_run_and_refuses_the_rest(tmp_path, fmu_dir):
    exe = Path(sys.executable).with_name("rijke-cosim")
    out = tmp_path / "case3_s0.75.fmu"
    done = subprocess.run([str(exe), "export-fmu", "case3", "--run", "case3_s0.75", "-o", str(out),
                           "--fmu-dir", str(fmu_dir)], capture_output=True, text=True)
    assert done.returncode == 0 and out.is_file(), done.stderr
    md = read_model_description(str(out))
    assert md.coSimulation.modelIdentifier == "case3_s0_75"
    short = load_scenario("case3").with_overrides(stop_time=1.0)
    expected = run(short, fmu_dir=fmu_dir)[1].rows  # the run case3_s0.75: the controller's M_hat = 0.75 M
    assert_equal_to_ours(simulate(out, stop_time=1.0, output_interval=0.01), expected, np.arange(101))
    refused = subprocess.run([str(exe), "export-fmu", "case2", "-o", str(tmp_path / "case2.fmu")],
                             capture_output=True, text=True, cwd=tmp_path)
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1 and "timed events" in refused.stderr
    assert not (tmp_path / "case2.fmu").exists()
