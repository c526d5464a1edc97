"""Two kinds of result that one-line changes slipped past: figures of merit computed in
blocks (a long run's rows as the recorder hands them on), which must equal the same
figures worked out here over all rows at once, in plain Python, with the event that
decides each figure (the last sample above a settling threshold, the peak command, a
NaN) on, just before and just after every block boundary; and criteria that decide an
outcome (settled, converged, on the grid, dividing the horizon), each tested on both
sides of its boundary."""
import math

import numpy as np
import pytest

from rijke_cosim.controller.performance import ModalFigures, settling_time
from rijke_cosim.orchestration.config.scenario import ScenarioError, load_scenario
from rijke_cosim.orchestration.config.timing import event_step, on_grid
from rijke_cosim.orchestration.rijke.summary import RunFigures

FIELDS = ["plant.eta[1]", "plant.eta[2]", "controller.actuator[1]", "controller.actuator[2]", "controller.k1",
          "controller.k2", "controller.cost", "controller.d_hat[1]", "controller.d_hat[2]",
          "controller.stability_condition_met"]
ROLES = {"plant": "plant", "controller": "controller"}
ROWS = 24


def settled_by_hand(time, norm, fraction):
    """After the last sample that is not below fraction * norm[0] (NaN is not below):
    the next sample's time; none such: the first time; the last sample: not settled."""
    above = [i for i, value in enumerate(norm) if not value < fraction * norm[0]]
    if not above:
        return time[0]
    return None if above[-1] == len(norm) - 1 else time[above[-1] + 1]


def run_with_event(k: int, nan: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """ROWS samples: ||eta|| 1 at the start, 0.5 up to row k, 1e-4 after (so the last
    sample above both thresholds is row k; NaN there if ``nan``); the peak command at row
    k; gains, cost and estimates changing every row; the stability flag 1 then 0."""
    time = 0.25 * np.arange(ROWS)
    block = np.zeros((ROWS, len(FIELDS)))
    norm = np.where(np.arange(ROWS) <= k, 0.5, 1e-4)
    norm[0] = 1.0
    if nan:
        norm[k] = math.nan
    block[:, 0], block[:, 1] = 0.6 * norm, 0.8 * norm  # ||(0.6, 0.8) n|| = n
    block[:, 2] = np.sin(np.arange(ROWS))
    block[:, 3] = -0.5 * np.cos(np.arange(ROWS))
    block[k, 3] = -7.0  # the peak |u|
    block[:, 4:9] = np.arange(ROWS)[:, None] * [0.1, -0.2, 0.3, 0.01, -0.02] + [1, 1, 0, 0, 0]
    block[:, 9] = (np.arange(ROWS) == 0)
    return time, block


def by_hand(time, block, complete=True):
    norm = [math.hypot(a, b) for a, b in block[:, :2].tolist()]
    settled = {key: settled_by_hand(time.tolist(), norm, f) for key, f in ModalFigures.KEYS.items()}
    return {
        "eta_norm_initial": norm[0], "eta_norm_final": norm[-1] if math.isfinite(norm[-1]) else None,
        **settled, "converged_0.1pct": complete and norm[-1] < 1e-3 * norm[0],
        "peak_abs_actuator": max(abs(v) for v in block[:, 2:4].ravel().tolist()),
        "final_k1": block[-1, 4], "final_k2": block[-1, 5], "final_cost": block[-1, 6],
        "final_d_hat": block[-1, 7:9].tolist(), "stability_condition_met": bool(block[0, 9]),
    }


def in_blocks(time, block, size, complete=True):
    figures = RunFigures(ROLES, FIELDS)
    for start in range(0, len(time), size):
        figures.update(time[start:start + size], block[start:start + size])
    return figures.figures(complete)


@pytest.mark.parametrize("size", [1, 2, 3, 5, 7, 12, ROWS])
def test_figures_in_blocks_equal_all_rows_at_once_with_the_event_at_every_boundary(size):
    events = sorted({k for edge in range(size, ROWS, size) for k in (edge - 1, edge, edge + 1) if k < ROWS}
                    | {1, ROWS - 2, ROWS - 1})
    for k in events:
        for nan in (False, True):
            time, block = run_with_event(k, nan)
            got, expected = in_blocks(time, block, size), by_hand(time, block)
            for key, value in expected.items():
                assert got[key] == pytest.approx(value, nan_ok=True), (size, k, nan, key)


def test_the_settling_criterion_is_strict_below_the_threshold():
    time = np.array([0.0, 1.0, 2.0, 3.0])
    threshold = 0.01
    assert settling_time(time, np.array([1.0, 0.5, threshold, 0.0]), threshold) == 3.0  # at it: still above
    assert settling_time(time, np.array([1.0, 0.5, np.nextafter(threshold, 0), 0.0]), threshold) == 2.0
    assert settling_time(time, np.array([1.0, 1e-3, 1e-4, 1e-5]), threshold) == 1.0
    assert math.isnan(settling_time(time, np.array([1.0, 1e-3, 1e-4, threshold]), threshold))  # above at the end
    assert settling_time(time[1:], np.array([1.0, 0.5, 0.2]), 2.0) == 1.0  # never above: the first time


@pytest.mark.parametrize("final, complete, converged", [
    (np.nextafter(1e-3, 0), True, True),   # just below 0.1 % of the start
    (1e-3, True, False),                   # at it
    (np.nextafter(1e-3, 1), True, False),  # just above
    (1e-6, False, False),                  # settled, but the run did not end
])
def test_what_counts_as_converged(final, complete, converged):
    time = np.array([0.0, 1.0])
    eta = np.array([[1.0, 0.0], [final, 0.0]])
    assert ModalFigures().update(time, eta).figures(complete)["converged_0.1pct"] is converged


@pytest.mark.parametrize("t, on", [
    (10.0, True), (10.0 + 0.5e-9 * 0.01 * 1000, True),  # n = 1000: within 1e-9 n of a whole n
    (10.0 + 2e-9 * 0.01 * 1000, False), (10.005, False),
])
def test_an_event_time_is_on_the_grid_to_rounding_only(t, on):
    # 1e-9 of the step count: what summing or scaling a step leaves, not a real offset
    assert on_grid(t, 0.0, 0.01) is on
    assert event_step(t, 0.0, 0.01) == (1000 if on else 1001)


@pytest.mark.parametrize("steps, divides", [(5000 + 0.5e-6, True), (5000 + 2e-6, False), (4999.5, False)])
def test_a_step_divides_the_horizon_to_rounding_only(steps, divides):
    # a step the user writes (0.01) divides 50 to rounding; one that is off by more is refused
    step = 50.0 / steps
    if divides:
        assert load_scenario("case1").with_overrides(step=step).experiment.n_steps == 5000
    else:
        with pytest.raises(ScenarioError, match="does not divide the horizon"):
            load_scenario("case1").with_overrides(step=step)


def test_a_studys_line_counts_every_run_once_by_how_it_ended():
    from rijke_cosim.orchestration.cli.sweep import outcome_counts

    rows = [{"status": "complete", "converged_0.1pct": True}, {"status": "complete", "converged_0.1pct": False},
            {"status": "diverged", "converged_0.1pct": False}, {"status": "error", "converged_0.1pct": None}]
    assert outcome_counts(rows) == ("4 runs: 1 converged to 0.1 %, 1 complete but not settled to 0.1 % by the "
                                    "horizon, 2 failed or diverged")


def test_the_growth_fit_in_blocks_is_the_least_squares_line_of_log_norm():
    from rijke_cosim.controller.performance import GrowthFit

    t = np.linspace(3.0, 53.0, 501)
    norm = 0.4 * np.exp(0.21 * t) * (1.3 + np.sin(2.9 * t))
    norm[[7, 100]] = [0.0, np.nan]  # not fitted: no logarithm
    keep = np.isfinite(norm) & (norm > 0)
    rate, offset = np.polyfit(t[keep], np.log(norm[keep]), 1)  # numpy's fit, all at once
    for size in (1, 7, 100, 501):
        fit = GrowthFit()
        for start in range(0, len(t), size):
            fit.update(t[start:start + size], norm[start:start + size])
        got_rate, got_offset, _ = fit.fit()
        assert got_rate == pytest.approx(rate, rel=1e-10) and got_offset == pytest.approx(offset, rel=1e-10)


def test_a_run_grows_exponentially_where_a_line_explains_four_fifths_of_log_norm():
    # each side of the criterion, with the share explained computed here by numpy
    t = np.linspace(0.0, 50.0, 501)
    wiggle = np.sin(1.7 * t)
    sides = set()
    for amplitude in np.linspace(0.5, 4.0, 36):
        log_norm = 0.05 * t + amplitude * wiggle
        residual = log_norm - np.polyval(np.polyfit(t, log_norm, 1), t)
        explained = 1 - residual.dot(residual) / np.sum((log_norm - log_norm.mean()) ** 2)
        figures = ModalFigures().update(t, np.column_stack([np.exp(log_norm), 0 * t])).growth_figures()
        assert figures["growth_fit_r2"] == pytest.approx(explained, abs=1e-9)
        assert (figures["growth_rate"] is not None) is bool(explained >= 0.8)
        sides.add(bool(explained >= 0.8))
    assert sides == {True, False}
