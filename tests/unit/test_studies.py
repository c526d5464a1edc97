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
