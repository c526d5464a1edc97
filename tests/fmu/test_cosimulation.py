"""Co-simulation of plant and controller FMUs: the paper's cases, the monolithic
reference, the coupling error's order, Jacobi's delay, repeatability, failures."""
import json
from dataclasses import replace

import numpy as np
import pytest

from rijke_cosim.orchestration.config.scenario import Event, load_scenario
from rijke_cosim.orchestration.results import write_results
from rijke_cosim.orchestration.rijke.roles import state_norm
from rijke_cosim.orchestration.run import run


@pytest.fixture(scope="module")
def fmus(fmu_dir):
    return fmu_dir


@pytest.mark.parametrize("case", ["case1", "case2", "case3", "case4"])
def test_paper_cases_converge_on_the_expanded_plant(case, fmus):
    for result in run(load_scenario(case), fmu_dir=fmus):
        norm = state_norm(result)
        assert result.complete and result.rows["time"][-1] == 50.0
        assert norm[-1] < 1e-3 * norm[0], f"{result.name}: ||eta(50)|| / ||eta(0)|| = {norm[-1] / norm[0]:.3g}"
        assert bool(result.rows["controller.stability_condition_met"][0])


@pytest.mark.parametrize("algorithm, variant", [("gauss-seidel", "expanded"), ("jacobi", "expanded"),
                                                ("gauss-seidel", "kings_law")])
def test_cosimulation_equals_the_monolithic_loop_at_the_same_step(algorithm, variant, fmus):
    """FMI itself adds nothing: the same exchange in one Python loop gives the same numbers."""
    scenario = load_scenario("case2").with_overrides(algorithm=algorithm, stop_time=15.0, plant_variant=variant)
    cosim = run(scenario, fmu_dir=fmus)[0]
    mono = run(scenario, mode="monolithic")[0]
    # the same columns in the same order and of the same types, so the files compare column by column
    assert mono.rows.dtype == cosim.rows.dtype
    for name in cosim.rows.dtype.names:
        np.testing.assert_allclose(cosim.rows[name].astype(float), mono.rows[name].astype(float), rtol=1e-13,
                                   atol=1e-12, err_msg=name)


def max_error_on(result, reference, every):
    """max |eta - eta_ref| over the result's time grid (the reference is finer)."""
    ref = reference.matrix("plant.eta")[::every]
    return float(np.max(np.abs(result.matrix("plant.eta") - ref)))


def test_coupling_error_shrinks_at_first_order_for_both_algorithms(fmus):
    """Sample-and-hold coupling, the backward-difference z2' and Euler learning are all
    first order in h: the co-simulation converges to a fine monolithic reference as h^1."""
    base = load_scenario("case1").with_overrides(stop_time=4.0)
    h_ref = 0.005 / 16
    reference = run(base.with_overrides(step=h_ref), mode="monolithic")[0]
    steps = [0.02, 0.01, 0.005]
    orders = {}
    for algorithm in ("gauss-seidel", "jacobi"):
        errors = [max_error_on(run(base.with_overrides(step=h, algorithm=algorithm), fmu_dir=fmus)[0],
                               reference, round(h / h_ref)) for h in steps]
        orders[algorithm] = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
        assert errors[-1] < errors[0] / 3
    print("observed orders:", {k: np.round(v, 2).tolist() for k, v in orders.items()})
    for algorithm, observed in orders.items():
        assert observed == pytest.approx([1.0, 1.0], abs=0.2), algorithm


def test_jacobi_applies_each_command_one_step_later(fmus):
    scenario = load_scenario("case1").with_overrides(stop_time=2.0)
    gs = run(scenario, fmu_dir=fmus)[0]
    jac = run(scenario.with_overrides(algorithm="jacobi"), fmu_dir=fmus)[0]
    # in both, the controller's output after the step ending at t_n is its command of t_{n-1}...
    assert gs.settings["order"] == ["controller", "plant"]
    # ...which the Gauss-Seidel plant applied over [t_{n-1}, t_n), and the Jacobi plant over [t_n, t_{n+1}).
    # So the Jacobi plant's first step runs on the command of initialisation, computed from
    # the same measurement: the first samples agree, later ones drift apart by O(h).
    np.testing.assert_array_equal(gs.matrix("plant.eta")[:2], jac.matrix("plant.eta")[:2])
    assert not np.allclose(gs.matrix("plant.eta")[5:], jac.matrix("plant.eta")[5:], rtol=1e-9)
    mono_delay = run(scenario.with_overrides(algorithm="jacobi"), mode="monolithic")[0]
    np.testing.assert_allclose(jac.matrix("plant.eta"), mono_delay.matrix("plant.eta"), rtol=1e-13, atol=1e-13)


def test_results_are_bit_identical_across_runs(fmus, tmp_path):
    scenario = load_scenario("case2").with_overrides(stop_time=12.0)
    for out in ("a", "b"):
        write_results(run(scenario, fmu_dir=fmus)[0], tmp_path / out, plots=False)
    assert (tmp_path / "a" / "case2.csv").read_bytes() == (tmp_path / "b" / "case2.csv").read_bytes()
    a, b = (json.loads((tmp_path / d / "case2.json").read_text()) for d in ("a", "b"))
    for timing in ("wall_time_s", "steps_per_second"):
        a.pop(timing), b.pop(timing)
    assert a == b


def test_divergence_guard_stops_and_keeps_the_results(fmus, tmp_path):
    scenario = load_scenario("open_loop")
    scenario = replace(scenario, experiment=replace(scenario.experiment, max_state_norm=10.0))
    result = run(scenario, out_dir=tmp_path, fmu_dir=fmus)[0]
    assert result.status == "diverged" and "max_state_norm" in result.error
    assert 0 < result.rows["time"][-1] < 50
    summary = json.loads((tmp_path / "open_loop.json").read_text())
    assert summary["complete"] is False and summary["status"] == "diverged"
    assert (tmp_path / "open_loop.csv").read_text().count("\n") == len(result.rows) + 1


def test_fmu_error_mid_run_keeps_partial_results_marked_incomplete(fmus, tmp_path):
    scenario = replace(load_scenario("case1"), events=(Event(2.0, "plant.disturbance", float("nan")),))
    result = run(scenario, out_dir=tmp_path, fmu_dir=fmus)[0]
    assert result.status == "failed"
    assert result.error.startswith("plant: doStep: input disturbance[1] = nan at t = 2 is not finite")
    assert result.rows["time"][-1] == pytest.approx(2.0)
    summary = json.loads((tmp_path / "case1.json").read_text())
    assert summary["complete"] is False and "disturbance[1]" in summary["error"]
    assert summary["settling_time_0.1pct"] is None


def test_output_selection_records_only_what_is_asked(fmus):
    scenario = replace(load_scenario("case1").with_overrides(stop_time=1.0),
                       outputs=("plant.eta", "controller.k1"))
    result = run(scenario, fmu_dir=fmus)[0]
    assert result.rows.dtype.names == ("time", "plant.eta[1]", "plant.eta[2]", "controller.k1")
    assert len(result.rows) == 101


def test_output_interval_thins_the_rows(fmus):
    scenario = replace(load_scenario("case1"), experiment=replace(
        load_scenario("case1").experiment, stop_time=2.0, output_interval=0.1))
    result = run(scenario, fmu_dir=fmus)[0]
    np.testing.assert_allclose(result.rows["time"], np.arange(21) * 0.1)
    dense = run(load_scenario("case1").with_overrides(stop_time=2.0), fmu_dir=fmus)[0]
    np.testing.assert_array_equal(result.rows["plant.eta[1]"], dense.rows["plant.eta[1]"][::10])
