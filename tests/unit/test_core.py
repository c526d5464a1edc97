"""The generic co-simulation core with mock slaves (tests/helpers/mock_slave.py), no FMU: the
algorithms against sampled solutions written out here, the orders, the loop with its
observers and manipulators, interrupts, rollback and the error paths."""
import math
import signal

import numpy as np
import pytest
from helpers.mock_slave import MockSlave

from rijke_cosim.orchestration.cosim.errors import (
    EXIT_FAILED,
    EXIT_USAGE,
    ComponentError,
    CosimError,
    RunError,
    StopRun,
    StructureError,
)
from rijke_cosim.orchestration.cosim.execution import COMPLETE, DIVERGED, FAILED, INTERRUPTED, Execution, run_to_end
from rijke_cosim.orchestration.cosim.manipulators import Action, EventSchedule
from rijke_cosim.orchestration.cosim.master import Master
from rijke_cosim.orchestration.cosim.observers import DivergenceGuard, Recorder
from rijke_cosim.orchestration.cosim.structure import SystemStructure, connect, connect_by_name

H = 0.1


def ramp(t, h, u, state):
    return {"y": t + h}  # the source's output after its step: its end time


def integrate(t, h, u, state):
    state["x"] = state.get("x", 0.0) + h * u["u"]
    return {"x": state["x"]}


def double(t, h, u, state):
    return {"y": 2.0 * u["u"]}


def source_and_integrator(calls=None, **integrator):
    return {"src": MockSlave("src", outputs=("y",), step=ramp, feedthrough=True, calls=calls),
            "integ": MockSlave("integ", inputs=("u",), outputs=("x",), step=integrate, calls=calls, **integrator)}


def master_of(comps, connections, algorithm="gauss-seidel", order=None, initial_exchange=True):
    return Master(comps, SystemStructure(comps, connections, order), algorithm, initial_exchange)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_algorithms_against_the_sampled_solution(algorithm):
    comps = source_and_integrator()
    master = master_of(comps, connect("src.y", "integ.u", comps), algorithm)
    master.initialize(0.0, 1.0, {})
    x = []
    for n in range(10):
        master.step(n * H, H)
        x.append(comps["integ"].output_values()[0])
    t_end = H * np.arange(1, 11)  # the source's output after each step: t_(n+1)
    # Gauss-Seidel: the integrator steps from t_n with u = y(t_(n+1)), already there;
    # Jacobi: with u = y(t_n), exchanged after the previous step (y(0) = 0: not stepped)
    u = t_end if algorithm == "gauss-seidel" else np.r_[0.0, t_end[:-1]]
    np.testing.assert_allclose(x, np.cumsum(H * u), rtol=1e-13)


def test_a_feedthrough_component_steps_before_the_one_it_feeds():
    calls = []
    comps = {"integ": MockSlave("integ", inputs=("u",), outputs=("x",), step=integrate, calls=calls),
             "gain": MockSlave("gain", inputs=("u",), outputs=("y",), step=double, feedthrough=True, calls=calls)}
    structure = SystemStructure(comps, connect("gain.y", "integ.u", comps) + connect("integ.x", "gain.u", comps))
    assert structure.order == ["gain", "integ"]
    assert structure.initialization_order == ["integ", "gain"]  # no feedthrough: leaves first
    master = Master(comps, structure)
    master.initialize(0.0, 1.0, {"integ": {"u": 0.5}})
    exits = [c for c in calls if c[0] == "exit"]
    assert [c[1] for c in exits] == ["integ", "gain"]
    master.step(0.0, H)
    assert [c[1] for c in calls if c[0] == "step"] == ["gain", "integ"]


def test_initial_exchange_on_and_off():
    for exchange, expected in ((True, 0.3), (False, 0.0)):
        comps = {"a": MockSlave("a", outputs=("y",)), "b": MockSlave("b", inputs=("u",), outputs=("x",))}
        comps["a"].output_values()[0] = 0.3  # the output a has after initialisation
        master = master_of(comps, connect("a.y", "b.u", comps), initial_exchange=exchange)
        master.initialize(0.0, 1.0, {})
        assert comps["b"].inputs["u"] == expected


def test_structure_errors_name_the_fault():
    comps = {"a": MockSlave("a", inputs=("u",), outputs=("y",), feedthrough=True),
             "b": MockSlave("b", inputs=("u",), outputs=("y",), feedthrough=True)}
    with pytest.raises(StructureError, match="algebraic loop"):
        SystemStructure(comps, connect("a.y", "b.u", comps) + connect("b.y", "a.u", comps))
    with pytest.raises(StructureError, match="driven twice"):
        SystemStructure(comps, connect("a.y", "b.u", comps) * 2)
    with pytest.raises(StructureError, match="not an input"):
        SystemStructure(comps, connect("a.y", "b.y", comps))
    with pytest.raises(StructureError, match="exactly once"):
        SystemStructure(comps, [], order=["a"])
    with pytest.raises(StructureError, match="unknown component"):
        connect("c.y", "a.u", comps)
    mirror = {"a": comps["a"], "c": MockSlave("c", inputs=("y",), outputs=("u",))}
    assert {(c.source, c.output, c.target) for c in connect_by_name("a", "c", mirror)} == {
        ("a", "y", "c"),
        ("c", "u", "a"),
    }
    with pytest.raises(StructureError, match="share no variable name"):
        connect_by_name("a", "b", comps)
    with pytest.raises(StructureError, match="algorithm must be one of gauss-seidel, jacobi"):
        master_of(comps, [], algorithm="newton")


class Watch:
    def __init__(self, interval):
        self.interval, self.seen = interval, []

    def start(self, t):
        self.seen.append(("start", t))

    def observe(self, steps, t):
        self.seen.append((steps, round(t, 12)))


def test_the_loop_calls_observers_at_their_interval_and_manipulators_before_their_step():
    comps = source_and_integrator()
    master = master_of(comps, connect("src.y", "integ.u", comps))
    master.initialize(0.0, 1.0, {})
    every, third = Watch(1), Watch(3)
    events = EventSchedule([Action(4, "src", "gain", 5.0), Action(6, "src", "gain", None, restore=True)], comps)
    gains = Watch(1)
    gains.observe = lambda steps, t: gains.seen.append(comps["src"].parameters["gain"])
    execution = Execution(master, 0.0, H, 8, [every, third, gains], [events])
    assert run_to_end(execution, lambda: 0.0) [:2] == (COMPLETE, "")
    assert execution.steps == 8
    assert every.seen == [("start", 0.0)] + [(n, round(n * H, 12)) for n in range(1, 9)]
    assert third.seen == [("start", 0.0), (3, 0.3), (6, 0.6)]
    # set before step 4 (after 4 steps), put back before step 6
    assert gains.seen[1:] == [1.0, 1.0, 1.0, 1.0, 5.0, 5.0, 1.0, 1.0]


def test_a_failing_component_ends_the_run_as_failed_with_its_steps_kept():
    comps = source_and_integrator(fail_at=0.5)
    master = master_of(comps, connect("src.y", "integ.u", comps))
    master.initialize(0.0, 1.0, {})
    recorder = Recorder.of_components(comps, [("integ.x", "integ", "x")], capacity=11)
    execution = Execution(master, 0.0, H, 10, [recorder])
    status, error, _ = run_to_end(execution, lambda: recorder.last_time, (ComponentError,))
    assert (status, execution.steps, recorder.n_rows) == (FAILED, 5, 6)
    assert "doStep at t = 0.5 failed" in error
    assert recorder.last_time == pytest.approx(0.5)
    with pytest.raises(ComponentError):  # not a listed failure: the caller sees it
        run_to_end(Execution(master, 0.5, H, 1), lambda: 0.0)


@pytest.mark.parametrize("p, diverges", [(5.0, False), (np.nextafter(5.0, 6.0), True)])
def test_the_divergence_guard_at_its_bound(p, diverges):
    # a norm at the bound is within it; the next double above is not
    comps = {"a": MockSlave("a", outputs=("p", "q"), step=lambda t, h, u, s: {"p": p, "q": 0.0})}
    master = master_of(comps, [])
    master.initialize(0.0, 1.0, {})
    recorder = Recorder.of_components(comps, [("a.p", "a", "p"), ("a.q", "a", "q")], capacity=11)
    execution = Execution(master, 0.0, H, 10, [recorder, DivergenceGuard(recorder, ["a.p", "a.q"], 5.0, "a.z")])
    status, error, _ = run_to_end(execution, lambda: recorder.last_time)
    assert (status == DIVERGED, execution.steps) == (diverges, 1 if diverges else 10), error


def test_the_divergence_guard_stops_at_the_first_norm_over_its_bound_or_nan():
    for value, expected_steps in ((2.0, 3), (math.nan, 1)):
        comps = {"a": MockSlave("a", outputs=("p", "q"),
                                step=lambda t, h, u, s, v=value: {"p": v * (t + h) / H, "q": 0.0})}
        master = master_of(comps, [])
        master.initialize(0.0, 1.0, {})
        recorder = Recorder.of_components(comps, [("a.p", "a", "p"), ("a.q", "a", "q")], capacity=11)
        guard = DivergenceGuard(recorder, ["a.p", "a.q"], 5.0, "a.z")
        execution = Execution(master, 0.0, H, 10, [recorder, guard])
        status, error, _ = run_to_end(execution, lambda recorder=recorder: recorder.last_time)
        assert (status, execution.steps) == (DIVERGED, expected_steps), error
        assert "||a.z||" in error and "max_state_norm = 5" in error


def test_an_observer_may_end_the_run_with_its_own_status():
    comps = source_and_integrator()
    master = master_of(comps, connect("src.y", "integ.u", comps))
    master.initialize(0.0, 1.0, {})
    stopper = Watch(1)

    def observe(steps, t):
        if steps == 2:
            raise StopRun("settled", "settled at t = 0.2")
    stopper.observe = observe
    execution = Execution(master, 0.0, H, 10, [stopper])
    assert run_to_end(execution, lambda: 0.2)[:2] == ("settled", "settled at t = 0.2")
    assert execution.steps == 2


def test_ctrl_c_during_a_step_stops_at_the_next_step_boundary():
    def interrupting(t, h, u, state):
        if abs(t - 0.3) < 1e-12:
            signal.raise_signal(signal.SIGINT)  # the flag handler runs; nothing is raised here
        return {"y": t + h}

    comps = {"src": MockSlave("src", outputs=("y",), step=interrupting)}
    master = master_of(comps, [])
    master.initialize(0.0, 1.0, {})
    execution = Execution(master, 0.0, H, 10)
    before = signal.getsignal(signal.SIGINT)
    status, error, _ = run_to_end(execution, lambda: (execution.steps) * H)
    assert status == INTERRUPTED and execution.steps == 4  # the step from 0.3 completed
    assert "interrupted by the user at t = 0.4" in error
    assert signal.getsignal(signal.SIGINT) is before  # put back


def test_rollback_through_the_master_repeats_the_same_outputs():
    comps = source_and_integrator()
    master = master_of(comps, connect("src.y", "integ.u", comps))
    master.initialize(0.0, 1.0, {})
    for n in range(3):
        master.step(n * H, H)
    saved = master.get_state()
    first = []
    for n in range(3, 6):
        master.step(n * H, H)
        first.append(comps["integ"].output_values()[0])
    master.set_state(saved)
    again = []
    for n in range(3, 6):
        master.step(n * H, H)
        again.append(comps["integ"].output_values()[0])
    assert again == first


def test_every_user_facing_error_says_how_the_command_line_ends():
    assert issubclass(StructureError, CosimError) and StructureError.exit_code == EXIT_USAGE
    assert RunError.exit_code == EXIT_USAGE and ComponentError.exit_code == EXIT_FAILED
    from rijke_cosim.orchestration.build import BuildError
    from rijke_cosim.orchestration.config.scenario import ScenarioError
    from rijke_cosim.orchestration.config.schema import SchemaError
    from rijke_cosim.orchestration.config.study import StudyError
    from rijke_cosim.orchestration.results import OutputBusy

    assert all(issubclass(e, CosimError) for e in (BuildError, ScenarioError, SchemaError, StudyError, OutputBusy))
    assert (BuildError.exit_code, BuildError.label) == (EXIT_FAILED, "build failed")
