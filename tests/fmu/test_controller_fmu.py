"""The LearningController FMU: validation, ModelStructure, agreement with the library,
the two FMUs in one process, FMU state, bad input."""
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from helpers.fmu_helpers import LoadedFMU

from rijke_cosim.controller import LearningController, LearningSettings, modal_estimator, nominal_model
from rijke_cosim.plant import duct_parameters

ERROR = r"status 3 \(error\)"
S = 4


# other sizes are other builds: seconds each
@pytest.mark.parametrize("modes, actuators, sensors", [(2, 2, 4), *(pytest.param(*sizes, marks=pytest.mark.slow)
                                                                  for sizes in [(3, 3, 4), (2, 3, 5)])])
def test_fmu_validates(build, modes, actuators, sensors):
    assert validate_fmu(str(build("LearningController", modes, actuators, sensors))) == []


def test_model_structure_declares_feedthrough_from_sensors_to_commands(controller_fmu):
    md = read_model_description(str(controller_fmu))
    assert all(v.description for v in md.modelVariables)
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    sensor_inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    assert deps["actuator[1]"] == deps["actuator[2]"] == sensor_inputs
    assert deps["k1"] == deps["cost"] == set()
    names = {v.name for v in md.modelVariables}
    assert {"k1", "k2", "d_hat[1]", "d_hat[2]", "cost", "stability_condition_met", "held_commands"} <= names
    assert {"pressure[4]", "velocity[4]", "eta[2]", "eta_dot[2]"} <= sensor_inputs
    # at initialisation: the parameters, and the inputs an output depends on directly
    parameters = {v.name for v in md.modelVariables if v.causality == "parameter"}
    initial = {u.variable.name: {d.name for d in u.dependencies} for u in md.initialUnknowns}
    assert initial["actuator[1]"] == parameters | sensor_inputs and initial["k1"] == parameters


def random_readings(steps, seed=6):
    rng = np.random.default_rng(seed)
    return [(rng.standard_normal(S), rng.standard_normal(S)) for _ in range(steps)]


def fmu_commands(path, readings, h=0.01, parameters=None):
    fmu = LoadedFMU(path)
    fmu.initialize(parameters or {})
    rows = []
    for n, (p, v) in enumerate(readings):
        fmu.set({**{f"pressure[{i + 1}]": p[i] for i in range(S)}, **{f"velocity[{i + 1}]": v[i] for i in range(S)}})
        fmu.fmu.doStep(n * h, h)
        rows.append(fmu.real("actuator[1]", "actuator[2]", "k1", "k2", "d_hat[1]", "d_hat[2]", "cost"))
    fmu.free()
    return np.array(rows)


@pytest.mark.parametrize("mass_scale", [1.0, 0.75])
def test_fmu_gives_the_library_commands(controller_fmu, mass_scale):
    readings = random_readings(200)
    got = fmu_commands(controller_fmu, readings, parameters={"mass_scale": mass_scale})
    params = duct_parameters(2, heat_release="expanded")
    est = modal_estimator(params.x_sensor, 2)  # its map folded into the samples, as the FMU does
    ctl = LearningController(nominal_model(params, mass_scale), feedback_map=est.readings_map)
    rows = []
    for n, (p, v) in enumerate(readings):
        u = ctl.sample_feedback(n * 0.01, np.concatenate((p, v)))
        rows.append([*u, ctl.learning.k1, ctl.learning.k2, *ctl.learning.d_hat, ctl.last_cost])
    np.testing.assert_array_equal(got, np.array(rows))


def test_every_setting_reaches_the_law_under_its_own_name(controller_fmu):
    """Each learning setting and start value with a number of its own (the defaults share
    1.5 and 1.0, so a swapped name would pass with them), the saturation active: the FMU
    gives the library controller's commands, gains and estimates made with the same
    numbers passed by keyword."""
    values = {"k1d": 0.7, "k2d": 1.9, "alpha1": 2.3, "alpha2": 0.45, "alpha_d": 3.1, "u_max": 4.0,
              "k1_start": 0.8, "k2_start": 1.35, "mass_scale": 1.2}
    readings = random_readings(120, seed=11)
    got = fmu_commands(controller_fmu, readings, parameters={**values, "d_hat_start[1]": 0.2,
                                                             "d_hat_start[2]": -0.1})
    params = duct_parameters(2, heat_release="expanded")
    est = modal_estimator(params.x_sensor, 2)
    settings = LearningSettings(k1d=0.7, k2d=1.9, alpha1=2.3, alpha2=0.45, alpha_d=3.1, u_max=4.0)
    ctl = LearningController(nominal_model(params, 1.2), settings, k1_start=0.8, k2_start=1.35,
                             d_hat_start=np.array([0.2, -0.1]), feedback_map=est.readings_map)
    rows = []
    for n, (p, v) in enumerate(readings):
        u = ctl.sample_feedback(n * 0.01, np.concatenate((p, v)))
        rows.append([*u, ctl.learning.k1, ctl.learning.k2, *ctl.learning.d_hat, ctl.last_cost])
    np.testing.assert_array_equal(got, np.array(rows))
    assert np.abs(got[:, :2]).max() == 4.0  # the saturation acted


def test_two_fmus_close_the_loop_in_one_process(plant_fmu, controller_fmu):
    """Plant and controller FMUs loaded together, stepped plant -> controller -> plant,
    reproduce the library closed loop."""
    from rijke_cosim.controller.closed_loop import closed_loop
    from rijke_cosim.plant import DuctSimulation, default_initial_eta

    plant, ctl = LoadedFMU(plant_fmu), LoadedFMU(controller_fmu)
    plant.initialize({"heat_release": "expanded"})
    ctl.initialize({})
    h, n_steps = 0.01, 300
    sensors = [f"pressure[{i}]" for i in range(1, S + 1)] + [f"velocity[{i}]" for i in range(1, S + 1)]
    eta = []
    for n in range(n_steps):
        ctl.set(dict(zip(sensors, plant.real(*sensors), strict=True)))
        ctl.fmu.doStep(n * h, h)
        plant.set(dict(zip(["actuator[1]", "actuator[2]"], ctl.real("actuator[1]", "actuator[2]"), strict=True)))
        plant.fmu.doStep(n * h, h)
        eta.append(plant.real("eta[1]", "eta[2]"))
    plant.free()
    ctl.free()

    params = duct_parameters(2, heat_release="expanded")
    reference = closed_loop(DuctSimulation(params, default_initial_eta(2)),
                            LearningController(nominal_model(params)), h, n_steps * h)
    np.testing.assert_allclose(np.array(eta), reference.eta[1:], rtol=0, atol=1e-12)


@pytest.mark.parametrize("serialize", [False, True])
def test_rollback_repeats_a_step_bit_for_bit(controller_fmu, serialize):
    readings = random_readings(80, seed=8)
    fmu = LoadedFMU(controller_fmu)
    fmu.initialize({})
    h = 0.01

    def step(n):
        p, v = readings[n]
        fmu.set({**{f"pressure[{i + 1}]": p[i] for i in range(S)}, **{f"velocity[{i + 1}]": v[i] for i in range(S)}})
        fmu.fmu.doStep(n * h, h)
        return fmu.real("actuator[1]", "actuator[2]", "k1", "k2", "d_hat[1]", "cost")

    for n in range(40):
        step(n)
    state = fmu.fmu.getFMUstate()
    if serialize:
        state = fmu.fmu.deSerializeFMUstate(fmu.fmu.serializeFMUstate(state))
    first = [step(n) for n in range(40, 80)]
    fmu.fmu.setFMUstate(state)
    second = [step(n) for n in range(40, 80)]
    assert first == second
    fmu.free()


def test_non_finite_reading_gives_fmi2error(controller_fmu):
    fmu = LoadedFMU(controller_fmu)
    fmu.initialize({})
    fmu.set({"pressure[3]": float("nan")})
    with pytest.raises(FMICallException, match=ERROR):
        fmu.fmu.doStep(0.0, 0.01)
    assert any("pressure[3]" in m and "not finite" in m for m in fmu.errors())
    fmu.free()


def test_hold_mode_keeps_the_last_command_and_reports_it(controller_fmu):
    fmu = LoadedFMU(controller_fmu)
    fmu.initialize({"on_bad_input": "hold"})
    fmu.set({"pressure[1]": 0.3, "velocity[2]": 0.4})
    fmu.fmu.doStep(0.0, 0.01)
    good = fmu.real("actuator[1]", "actuator[2]", "k1")
    fmu.set({"velocity[1]": float("inf")})
    fmu.fmu.doStep(0.01, 0.01)
    assert fmu.real("actuator[1]", "actuator[2]", "k1") == good
    assert fmu.fmu.getInteger([fmu.vr["held_commands"]]) == [1]
    assert any("held" in m for s, m in fmu.messages if s == 1)
    fmu.free()


@pytest.mark.parametrize(
    "name, value, needle",
    [
        ("mass_scale", 0.0, "mass_scale"),
        ("alpha1", -1.0, "alpha1"),
        ("u_max", -5.0, "u_max"),
        ("k1d", float("nan"), "k1d"),
        ("feedback", "telepathy", "feedback"),
        ("on_bad_input", "ignore", "on_bad_input"),
        ("x_f", 1.2, "x_f"),
        ("x_actuator[1]", 0.75, "rank-deficient"),  # both actuators at 0.75: g_hat singular
        ("x_sensor[2]", -0.3, "x_sensor[2]"),
    ],
)
def test_bad_parameter_refused_at_initialisation(controller_fmu, name, value, needle):
    fmu = LoadedFMU(controller_fmu)
    fmu.fmu.setupExperiment(startTime=0.0)
    fmu.fmu.enterInitializationMode()
    fmu.set({name: value})
    with pytest.raises(FMICallException, match=ERROR):
        fmu.fmu.exitInitializationMode()
    assert any(needle in m for m in fmu.errors()), fmu.messages
    fmu.fmu.freeInstance()


def test_fewer_actuators_than_modes_refused_at_initialisation(build):
    fmu = LoadedFMU(build("LearningController", 3, 2, 4))
    fmu.fmu.setupExperiment(startTime=0.0)
    fmu.fmu.enterInitializationMode()
    with pytest.raises(FMICallException, match=ERROR):
        fmu.fmu.exitInitializationMode()
    assert any("K >= N" in m for m in fmu.errors())
    fmu.fmu.freeInstance()


def test_stability_condition_is_reported(controller_fmu):
    fmu = LoadedFMU(controller_fmu)
    fmu.initialize({"k1_start": -5.0, "k2_start": 1.0})  # (1 + 1.5)(-5 + 2.25) < 1.65
    assert fmu.fmu.getBoolean([fmu.vr["stability_condition_met"]]) == [0]
    assert any("does NOT hold" in m for _, m in fmu.messages)
    fmu.fmu.doStep(0.0, 0.01)  # it does not stop the run
    fmu.free()


def test_modal_feedback_uses_the_eta_inputs(controller_fmu):
    rng = np.random.default_rng(9)
    fmu = LoadedFMU(controller_fmu)
    fmu.initialize({"feedback": "modal"})
    params = duct_parameters(2, heat_release="expanded")
    ctl = LearningController(nominal_model(params))
    for n in range(50):
        z1, z2 = rng.standard_normal(2), rng.standard_normal(2)
        fmu.set({"eta[1]": z1[0], "eta[2]": z1[1], "eta_dot[1]": z2[0], "eta_dot[2]": z2[1],
                 "pressure[1]": float("nan")})  # unused in modal feedback, so not checked
        fmu.fmu.doStep(n * 0.01, 0.01)
        np.testing.assert_array_equal(fmu.real("actuator[1]", "actuator[2]"), ctl.sample(n * 0.01, z1, z2))
    fmu.free()
