"""The learning-enabled controller as a library: gradient, closed loop, estimation."""
import numpy as np
import pytest

from rijke_cosim.controller import (
    LearningController,
    LearningSettings,
    LearningState,
    control_law,
    cost,
    cost_gradient,
    learning_update,
    modal_estimator,
    nominal_model,
    stability_condition,
    target_error,
)
from rijke_cosim.controller.closed_loop import closed_loop
from rijke_cosim.controller.learning import learning_controller_from_values, sample_matrix, sample_matrix_parts
from rijke_cosim.controller.performance import settling_time
from rijke_cosim.plant import DuctSimulation, default_initial_eta, duct_parameters, modal_acceleration, plant_model

SETTINGS = LearningSettings()


def closed_loop_cost(params, state, z1, z2, d):
    """C after one instant of the true closed loop: the plant's own acceleration under
    the command the law gives for ``state`` (exact nominal model, expanded plant)."""
    u = control_law(nominal_model(params), state, z1, z2)
    model = plant_model(params)
    z2_dot = modal_acceleration(model, z1, z2, 0.0, model.input_matrix @ u + d)
    return cost(target_error(z1, z2, z2_dot, SETTINGS))


def test_updates_follow_the_negative_finite_difference_gradient():
    params = duct_parameters(2, heat_release="expanded")
    rng = np.random.default_rng(4)
    z1, z2, d = rng.standard_normal(2), rng.standard_normal(2), rng.standard_normal(2)
    state = LearningState(0.7, 1.3, np.array([0.2, -0.1]))
    eps = 1e-6

    def perturbed(k1=0.0, k2=0.0, dd=(0.0, 0.0)):
        return closed_loop_cost(params, LearningState(state.k1 + k1, state.k2 + k2, state.d_hat + dd), z1, z2, d)

    fd = [(perturbed(k1=eps) - perturbed(k1=-eps)) / (2 * eps), (perturbed(k2=eps) - perturbed(k2=-eps)) / (2 * eps)]
    fd_d = [(perturbed(dd=eps * e) - perturbed(dd=-eps * e)) / (2 * eps) for e in np.eye(2)]

    u = control_law(nominal_model(params), state, z1, z2)
    model = plant_model(params)
    c = target_error(z1, z2, modal_acceleration(model, z1, z2, 0.0, model.input_matrix @ u + d), SETTINGS)
    g1, g2, gd = cost_gradient(c, z1, z2)
    np.testing.assert_allclose([g1, g2, *gd], [*fd, *fd_d], rtol=1e-6)

    h = 0.01
    new = learning_update(state, c, z1, z2, h, SETTINGS)
    np.testing.assert_allclose(
        [new.k1 - state.k1, new.k2 - state.k2, *(new.d_hat - state.d_hat)],
        [-h * SETTINGS.alpha1 * fd[0], -h * SETTINGS.alpha2 * fd[1], *(-h * SETTINGS.alpha_d * np.array(fd_d))],
        rtol=1e-6,
    )
    # a small step along the update lowers the closed-loop cost
    assert closed_loop_cost(params, new, z1, z2, d) < closed_loop_cost(params, state, z1, z2, d)


def test_nominal_model_with_s_1_is_the_plants_expanded_model():
    params = duct_parameters(3, heat_release="expanded")
    model, nominal = plant_model(params), nominal_model(params, 1.0)
    rng = np.random.default_rng(5)
    z1, z2, u = rng.standard_normal(3), rng.standard_normal(3), rng.standard_normal(3)
    np.testing.assert_allclose(nominal.drift(z1, z2) + nominal.input_matrix @ u,
                               modal_acceleration(model, z1, z2, 0.0, model.input_matrix @ u), rtol=1e-12)


def test_modal_reconstruction_is_exact_without_noise():
    params = duct_parameters(3, heat_release="kings_law")
    sim = DuctSimulation(params, default_initial_eta(3), [0.3, -0.2, 0.1])
    sim.step(0.37, np.zeros(3))
    eta, eta_dot = modal_estimator(params.x_sensor, 3).estimate(*sim.measure())
    np.testing.assert_allclose(eta, sim.eta, atol=1e-12)
    np.testing.assert_allclose(eta_dot, sim.eta_dot, atol=1e-12)


def test_controller_refuses_fewer_actuators_than_modes_and_singular_models():
    with pytest.raises(ValueError, match="K >= N"):
        nominal_model(duct_parameters(3, n_actuators=2))
    with pytest.raises(ValueError, match="alpha1"):
        LearningController(nominal_model(duct_parameters(2)), LearningSettings(alpha1=-1.0))
    with pytest.raises(ValueError, match="mass_scale"):
        nominal_model(duct_parameters(2), mass_scale=0.0)


def test_stability_condition():
    assert stability_condition(1.0, 1.0, SETTINGS)  # (1 + 1.5)(1 + 2.25) = 8.125 > 1.65
    assert not stability_condition(-2.0, -1.0, SETTINGS)


def run_case(n, variant, settings=SETTINGS, k=None, h=0.01):
    params = duct_parameters(n, n_actuators=k, heat_release=variant)
    plant = DuctSimulation(params, default_initial_eta(n))
    ctl = LearningController(nominal_model(params), settings)
    return closed_loop(plant, ctl, h, 50.0)


@pytest.mark.parametrize("case, n", [("case1", 2), ("case4", 3)])
def test_learning_controller_suppresses_the_oscillation(case, n):
    learning = run_case(n, "expanded")
    fixed = run_case(n, "expanded", SETTINGS.fixed_gain())
    t = learning.time
    t_learn = settling_time(t, learning.eta_norm, 1e-3)
    t_fixed = settling_time(t, fixed.eta_norm, 1e-3)
    print(f"{case}: 0.1 % settling: learning {t_learn:.2f}, fixed gain {t_fixed:.2f}; "
          f"k1 = {learning.k1[-1]:.4f}, k2 = {learning.k2[-1]:.4f}")
    assert t_learn < 50 and t_fixed < 50
    assert t_learn < t_fixed  # learning the gains speeds the decay (paper's claim, nominal model)
    last10 = t >= 40
    assert np.ptp(learning.k1[last10]) < 1e-3 and np.ptp(learning.k2[last10]) < 1e-3  # the gains converge
    assert np.all(fixed.k1 == 1.0)


def test_learning_survives_the_nonlinear_plant_where_fixed_gain_fails():
    learning = run_case(2, "kings_law")
    assert settling_time(learning.time, learning.eta_norm, 1e-3) < 50
    with np.errstate(all="ignore"):
        fixed = run_case(2, "kings_law", SETTINGS.fixed_gain())
    assert not fixed.eta_norm[-1] < fixed.eta_norm[0]


def test_more_actuators_than_modes_use_the_pseudo_inverse():
    result = run_case(2, "expanded", k=3)
    assert settling_time(result.time, result.eta_norm, 1e-3) < 50
    assert result.actuator.shape[1] == 3


def test_saturation_bounds_every_command():
    params = duct_parameters(2, heat_release="expanded")
    plant = DuctSimulation(params, default_initial_eta(2))
    ctl = LearningController(nominal_model(params), LearningSettings(u_max=50.0))
    result = closed_loop(plant, ctl, 0.01, 20.0)
    assert np.abs(result.actuator).max() == pytest.approx(50.0)  # it binds
    unsaturated = run_case(2, "expanded")
    assert np.abs(unsaturated.actuator).max() > 100.0


def test_modal_feedback_equals_sensor_feedback_without_noise():
    params = duct_parameters(2, heat_release="kings_law")
    runs = [closed_loop(DuctSimulation(params, default_initial_eta(2)), LearningController(nominal_model(params)),
                        0.01, 10.0, feedback=f) for f in ("sensors", "modal")]
    np.testing.assert_allclose(runs[0].eta, runs[1].eta, rtol=0, atol=1e-9)


def test_the_defaults_are_the_specs():
    # spec §6: k1d = 1.1, k2d = 1.5, k1(0) = k2(0) = 1, alpha1 = 1.5, alpha2 = 1.2, alpha_d = 1.5, d_hat(0) = 0
    assert LearningSettings() == LearningSettings(k1d=1.1, k2d=1.5, alpha1=1.5, alpha2=1.2, alpha_d=1.5, u_max=0.0)
    state = LearningState()
    assert (state.k1, state.k2, state.d_hat.tolist()) == (1.0, 1.0, [])
    controller = LearningController(nominal_model(duct_parameters(2)))
    assert (controller.learning.k1, controller.learning.k2, controller.learning.d_hat.tolist()) == (
        1.0,
        1.0,
        [0.0, 0.0],
    )
    with pytest.raises(AttributeError):  # settings and models are values: shared, never changed
        LearningSettings().alpha1 = 2.0
    with pytest.raises(AttributeError):
        controller.model.mass_scale = 2.0


def test_stability_condition_at_and_around_its_boundary():
    # (k2 + a_d)(k1 + a_d k2d) > k1d a_d, with numbers that are exact in binary
    settings = LearningSettings(k1d=3.0, k2d=2.0, alpha_d=2.0)  # right-hand side 6
    assert not stability_condition(-1.0, -1.0, settings)  # (1)(3) = 3
    assert not stability_condition(-1.0, 0.0, settings)  # (2)(3) = 6, not more: strict
    assert stability_condition(-0.75, 0.0, settings)  # (2)(3.25) = 6.5
    assert stability_condition(-0.5, 0.0, settings)  # (2)(3.5) = 7


@pytest.mark.parametrize("positions", [(0.25, 0.25), (0.3, 0.3, 0.6), (0.25, 0.25 + 1e-14)])
def test_a_singular_nominal_input_matrix_is_refused_by_name(positions):
    # exactly singular, and singular to rounding (a condition number of 1e14 or so)
    from dataclasses import replace

    n = len(positions)
    params = replace(duct_parameters(n), x_actuator=positions)  # past the parameters' own check
    with pytest.raises(ValueError) as refused:
        nominal_model(params)
    assert str(refused.value) == (f"the nominal input matrix g_hat is singular for x_actuator = {positions} "
                                  "(an actuator on a node of some mode, or two actuators coupled alike to all modes)")


def test_refusals_name_the_setting():
    with pytest.raises(ValueError) as refused:
        nominal_model(duct_parameters(3, n_actuators=2))
    assert str(refused.value) == "the controller needs K >= N actuators (K = 2, N = 3): g_hat has no right inverse"
    with pytest.raises(ValueError) as refused:
        LearningSettings(k2d=float("inf")).validate()
    assert str(refused.value) == "k2d must be finite, got inf"
    with pytest.raises(ValueError) as refused:
        LearningSettings(alpha_d=-0.5).validate()
    assert str(refused.value) == "alpha_d must be finite and >= 0, got -0.5"


def test_the_controller_refuses_what_it_cannot_use_by_name():
    model = nominal_model(duct_parameters(2))
    for kwargs, message in (
        (dict(k1_start=float("nan")), "k1_start must be finite, got nan"),
        (dict(k2_start=float("inf")), "k2_start must be finite, got inf"),
        (dict(d_hat_start=[0.0, 0.0, 0.0]), "d_hat_start must be 2 finite values, got [0.0, 0.0, 0.0]"),
        (dict(d_hat_start=[0.0, float("nan")]), "d_hat_start must be 2 finite values, got [0.0, nan]"),
    ):
        with pytest.raises(ValueError) as refused:
            LearningController(model, **kwargs)
        assert str(refused.value) == message
    controller = LearningController(model, d_hat_start=[[0.5], [-0.5]])  # any shape of N values
    assert controller.learning.d_hat.tolist() == [0.5, -0.5] and controller.last_cost == 0.0  # no update yet
    z = np.array([1.0, 0.8])
    controller.sample(0.0, z, 0 * z)
    with pytest.raises(ValueError) as refused:  # a second sample at the same time: no step to learn over
        controller.sample(0.0, z, 0 * z)
    assert str(refused.value) == "sample at t = 0.0 is not after the previous one at t = 0.0"


def test_saturation_below_one_clips_too():
    # the first sample (the law alone) and the learning samples after it: every command
    # within 0.5, and the large ones exactly at it
    controller = LearningController(nominal_model(duct_parameters(2)), LearningSettings(u_max=0.5))
    for n in range(4):
        u = controller.sample(0.01 * n, np.array([1.0, 0.8]) * (1 - 0.01 * n), np.full(2, -0.1 * n))
        assert np.abs(u).max() == 0.5, n


def test_rollback_undoes_samples():
    controller = LearningController(nominal_model(duct_parameters(2)))
    z1, z2 = np.array([1.0, 0.8]), np.array([0.1, -0.2])
    controller.sample(0.0, z1, z2)
    mark, before = controller.checkpoint(), controller.get_state()
    first = controller.sample(0.01, 0.9 * z1, 1.1 * z2).copy()
    controller.sample(0.02, 0.8 * z1, 1.2 * z2)
    controller.rollback(mark)
    after = controller.get_state()
    assert sorted(after) == sorted(before) and all(np.array_equal(after[k], before[k]) for k in before)
    assert controller.sample(0.01, 0.9 * z1, 1.1 * z2).tolist() == first.tolist()


def test_controller_values_by_the_fmus_names_and_unknown_ones_refused():
    controller = learning_controller_from_values(2, 2, 4, {"mass_scale": 1.25, "alpha1": 0.5, "k2_start": 2.0})
    assert (controller.model.mass_scale, controller.settings.alpha1, controller.learning.k2) == (1.25, 0.5, 2.0)
    given = learning_controller_from_values(2, 2, 4, {"k1_start": 3.0, "d_hat_start": [0.5, -0.5]})
    assert (given.learning.k1, given.learning.k2, given.learning.d_hat.tolist()) == (3.0, 1.0, [0.5, -0.5])
    defaults = learning_controller_from_values(2, 2, 4, {})  # missing names: the spec's values
    assert (defaults.model.mass_scale, defaults.learning.k1, defaults.learning.k2) == (1.0, 1.0, 1.0)
    assert defaults.learning.d_hat.tolist() == [0.0, 0.0] and defaults.settings == LearningSettings()
    with pytest.raises(ValueError) as refused:
        learning_controller_from_values(2, 2, 4, {"mass_scale": 1.0, "gain": 3.0, "alpha": 1.0})
    assert str(refused.value) == "unknown controller parameter(s) alpha, gain"


def test_a_fresh_controllers_state_is_numbers_only():
    """Before its first sample (an FMU just initialised) the state still serialises: every
    entry a number array (FMU states hold no objects; fmi_adapter/fmu_state.py)."""
    state = LearningController(nominal_model(duct_parameters(2))).get_state()
    assert all(np.asarray(v).dtype.kind in "biuf" for v in state.values()), state
    assert np.isnan(state["last_time"]) and state["samples"] == 0


@pytest.mark.parametrize("n", [1, 2, 5])
def test_a_sample_matrix_from_its_parts_is_the_one_built_for_its_interval(n):
    # sample() builds the matrix of a new interval h as A + B / h + C h (three array
    # operations); built directly from the equations for that h it is the same matrix,
    # each row to a few units of its last place
    controller = learning_controller_from_values(n, n, n + 2, {})
    a, b, c = sample_matrix_parts(controller.model, controller.settings)
    for h in (1e-4, 0.003, 0.01, 0.009999999999999995, 0.25, 1.0, 7.0):
        direct = sample_matrix(controller.model, controller.settings, h)
        row_scale = np.max(np.abs(direct), axis=1, keepdims=True)
        assert np.max(np.abs(a + b * (1.0 / h) + c * h - direct) / row_scale) <= 1e-15, h


@pytest.mark.parametrize("n, s", [(2, 4), (5, 7)])
def test_a_sample_from_the_readings_is_the_sample_from_their_estimate(n, s):
    """The estimator's map folded into the sample's product (what the controller FMU does
    with its sensor inputs) gives the commands, gains and estimates of estimating first
    and sampling the modal state, to round-off; without a map, sample_feedback of the
    stacked modal state is sample itself, bit for bit."""
    params = duct_parameters(n, n, s)
    estimator = modal_estimator(params.x_sensor, n)
    folded = learning_controller_from_values(n, n, s, {}, estimator.readings_map)
    modal, unmapped = learning_controller_from_values(n, n, s, {}), learning_controller_from_values(n, n, s, {})
    rng = np.random.default_rng(3)
    for k in range(300):
        t, readings = k * 0.01, rng.normal(size=2 * s) * np.exp(-0.01 * k)
        z1, z2 = estimator.estimate(readings[:s], readings[s:])
        expected = modal.sample(t, z1, z2)
        got = folded.sample_feedback(t, readings)
        assert np.abs(got - expected).max() <= 1e-12 * max(1.0, np.abs(expected).max()), k
        learnt, reference = folded.learning, modal.learning
        assert (learnt.k1, learnt.k2) == pytest.approx((reference.k1, reference.k2), rel=1e-12), k
        np.testing.assert_allclose(learnt.d_hat, reference.d_hat, rtol=1e-12, atol=1e-12)
        assert unmapped.sample_feedback(t, np.concatenate((z1, z2))).tolist() == expected.tolist()
    with pytest.raises(ValueError) as refused:
        learning_controller_from_values(n, n, s, {}, estimator.readings_map[1:])
    assert str(refused.value) == f"feedback_map must be a finite matrix of 2N = {2 * n} rows, got shape " \
                                 f"({2 * n - 1}, {2 * s})"


def test_models_made_from_equal_parameters_are_shared_and_read_only():
    # nominal_model and modal_estimator are made once per parameters (a controller FMU
    # makes them at every initialisation); what they share cannot be changed by a caller
    params = duct_parameters(2)
    model = nominal_model(params, 1.1)
    assert nominal_model(duct_parameters(2), 1.1) is model
    assert nominal_model(params, 1.2) is not model
    with pytest.raises(ValueError, match="read-only"):
        model.stiffness[0, 0] = 0.0
    estimator = modal_estimator(params.x_sensor, 2)
    assert modal_estimator(list(params.x_sensor), 2) is estimator
    with pytest.raises(ValueError, match="read-only"):
        estimator.readings_map[0, 0] = 1.0
    a, b = LearningController(model), LearningController(model)
    assert a._sample_parts["modal"][0] is b._sample_parts["modal"][0]  # made once, shared
