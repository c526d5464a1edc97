"""The adaptive loop (cosim/adaptive.py) on a loop whose limit h -> 0 is known in closed
form: a first-order plant x' = -a x + u + d, stepped exactly with its inputs held, and a
sampled proportional controller u = -k x. Its limit is x' = -(a + k) x + d."""
from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.mock_slave import MockSlave

from rijke_cosim.orchestration.cosim.adaptive import AdaptiveExecution, ErrorNorm, StepControl
from rijke_cosim.orchestration.cosim.errors import RunError, StopRun
from rijke_cosim.orchestration.cosim.execution import FAILED
from rijke_cosim.orchestration.cosim.manipulators import Action, EventSchedule
from rijke_cosim.orchestration.cosim.master import Master
from rijke_cosim.orchestration.cosim.observers import Recorder
from rijke_cosim.orchestration.cosim.structure import SystemStructure, connect

A, K, X0 = 0.5, 1.5, 1.0
C = A + K
EVENT = (0.3137, 0.6)  # d = 1 on [0.3137, 0.6): on no step's grid
LARGEST = 0.1


def plant_step(t, h, u, state):
    x = state.get("x", X0)
    decay = math.exp(-A * h)
    state["x"] = decay * x + (1 - decay) / A * (u["u"] + u["d"])
    return {"x": state["x"]}


def controller_step(t, h, u, state):
    return {"u": -K * u["x"]}


def limit(t: np.ndarray) -> np.ndarray:
    """x' = -C x + d, x(0) = X0, d = 1 on EVENT: the loop's limit h -> 0."""
    start, end = EVENT
    x = X0 * np.exp(-C * t)
    on = (1 - np.exp(-C * (np.clip(t, start, None) - start))) / C
    off = (1 - np.exp(-C * (np.clip(t, end, None) - end))) / C
    return x + on - off


def loop(tolerance: float, stop_time: float = 3.0):
    plant = MockSlave("plant", inputs=("u", "d"), outputs=("x",), step=plant_step)
    plant._outputs[:] = X0
    controller = MockSlave("controller", inputs=("x",), outputs=("u",), step=controller_step, feedthrough=True)
    comps = {"plant": plant, "controller": controller}
    master = Master(comps, SystemStructure(comps, connect("plant.x", "controller.x", comps)
                                           + connect("controller.u", "plant.u", comps)))
    master.initialize(0.0, stop_time, {})
    controller.do_step(0.0, 0.0)  # u(0) = -K x(0): the sampled law's first command
    master.algorithm.links.transfer_all()
    recorder = Recorder([("x", np.float64)], [(lambda: plant.output_values()[:1], 0, 1)], capacity=4)
    schedule = EventSchedule([Action(0, "plant", "d", 1.0, time=EVENT[0]),
                              Action(0, "plant", "d", None, restore=True, time=EVENT[1])], comps)
    norm = ErrorNorm(lambda: plant.output_values()[:1].copy(), [True])
    execution = AdaptiveExecution(master, 0.0, stop_time, StepControl(tolerance, LARGEST), norm,
                                  [recorder], [schedule])
    execution.run()
    return execution, recorder.rows()


@pytest.mark.parametrize("tolerance", [1e-2, 1e-3, 1e-4])
def test_the_error_against_the_limit_stays_within_the_tolerance(tolerance):
    _, rows = loop(tolerance)
    error = np.max(np.abs(rows["x"] - limit(rows["time"]))) / X0
    assert error <= 3 * tolerance
    assert error >= tolerance / 30  # the steps are no finer than the tolerance asks


def test_halving_the_tolerance_halves_the_error_and_doubles_the_steps():
    (coarse_run, coarse), (fine_run, fine) = loop(1e-3), loop(1e-4)
    errors = [np.max(np.abs(r["x"] - limit(r["time"]))) for r in (coarse, fine)]
    assert 5 <= errors[0] / errors[1] <= 20  # proportional to the tolerance: error per unit step
    assert 5 <= fine_run.record.accepted / coarse_run.record.accepted <= 20


def test_events_act_at_their_asked_times_and_steps_lie_on_the_ladder():
    execution, rows = loop(1e-3)
    times = rows["time"]
    for t in (*EVENT, 3.0):
        assert np.min(np.abs(times - t)) <= 1e-12, t  # a communication point at every event and the stop
    steps = np.diff(times)
    rungs = np.log2(LARGEST / steps)
    ends_at_a_stop = np.isin(np.round(times[1:], 9), np.round([*EVENT, 3.0], 9))
    on_ladder = np.abs(rungs - np.round(rungs)) < 1e-6
    assert np.all(on_ladder | ends_at_a_stop)
    assert steps.max() <= LARGEST * (1 + 1e-12)
    record = execution.record
    assert record.accepted == len(times) - 1 and record.component_steps == 3 * (record.accepted + record.rejected)


def test_every_state_saved_for_a_step_is_freed():
    execution, _ = loop(1e-3)
    taken = execution.record.accepted + execution.record.rejected
    assert [c.states_freed for c in execution.master.components.values()] == [taken, taken]


def test_the_steps_grow_where_the_loop_has_settled():
    _, rows = loop(1e-3, stop_time=8.0)
    steps = np.diff(rows["time"])
    assert steps[rows["time"][1:] > 6.0].min() > 4 * steps[rows["time"][1:] < 1.0].min()


def test_a_tolerance_that_cannot_be_met_fails_naming_it():
    with pytest.raises(StopRun, match=r"the step the tolerance 1e-30 asks for fell below") as stop:
        loop(1e-30)
    assert stop.value.status == FAILED


@pytest.mark.parametrize("tolerance", [0.0, -1e-3, math.nan, math.inf])
def test_a_tolerance_that_is_not_finite_and_positive_is_refused(tolerance):
    with pytest.raises(RunError, match="the tolerance must be a finite number > 0"):
        StepControl(tolerance, LARGEST)
