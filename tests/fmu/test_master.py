"""The master with FMUs the project did not write: connections, algorithms, order, loops."""

import numpy as np
import pytest
from helpers import paths
from helpers.recording import recorded_steps

from rijke_cosim.orchestration.cosim.errors import ComponentError, StructureError
from rijke_cosim.orchestration.cosim.fmu import open_component
from rijke_cosim.orchestration.cosim.master import Master
from rijke_cosim.orchestration.cosim.structure import SystemStructure, connect, connect_by_name

HERE = paths.THIRD_PARTY


def make(third_party, **names):
    return {instance: open_component(instance, third_party[model]) for instance, model in names.items()}


def master_of(comps, connections, algorithm="gauss-seidel", order=None):
    return Master(comps, SystemStructure(comps, connections, order), algorithm)


def run_master(master, h, n_steps, watch):
    master.initialize(0.0, n_steps * h, {})
    out = []
    for n in range(n_steps):
        master.step(n * h, h)
        out.append(master.components[watch[0]].get_value(watch[1]))
    master.free()
    return np.array(out)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_source_into_integrator_matches_the_sampled_solution(third_party, algorithm):
    comps = make(third_party, src="Sine", integ="Integrator")
    master = master_of(comps, connect("src.y", "integ.u", comps), algorithm)
    assert master.order == ["src", "integ"]  # the source's output has (undeclared) feedthrough
    h, n = 0.1, 50
    x = run_master(master, h, n, ("integ", "x"))
    t = h * np.arange(n + 1)
    u = np.sin(t[1:])  # the sine's output after each step
    if algorithm == "gauss-seidel":
        expected = np.cumsum(h * u)  # u(t_{n+1}) is already there when the integrator steps
    else:
        expected = np.cumsum(h * np.r_[0.0, u[:-1]])  # one step late
    np.testing.assert_allclose(x, expected, rtol=1e-12, atol=1e-15)


def test_output_values_are_read_again_after_every_change(third_party):
    # y = g u is evaluated when read, so a value kept from before a set would be stale
    comps = make(third_party, gain="LiveGain")
    gain = comps["gain"]
    gain.setup(0.0, 1.0)
    gain.enter_initialization()
    gain.exit_initialization()
    y = gain.real_outputs.index("y")
    for u in (1.5, -4.0):
        gain.set_value("u", u)
        assert gain.output_values()[y] == 2.0 * u
    gain.free()


def test_integer_and_boolean_outputs_are_recorded_in_their_own_columns(third_party):
    # read together into one buffer, Integers first: the columns keep the order asked for
    comps = make(third_party, counter="Counter")
    recorded = [("odd", "counter", "odd"), ("count", "counter", "count"), ("count again", "counter", "count")]
    rows = recorded_steps(master_of(comps, []), recorded, 0.1, 5)
    assert rows.dtype.names == ("time", "odd", "count", "count again")
    assert rows["count"].tolist() == rows["count again"].tolist() == [0, 1, 2, 3, 4, 5]
    assert rows["odd"].tolist() == [False, True, False, True, False, True]


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_outputs_after_a_step_follow_the_inputs_just_set(third_party, algorithm):
    # Jacobi reads gain.y for the integrator, then sets gain.u: y must be read again
    comps = make(third_party, src="Sine", gain="LiveGain", integ="Integrator")
    master = master_of(comps, connect("src.y", "gain.u", comps) + connect("gain.y", "integ.u", comps), algorithm)
    h = 0.1
    master.initialize(0.0, 1.0, {})
    for n in range(5):
        master.step(n * h, h)
        y = comps["gain"].output_values()[comps["gain"].real_outputs.index("y")]
        assert y == pytest.approx(2.0 * np.sin((n + 1) * h), rel=1e-12)
    master.free()


def test_explicit_order_and_by_name_connections(third_party):
    comps = make(third_party, gain="Gain", integ="Integrator")
    # by name: Integrator.x has no Gain input of that name; Gain.y neither -> nothing shared
    with pytest.raises(StructureError, match="share no variable name"):
        connect_by_name("gain", "integ", comps)
    conns = connect("integ.x", "gain.u", comps) + connect("gain.y", "integ.u", comps)
    master = master_of(comps, conns, order=["integ", "gain"])
    assert master.order == ["integ", "gain"]
    master.free()


def test_algebraic_loop_is_refused(third_party):
    comps = make(third_party, a="Gain", b="Gain")
    conns = connect("a.y", "b.u", comps) + connect("b.y", "a.u", comps)
    with pytest.raises(StructureError, match="algebraic loop"):
        master_of(comps, conns)
    for c in comps.values():
        c.free()


def test_bad_connections_are_refused_with_names(third_party):
    comps = make(third_party, src="Sine", integ="Integrator")
    with pytest.raises(StructureError, match="no variable 'z'"):
        connect("src.z", "integ.u", comps)
    with pytest.raises(StructureError, match="unknown component"):
        connect("nowhere.y", "integ.u", comps)
    with pytest.raises(StructureError, match="not an input"):
        master_of(comps, connect("src.y", "integ.x", comps))
    with pytest.raises(StructureError, match="driven twice"):
        master_of(comps, connect("src.y", "integ.u", comps) * 2)
    with pytest.raises(StructureError, match="algorithm"):
        master_of(comps, [], algorithm="newton")
    for c in comps.values():
        c.free()


def test_unloadable_fmu_is_a_clear_error(tmp_path):
    bad = tmp_path / "Broken.fmu"
    bad.write_bytes(b"not a zip file")
    with pytest.raises(ComponentError, match="cannot read"):
        open_component("broken", bad)
    with pytest.raises(ComponentError, match="does not exist"):
        open_component("missing", tmp_path / "Missing.fmu")


def test_fmu_messages_reach_the_master(plant_fmu):
    comp = open_component("plant", plant_fmu)
    comp.setup(0.0, 1.0)
    comp.enter_initialization()
    comp.set_value("x_f", 2.0)
    with pytest.raises(ComponentError, match=r"plant: exitInitializationMode: x_f must lie"):
        comp.exit_initialization()
    comp.free()


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_connections_in_any_order_carry_the_right_values(build, algorithm):
    # in order and contiguous (pressure), reversed (velocity) and scattered (eta): the
    # first goes straight from the plant's buffer, the others are gathered first
    comps = {"plant": open_component("plant", build("RijkePlant")),
             "controller": open_component("controller", build("LearningController"))}
    conns = (
        connect("plant.pressure", "controller.pressure", comps)
        + [c for i in range(4) for c in connect(f"plant.velocity[{4 - i}]", f"controller.velocity[{i + 1}]", comps)]
        + connect("plant.eta[2]", "controller.eta[1]", comps)
        + connect("plant.velocity[1]", "controller.eta[2]", comps)
        + connect("controller.actuator", "plant.actuator", comps)
    )
    master = master_of(comps, conns, algorithm)
    master.initialize(
        0.0, 1.0, {"plant": {"heat_release": "expanded", "eta_dot_start[1]": 0.3, "eta_dot_start[2]": -0.2}}
    )
    into_controller = [c for c in conns if c.target == "controller"]
    for n in range(3):
        before = {c.output: comps["plant"].get_value(c.output) for c in into_controller}
        master.step(n * 0.01, 0.01)
        # Gauss-Seidel: the controller stepped first, from the plant's outputs at t_n;
        # Jacobi: the exchange after the steps brought those at t_n+1
        source = before if algorithm == "gauss-seidel" else {
            c.output: comps["plant"].get_value(c.output) for c in into_controller}
        for c in into_controller:
            assert comps["controller"].get_value(c.input) == source[c.output] != 0.0, str(c)
    master.free()
