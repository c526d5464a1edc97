"""The adaptive algorithm on the paper's cases, through the FMUs: its error against the
limit h -> 0 (tests/helpers/limit_reference.py: fixed steps extrapolated, written apart
from the adaptive master) within 3 TOL, in fewer steps than a fixed step of the same
error; events at their asked times; the command line and its refusals."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers.limit_reference import limit_reference

from rijke_cosim import load_scenario, run
from rijke_cosim.orchestration.cosim.errors import RunError
from rijke_cosim.orchestration.run import run_cosimulation

HORIZON = 12.0  # the transients and case2's disturbance on [10, 11); the tail only settles further
TOLERANCES = (1e-2, 1e-3)
EXE = str(Path(sys.executable).with_name("rijke-cosim"))


@pytest.mark.parametrize("case", ["case1", "case2", "case3", "case4"])
def test_the_error_against_the_limit_stays_within_3_tol_in_fewer_steps_than_a_fixed_step(case, fmu_dir):
    scenario = load_scenario(case).with_overrides(stop_time=HORIZON)
    for spec in scenario.run_specs():
        limit = limit_reference(scenario, spec, scenario.experiment.step / 64, fmu_dir)
        for tolerance in TOLERANCES:
            assert limit.self_error < tolerance / 10  # the limit is known well enough to judge by
            result = run_cosimulation(scenario.with_overrides(algorithm="adaptive", tolerance=tolerance), spec, fmu_dir)
            assert result.complete, result.error
            error = limit.error_of(result.rows)
            assert tolerance / 30 <= error <= 3 * tolerance, f"{spec.name} TOL {tolerance:g}: error {error:.3g}"
            # a fixed step with as many macro steps as the adaptive run accepted is less
            # accurate (the work each costs in the components: benchmarks/adaptive_steps.py)
            accepted = result.settings["adaptive"]["accepted_steps"]
            fixed = run_cosimulation(scenario.with_overrides(step=HORIZON / accepted), spec, fmu_dir)
            assert limit.error_of(fixed.rows) > error, f"{spec.name} TOL {tolerance:g}"


def test_events_act_at_their_asked_times(fmu_dir):
    scenario = load_scenario("case2").with_overrides(stop_time=12.0, algorithm="adaptive", tolerance=1e-2)
    [result] = run(scenario, fmu_dir=fmu_dir)
    times = result.rows["time"]
    for t in (10.0, 11.0, 12.0):  # the disturbance on [10, 11) and the stop
        assert np.min(np.abs(times - t)) < 1e-9, t
    [event] = result.settings["events"]
    assert (event["acts_at"], event["ends_at"]) == (10.0, 11.0)
    steps = np.diff(times)
    assert steps.max() <= 0.01 * (1 + 1e-9)  # the scenario's step is the largest
    assert steps[times[1:] < 10.0].max() > 4 * steps[(times[1:] > 10.0) & (times[1:] < 10.5)].min()


def test_the_command_line_runs_it_and_reports_the_steps_taken(tmp_path, fmu_dir):
    out = tmp_path / "out"
    done = subprocess.run([EXE, "run", "case1", "--algorithm", "adaptive", "--tolerance", "1e-2", "--stop-time", "5",
                           "--out", str(out), "--fmu-dir", str(fmu_dir)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "adaptive, TOL 0.01:" in done.stdout and "accepted steps" in done.stdout
    summary = json.loads((out / "case1.json").read_text())
    taken = summary["adaptive"]
    assert summary["algorithm"] == "adaptive" and summary["tolerance"] == 0.01
    assert taken["accepted_steps"] == summary["steps"] and taken["component_steps"] >= 3 * taken["accepted_steps"]
    assert 0 < taken["shortest_step"] <= taken["longest_step"] <= 0.01


@pytest.mark.parametrize("arguments, message", [
    (["--tolerance", "0"], "experiment.tolerance must be finite and > 0, got 0.0"),
    (["--tolerance", "nan"], "experiment.tolerance must be finite and > 0, got nan"),
    (["--tolerance", "inf"], "experiment.tolerance must be finite and > 0, got inf"),
    (["--output-interval", "0.1"], "the adaptive algorithm records every step it takes"),
    (["--error-estimate"], "--error-estimate is for fixed steps"),
    (["--monolithic"], "a monolithic run has none"),
])
def test_what_the_adaptive_algorithm_cannot_take_is_refused_in_one_line(arguments, message, tmp_path):
    done = subprocess.run([EXE, "run", "case1", "--algorithm", "adaptive", *arguments, "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 2 and message in done.stderr and done.stderr.count("\n") == 1, done.stderr
    assert not (tmp_path / "out").exists()


def test_a_tolerance_without_the_adaptive_algorithm_is_refused(tmp_path):
    done = subprocess.run([EXE, "run", "case1", "--tolerance", "1e-3", "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 2 and "is the adaptive algorithm's; algorithm = 'gauss-seidel' takes none" in done.stderr
    assert not (tmp_path / "out").exists()


def test_a_run_past_its_row_limit_stops_failed_keeping_its_rows(fmu_dir):
    scenario = load_scenario("case1").with_overrides(algorithm="adaptive", tolerance=1e-2)
    [result] = run(scenario, fmu_dir=fmu_dir, max_rows=6000)  # 5001 at its largest step: allowed up front
    assert result.status == "failed" and "6,000 rows recorded, the most allowed" in result.error
    assert len(result.rows) == 6000 and result.rows["time"][-1] < 50.0


def test_a_tolerance_that_cannot_be_met_ends_the_run_failed_keeping_its_files(tmp_path, fmu_dir):
    out = tmp_path / "out"
    done = subprocess.run([EXE, "run", "case1", "--algorithm", "adaptive", "--tolerance", "1e-30", "--stop-time", "1",
                           "--out", str(out), "--fmu-dir", str(fmu_dir)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 1, done.stderr
    summary = json.loads((out / "case1.json").read_text())
    assert summary["status"] == "failed" and "the step the tolerance 1e-30 asks for fell below" in summary["error"]
    assert (out / "case1.csv").read_text().count("\n") >= 2  # the header and the start


def test_fmus_that_cannot_save_their_state_are_refused_by_name(third_party, tmp_path, fmu_dir):
    toml = tmp_path / "sine.toml"
    toml.write_text(f'name = "sine"\n[experiment]\nstop_time = 1.0\nstep = 0.1\nalgorithm = "adaptive"\n'
                    f'[components.sine]\nfmu = "{third_party["Sine"]}"\n')
    with pytest.raises(RunError, match=r"the adaptive algorithm needs canGetAndSetFMUstate, which component sine "
                                       r"\(Sine.fmu\) does not declare"):
        run(load_scenario(toml), fmu_dir=fmu_dir)
