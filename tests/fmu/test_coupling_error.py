"""``run --error-estimate``: the coupling error a run estimates for itself (from the same
scenario at 2h and 4h) against the error measured against the same co-simulation at
h/16, on the paper's cases; the estimate over time in the CSV; the refusals."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rijke_cosim import load_scenario, run
from rijke_cosim.orchestration.cosim.errors import RunError
from rijke_cosim.orchestration.results import read_result_csv
from rijke_cosim.orchestration.run import run_cosimulation


@pytest.mark.parametrize("h", [0.01, 0.02, 0.05])
@pytest.mark.parametrize("case", ["case1", "case2", "case3", "case4"])
def test_the_estimate_is_within_a_factor_3_of_the_error_measured_at_h_over_16(case, h, fmu_dir):
    scenario = load_scenario(case).with_overrides(step=h)
    results = run(scenario, fmu_dir=fmu_dir, error_estimate=True)
    for spec, result in zip(scenario.run_specs(), results, strict=True):
        estimated = result.summary["coupling_error"]
        assert isinstance(estimated, dict), estimated
        reference = run_cosimulation(scenario.with_overrides(step=h / 16, output_interval=h), spec, fmu_dir)
        assert reference.complete and np.allclose(reference.rows["time"], result.rows["time"], rtol=0, atol=1e-9)
        assert set(estimated["largest"]) >= {"plant.eta[1]", "plant.eta_dot[1]", "controller.actuator[1]"}
        for column, value in estimated["largest"].items():
            measured = np.max(np.abs(result.rows[column] - reference.rows[column]))
            if measured > 1e-12 * np.ptp(reference.rows[column]):  # above round-off
                assert measured / 3 <= value <= 3 * measured, f"{spec.name} {column}: {value:.3g} vs {measured:.3g}"


def test_the_estimate_over_time_goes_into_the_csv(fmu_dir, tmp_path):
    scenario = load_scenario("case2").with_overrides(stop_time=20.0)
    [result] = run(scenario, tmp_path, fmu_dir=fmu_dir, error_columns=True, plots=False)
    rows = read_result_csv(tmp_path / "case2.csv")
    at_2h = run_cosimulation(scenario.with_overrides(step=0.02), fmu_dir=fmu_dir)
    on_grid = np.isin(np.rint(rows["time"] / 0.01).astype(int), np.rint(at_2h.rows["time"] / 0.01).astype(int))
    assert on_grid.sum() == len(at_2h.rows)
    for column in ("plant.eta[1]", "plant.eta_dot[2]", "controller.actuator[2]"):
        expected = np.abs(rows[column][on_grid] - at_2h.rows[column])
        np.testing.assert_allclose(rows[f"coupling_error.{column}"][on_grid], expected, rtol=0, atol=1e-15)
        assert np.max(expected) == pytest.approx(result.summary["coupling_error"]["largest"][column], rel=1e-12)
    between = ~on_grid
    assert np.all(np.isfinite(rows["coupling_error.plant.eta[1]"][between]))


@pytest.mark.parametrize("arguments, message", [
    (["--stop-time", "50.01"], "must be a whole multiple of 4h = 0.04"),
    (["--monolithic"], "a monolithic run has no coupling"),
])
def test_a_run_that_cannot_be_estimated_is_refused_before_it_starts(arguments, message, tmp_path):
    done = subprocess.run([str(Path(sys.executable).with_name("rijke-cosim")), "run", "case1", "--error-estimate",
                           "--out", str(tmp_path / "out"), *arguments], capture_output=True, text=True, timeout=300)
    assert done.returncode == 2 and message in done.stderr and done.stderr.count("\n") == 1, done.stderr
    assert not (tmp_path / "out").exists()


def test_columns_without_a_csv_to_write_them_into_are_refused(fmu_dir):
    with pytest.raises(ValueError, match="give out_dir"):
        run(load_scenario("case1"), fmu_dir=fmu_dir, error_columns=True)


def test_a_step_whose_double_diverges_says_so_instead_of_an_estimate(fmu_dir):
    with pytest.raises(RunError, match="whole multiple of 4h"):
        run(load_scenario("case1").with_overrides(stop_time=0.9, step=0.3), error_estimate=True, fmu_dir=fmu_dir)
    scenario = load_scenario("case1").with_overrides(step=0.2, stop_time=48.0)
    [result] = run(scenario, fmu_dir=fmu_dir, error_estimate=True)
    assert result.complete  # near the largest stable step: the run at 2h = 0.4 diverges
    assert result.summary["coupling_error"].startswith("not estimated: the run at 2h = 0.4 ended diverged")
