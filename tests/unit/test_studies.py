"""The largest-converging-step study."""
from rijke_cosim.orchestration.config.scenario import load_scenario
from rijke_cosim.orchestration.studies import largest_converging_step


def test_bisection_brackets_the_step_limit():
    scenario = load_scenario("case1").with_overrides(stop_time=20.0)
    [limit] = largest_converging_step(scenario, mode="monolithic")
    assert limit.largest_step is not None and limit.largest_step > 0.01
    passed = [h for h, ok in limit.tried if ok]
    failed = [h for h, ok in limit.tried if not ok]
    assert limit.largest_step in passed
    assert all(ok for h, ok in limit.tried if h <= limit.largest_step)  # everything below converged
    assert failed and min(failed) > limit.largest_step
    # the bracket is one step count wide: h = 20/n and 20/(n - 1)
    n = round(20.0 / limit.largest_step)
    assert abs(min(failed) - 20.0 / (n - 1)) < 1e-12


def test_a_studys_caption_names_its_scenario_design_and_what_it_fixes():
    from rijke_cosim.orchestration.config.study import parse_study
    from rijke_cosim.orchestration.sweep import study_caption

    grid = parse_study({"name": "small", "scenario": "case1", "set": {"stop_time": 10.0},
                        "grid": {"step": [0.01, 0.05], "controller.mass_scale": [1.0, 1.25]}})
    assert study_caption(grid, 4) == ("study small: 4 runs of scenario case1, a grid over step, "
                                      "controller.mass_scale; fixed: stop_time = 10.0")
    sample = parse_study({"name": "mc", "scenario": "case2", "monte_carlo": {
        "samples": 3, "seed": 1, "parameters": {"plant.tau": {"uniform": [0.08, 0.15]}}}})
    assert study_caption(sample, 2) == "study mc: 2 runs of scenario case2, a Monte Carlo sample over plant.tau"
