"""The master's hot loop as one list of FMI calls made in C (orchestration/cosim/call_lists.py,
call_list.c): used for this project's FMUs of both versions and for third-party FMUs, with
the results of the steps through Python (the same calls, so bit for bit), the same errors,
and malformed lists refused."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from helpers import paths
from helpers.recording import recorded_steps

from rijke_cosim.orchestration.config.scenario import Event, load_scenario
from rijke_cosim.orchestration.cosim import call_lists
from rijke_cosim.orchestration.cosim.fmu import open_component
from rijke_cosim.orchestration.cosim.master import Master
from rijke_cosim.orchestration.cosim.structure import SystemStructure, connect
from rijke_cosim.orchestration.run import run_cosimulation

THIRD_PARTY = paths.THIRD_PARTY


@pytest.fixture
def counted_steps(monkeypatch):
    """How many communication steps went through a call list."""
    count = [0]
    step = call_lists.CompiledStep.step

    def counting(self, t, h):
        count[0] += 1
        step(self, t, h)

    monkeypatch.setattr(call_lists.CompiledStep, "step", counting)
    return count


def through_python(monkeypatch, run):
    """``run()`` with the algorithms stepping through Python, as without the extension."""
    with monkeypatch.context() as m:
        m.setattr(call_lists, "CallList", None)
        return run()


def assert_same_rows(a: np.ndarray, b: np.ndarray) -> None:
    assert a.dtype.names == b.dtype.names and len(a) == len(b)
    for name in a.dtype.names:
        assert np.array_equal(a[name], b[name]), name


def test_the_extension_is_built():
    # without it every run would step through Python, slower and silently so
    assert call_lists.CallList is not None


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("versions", [("2.0", "2.0"), ("3.0", "3.0"), ("2.0", "3.0")])
def test_case1_through_a_call_list_equals_the_steps_through_python(fmu_dir, monkeypatch, counted_steps,
                                                                    algorithm, versions):
    case1 = load_scenario("case1").with_overrides(stop_time=3.0, algorithm=algorithm, plant_variant="kings_law")
    components = dict(case1.components)
    for name, version in zip(("plant", "controller"), versions, strict=True):
        components[name] = replace(components[name], fmi_version=version)
    case1 = replace(case1, components=components)
    compiled = run_cosimulation(case1, fmu_dir=fmu_dir)
    assert counted_steps[0] == 300
    python = through_python(monkeypatch, lambda: run_cosimulation(case1, fmu_dir=fmu_dir))
    assert counted_steps[0] == 300  # the second run stepped through Python
    assert compiled.status == python.status == "complete"
    assert_same_rows(compiled.rows, python.rows)


def test_a_refused_step_is_the_same_error_with_the_same_rows(fmu_dir, monkeypatch, counted_steps):
    scenario = replace(load_scenario("case1").with_overrides(stop_time=3.0),
                       events=(Event(2.0, "plant.disturbance", float("nan")),))
    compiled = run_cosimulation(scenario, fmu_dir=fmu_dir)
    python = through_python(monkeypatch, lambda: run_cosimulation(scenario, fmu_dir=fmu_dir))
    assert counted_steps[0] == 201  # 200 complete steps, then the refused one
    assert compiled.status == python.status == "failed"
    assert compiled.error == python.error
    assert compiled.error.startswith("plant: doStep: input disturbance[1] = nan at t = 2 is not finite")
    assert_same_rows(compiled.rows, python.rows)


def third_party_rows(third_party, algorithm: str) -> tuple[np.ndarray, bool]:
    """A sine through a live gain (its output follows its input at once) into an
    integrator, and a counter of Integer and Boolean outputs, recorded every step."""
    comps = {
        name: open_component(name, third_party[model])
        for name, model in (("src", "Sine"), ("gain", "LiveGain"), ("integ", "Integrator"), ("counter", "Counter"))
    }
    conns = connect("src.y", "gain.u", comps) + connect("gain.y", "integ.u", comps)
    master = Master(comps, SystemStructure(comps, conns), algorithm)
    recorded = [("y", "gain", "y"), ("x", "integ", "x"), ("odd", "counter", "odd"), ("count", "counter", "count")]
    return recorded_steps(master, recorded, 0.1, 20), master.algorithm.compiled is not None


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_third_party_fmus_through_a_call_list_equal_the_steps_through_python(third_party, monkeypatch, algorithm):
    compiled, used = third_party_rows(third_party, algorithm)
    python, python_used = through_python(monkeypatch, lambda: third_party_rows(third_party, algorithm))
    assert used and not python_used
    assert_same_rows(compiled, python)
    # the recorder saw the outputs after the exchange: the live gain's y is 2 sin(t)
    np.testing.assert_allclose(compiled["y"][1:], 2.0 * np.sin(0.1 * np.arange(1, 21)), rtol=1e-12)
    assert compiled["count"].tolist() == list(range(21))


@pytest.mark.parametrize("calls, error, message", [
    ([(99, 0, 0)], ValueError, "kind 99"),
    ([(1, 0)], TypeError, "a call is a tuple"),
    ([(2, 0, 0, 0, 1)], ValueError, "kind 2 with 5 items"),
    ([(1, "f", 0)], TypeError, "int"),
    ([(2, 0, 0, 0, -1, 0)], OverflowError, "negative"),  # a count
    ([(3, 0, 0, 0, 0, 0, -5)], OverflowError, "negative"),  # an address
    (5, TypeError, "calls must be a sequence"),
])
def test_a_malformed_call_list_is_refused(calls, error, message):
    with pytest.raises(error, match=message):
        call_lists.CallList(calls, None)


def test_a_call_list_copies_between_buffers_in_c():
    # a gather (the one entry that calls no FMU): destination[j] = source[indices[j]]
    source = np.array([10.0, 11.0, 12.0, 13.0])
    indices = np.array([3, 0, 2], dtype=np.intp)
    destination = np.zeros(3)
    calls = call_lists.CallList([(call_lists.GATHER, 0, indices.ctypes.data, source.ctypes.data, 3,
                                  destination.ctypes.data)], (source, indices, destination))
    assert calls.run(0.0, 0.1) is None
    assert destination.tolist() == [13.0, 10.0, 12.0]
    with pytest.raises(TypeError, match="two numbers"):
        calls.run(0.0)
