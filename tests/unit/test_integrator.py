"""Convergence order of the plant's RK4 integrator, and the delay history's interpolation."""
import numpy as np
import pytest
from scipy.linalg import expm

from rijke_cosim.plant import (
    DelayHistory,
    DuctSimulation,
    duct_parameters,
    modal_acceleration,
    modal_matrices,
    plant_model,
)

ETA0, ETA_DOT0 = np.array([0.2, 0.16]), np.array([0.1, -0.2])
STEPS = [0.02, 0.01, 0.005, 0.0025]


def final_state(variant, max_step, t_end=2.0, h=0.04):
    sim = DuctSimulation(duct_parameters(2, heat_release=variant), ETA0, ETA_DOT0, max_step=max_step)
    for _ in range(round(t_end / h)):
        sim.step(h, np.zeros(2))
    return np.r_[sim.eta, sim.eta_dot]


def observed_orders(errors):
    e = np.asarray(errors)
    return np.log2(e[:-1] / e[1:])


def test_expanded_is_integrated_exactly():
    """The expanded plant is linear: its steps are exact matrix exponentials, whatever
    the step (checked against expm of the spec's state matrix M^-1 form)."""
    p = duct_parameters(2, heat_release="expanded")
    exact = expm(modal_matrices(p).state_matrix() * 2.0) @ np.r_[ETA0, ETA_DOT0]
    for dt in STEPS:
        assert np.linalg.norm(final_state("expanded", dt) - exact) < 1e-12 * np.linalg.norm(exact)


def test_held_input_is_integrated_exactly():
    """With u held, z(h) = e^{Ah} z0 + A^-1 (e^{Ah} - I) [0; g u]: the same as the
    closed form built here from the modal matrices."""
    p = duct_parameters(2, heat_release="expanded")
    a = modal_matrices(p).state_matrix()
    g = modal_matrices(p).input_matrix
    u, h = np.array([3.0, -2.0]), 0.37
    sim = DuctSimulation(p, ETA0, ETA_DOT0)
    sim.step(h, u)
    b = np.r_[np.zeros(2), g @ u]
    expected = expm(a * h) @ np.r_[ETA0, ETA_DOT0] + np.linalg.solve(a, (expm(a * h) - np.eye(4)) @ b)
    np.testing.assert_allclose(np.r_[sim.eta, sim.eta_dot], expected, rtol=1e-12)


def test_kings_law_linearises_to_the_linear_delay_plant():
    """At small amplitude King's law is its linearisation: the difference shrinks as the
    square of the amplitude."""
    def final(variant, scale):
        sim = DuctSimulation(duct_parameters(2, heat_release=variant), scale * ETA0, scale * ETA_DOT0)
        for _ in range(100):
            sim.step(0.02, np.zeros(2))
        return np.r_[sim.eta, sim.eta_dot] / scale

    gaps = [np.linalg.norm(final("kings_law", s) - final("linear_delay", s)) for s in (1e-2, 5e-3)]
    assert gaps[0] / gaps[1] == pytest.approx(2.0, rel=0.05)  # first order in the amplitude, relative
    assert gaps[0] < 1e-2


def fitted_order(steps, errors) -> float:
    """Slope of log(error) against log(step), least squares over the whole series."""
    return float(np.polyfit(np.log(steps), np.log(errors), 1)[0])


@pytest.mark.parametrize("variant", ["linear_delay", "kings_law"])
@pytest.mark.parametrize("tau", [None, 0.12])
def test_delayed_variants_converge_at_fourth_order(variant, tau):
    """Self-convergence over a refinement series (no closed form for a delay equation).
    The amplitude keeps |v_f| < 1/3, where King's law is smooth; with eta_dot(0) != 0 the
    solution's derivative jumps at t = tau, which the integrator must step onto. With the
    spec's tau = 0.11467, not a multiple of the steps, the delayed window's position
    between history samples changes with the step and so does the error constant: the
    order is read from the slope over the series (with tau = 0.12 every ratio is 16)."""
    steps = [0.04, 0.02, 0.01, 0.005, 0.0025, 0.00125]
    overrides = {} if tau is None else {"tau": tau}

    def final(dt):
        sim = DuctSimulation(duct_parameters(2, heat_release=variant, **overrides), ETA0, ETA_DOT0, max_step=dt)
        for _ in range(50):
            sim.step(0.04, np.zeros(2))
        return np.r_[sim.eta, sim.eta_dot]

    states = [final(dt) for dt in steps]
    errors = [np.linalg.norm(a - b) for a, b in zip(states[:-1], states[1:], strict=False)]
    assert fitted_order(steps[:-1], errors) == pytest.approx(4.0, abs=0.2)
    if tau is not None:
        assert observed_orders(errors) == pytest.approx([4.0] * 4, abs=0.15)


@pytest.mark.parametrize("variant", ["linear_delay", "kings_law"])
def test_internal_step_is_independent_of_communication_step(variant):
    # The same max internal step through communication steps of 0.01 and 0.04 lands
    # on the same result to the integrator's accuracy (the delayed variants sub-step;
    # the expanded one is exact at any step: test_expanded_is_integrated_exactly).
    a = final_state(variant, 0.0025, h=0.01)
    b = final_state(variant, 0.0025, h=0.04)
    assert np.linalg.norm(a - b) < 1e-8


def test_hermite_history_is_fourth_order_and_constant_before_start():
    def max_error(dt):
        t = np.arange(0, 2 + dt / 2, dt)
        h = DelayHistory(0.0, np.sin(0.0), np.cos(0.0))
        for ti in t[1:]:
            h.append(ti, np.sin(3 * ti), 3 * np.cos(3 * ti))
        s = np.linspace(0.1, 1.9, 301)
        return max(abs(h.value(si) - np.sin(3 * si)) for si in s)

    errs = [max_error(dt) for dt in (0.1, 0.05, 0.025)]
    assert observed_orders(errs) == pytest.approx([4.0, 4.0], abs=0.3)
    h = DelayHistory(1.0, 0.5, 2.0)
    assert h.value(0.2) == 0.5  # constant history before the start time


def test_history_refuses_times_it_no_longer_holds():
    h = DelayHistory(0.0, 0.0, 0.0)
    for t in (0.1, 0.2, 0.3):
        h.append(t, t, 1.0)
    h.discard_before(0.25)
    with pytest.raises(ValueError, match="no longer holds"):
        h.value(0.05)


def _advance(history, t0, samples, dt=0.01, window=0.05):
    """Append sin(t) samples after t0 and forget what a delay of ``window`` no longer needs."""
    for k in range(1, samples + 1):
        t = t0 + k * dt
        history.append(t, np.sin(t), np.cos(t))
        history.discard_before(t - window)


def test_history_rollback_survives_compaction_and_appends_after_it_overwrite():
    h = DelayHistory(0.0, 0.0, 1.0)
    _advance(h, 0.0, 300)
    queries = np.linspace(2.96, 3.0, 9)
    mark, before = h.checkpoint(), [h.value(s) for s in queries]
    _advance(h, 3.0, 600)  # discards enough that the buffer is rebuilt
    assert [h.value(s) for s in np.linspace(8.96, 9.0, 9)] == pytest.approx(np.sin(np.linspace(8.96, 9.0, 9)), abs=1e-8)
    h.rollback(mark)
    assert [h.value(s) for s in queries] == before
    _advance(h, 3.0, 5, dt=0.007)  # other samples where the rollback removed some
    assert h.value(3.035) == pytest.approx(np.sin(3.035), abs=1e-8)
    with pytest.raises(ValueError, match="does not reach"):
        h.value(3.036)


def test_history_memory_stays_bounded():
    h = DelayHistory(0.0, 0.0, 1.0)
    _advance(h, 0.0, 20000)
    assert len(h) <= 7
    assert len(h.to_arrays()["t"]) == len(h)
    assert len(h._t) < 600  # the discarded samples are dropped now and then, not kept forever


@pytest.mark.parametrize("variant", ["expanded", "kings_law"])
def test_inputs_may_be_any_sequence_of_numbers_of_the_right_length(variant):
    # the co-simulation hands float64 arrays; a library user may hand lists or integers
    def run(actuator, disturbance):
        sim = DuctSimulation(duct_parameters(2, heat_release=variant), ETA0, ETA_DOT0)
        for _ in range(20):
            sim.step(0.01, actuator, disturbance)
        return np.r_[sim.eta, sim.eta_dot]

    reference = run(np.array([1.0, -2.0]), np.array([0.0, 3.0]))
    assert run([1, -2], (0, 3)).tolist() == reference.tolist()
    assert run(np.array([1, -2]), [[0.0], [3.0]]).tolist() == reference.tolist()
    sim = DuctSimulation(duct_parameters(2, heat_release=variant), ETA0, ETA_DOT0)
    with pytest.raises(ValueError) as refused:
        sim.step(0.01, [1.0, 2.0, 3.0])
    assert str(refused.value) == "actuator must have K = 2 entries, got 3"
    with pytest.raises(ValueError) as refused:
        sim.step(0.01, [1.0, 2.0], [1.0])
    assert str(refused.value) == "disturbance must have N = 2 entries, got 1"


def test_the_default_internal_step_is_the_documented_one():
    # README and FMU: max_internal_step defaults to 0.01 (the delayed variants sub-step)
    h = 0.04
    default = final_state("kings_law", DuctSimulation.__init__.__defaults__[3], h=h)
    assert default.tolist() == final_state("kings_law", 0.01, h=h).tolist()
    assert default.tolist() != final_state("kings_law", 0.04, h=h).tolist()
    with pytest.raises(AttributeError):  # the derived model is a value: shared, never changed
        plant_model(duct_parameters(2)).zeta = None


def test_the_right_hand_side_is_the_state_matrix_the_eigenvalue_tests_check():
    # modal_acceleration (used by RK4 and the delayed variants) against A of z' = A z, whose
    # eigenvalues tests/unit/test_growth_rates.py checks against the spec's printed numbers
    model = plant_model(duct_parameters(2, heat_release="expanded"))
    rng = np.random.default_rng(3)
    for _ in range(5):
        eta, eta_dot, held = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
        expected = (model.linear_matrix @ np.r_[eta, eta_dot])[2:] + held
        got = modal_acceleration(model, eta, eta_dot, float("nan"), held)  # expanded: no delayed value used
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def test_kings_law_without_delay_is_integrated_at_fourth_order():
    # tau = 0 takes the RK4 path: the error halves 16-fold with the step
    def final(dt):
        sim = DuctSimulation(duct_parameters(2, heat_release="kings_law", tau=0.0), ETA0, ETA_DOT0, max_step=dt)
        sim.step(1.0, np.array([0.3, -0.2]))
        return np.r_[sim.eta, sim.eta_dot]

    states = [final(dt) for dt in (0.04, 0.02, 0.01, 0.005)]
    errors = [np.linalg.norm(a - b) for a, b in zip(states, states[1:], strict=False)]
    assert observed_orders(errors) == pytest.approx([4.0, 4.0], abs=0.4)
    assert errors[0] > 1e-10  # the path was stepped, not skipped


def test_acoustic_energy_is_the_specs_sum():
    # spec §1: E = 1/4 sum_j (eta_j^2 + eta_dot_j^2 / (j pi)^2)
    sim = DuctSimulation(duct_parameters(3, heat_release="expanded"), [0.4, -0.3, 0.2], [1.0, 0.5, -2.0])
    j = np.arange(1, 4)
    expected = 0.25 * np.sum(np.array([0.4, -0.3, 0.2]) ** 2 + np.array([1.0, 0.5, -2.0]) ** 2 / (j * np.pi) ** 2)
    assert sim.acoustic_energy() == pytest.approx(expected, rel=1e-14)


@pytest.mark.parametrize("options, message", [
    (dict(max_step=0.0), "max_internal_step must be finite and > 0, got 0.0"),
    (dict(max_step=float("nan")), "max_internal_step must be finite and > 0, got nan"),
    (dict(noise_std=-0.1), "noise_std must be finite and >= 0, got -0.1"),
    (dict(noise_std=float("inf")), "noise_std must be finite and >= 0, got inf"),
])
def test_simulation_settings_out_of_range_are_refused_by_name(options, message):
    with pytest.raises(ValueError) as refused:
        DuctSimulation(duct_parameters(2), ETA0, ETA_DOT0, **options)
    assert str(refused.value) == message


@pytest.mark.parametrize("h", [0.0, -0.01, float("nan"), float("inf")])
def test_a_step_must_be_finite_and_positive(h):
    sim = DuctSimulation(duct_parameters(2), ETA0, ETA_DOT0)
    with pytest.raises(ValueError) as refused:
        sim.step(h, np.zeros(2))
    assert str(refused.value) == f"step size must be finite and > 0, got {h!r}"
    assert sim.time == 0.0 and sim.steps == 0


@pytest.mark.parametrize("variant, tau", [("expanded", None), ("linear_delay", None), ("kings_law", None),
                                          ("kings_law", 0.0)])
def test_steps_count_communication_steps_whatever_the_sub_steps(variant, tau):
    # the noise of a reading is a function of this count (DuctSimulation's docstring)
    overrides = {} if tau is None else {"tau": tau}
    sim = DuctSimulation(duct_parameters(2, heat_release=variant, **overrides), ETA0, ETA_DOT0, max_step=0.01)
    for h in (0.01, 0.035, 0.2, 0.01, 0.004):  # one sub-step, several, across t = tau and 2 tau
        sim.step(h, np.zeros(2))
    assert sim.steps == 5
    assert sim.time == pytest.approx(0.259, abs=1e-15)


@pytest.mark.parametrize("keyword, value, message", [
    ("eta_start", [1.0, 2.0, 3.0], "eta_start must have N = 2 entries, got 3"),
    ("eta_dot_start", [0.0], "eta_dot_start must have N = 2 entries, got 1"),
    ("eta_start", [1.0, float("nan")], "eta_start must be finite, got [1.0, nan]"),
    ("eta_dot_start", [float("inf"), 0.0], "eta_dot_start must be finite, got [inf, 0.0]"),
])
def test_initial_values_are_refused_by_name(keyword, value, message):
    with pytest.raises(ValueError) as refused:
        DuctSimulation(duct_parameters(2), **{keyword: value})
    assert str(refused.value) == message


def test_a_simulation_starts_at_zero_unless_told_and_keeps_its_clock():
    p = duct_parameters(2, heat_release="linear_delay")
    assert DuctSimulation(p, ETA0).time == 0.0
    late = DuctSimulation(p, ETA0, ETA_DOT0, start_time=3.0)
    late.step(0.3, np.zeros(2))
    early = DuctSimulation(p, ETA0, ETA_DOT0)
    early.step(0.3, np.zeros(2))
    assert late.time == pytest.approx(3.3, abs=1e-15)
    # the delay equation is autonomous: the same solution, shifted (to round-off in t)
    np.testing.assert_allclose(late.z, early.z, rtol=1e-12, atol=1e-13)


def test_values_by_the_fmus_names_build_the_simulation_they_name():
    from rijke_cosim.plant.dynamics import duct_simulation_from_values

    values = {"tau": 0.1, "heat_release": "linear_delay", "eta_start": [0.3, -0.1], "eta_dot_start": [0.5, 0.25],
              "max_internal_step": 0.004, "noise_std": 0.02, "noise_seed": 7}
    sim = duct_simulation_from_values(2, 2, 4, values, start_time=1.5)
    assert sim.z.tolist() == [0.3, -0.1, 0.5, 0.25]
    assert (sim.max_step, sim.noise_std, sim.noise_seed, sim.time) == (0.004, 0.02, 7, 1.5)
    assert sim.params.tau == 0.1 and sim.params.heat_release == "linear_delay"
    plain = duct_simulation_from_values(2, 2, 4, {})
    assert (plain.noise_std, plain.noise_seed, plain.time) == (0.0, 0, 0.0)
    assert plain.eta.tolist() == [1.0, 0.8]  # the spec's default eta(0) for N = 2 (section 6)
    assert plain.eta_dot.tolist() == [0.0, 0.0]


def test_plant_outputs_are_the_declared_ones_with_the_simulations_values():
    from rijke_cosim.plant.dynamics import PLANT_OUTPUTS, plant_outputs

    sim = DuctSimulation(duct_parameters(2), ETA0, ETA_DOT0)
    sim.step(0.05, np.array([0.1, 0.2]))
    outputs = plant_outputs(sim)
    assert tuple(outputs) == PLANT_OUTPUTS == ("pressure", "velocity", "eta", "eta_dot", "acoustic_energy")
    pressure, velocity = sim.measure()
    assert outputs["pressure"].tolist() == pressure.tolist() and outputs["velocity"].tolist() == velocity.tolist()
    assert outputs["eta"].tolist() == sim.eta.tolist()
    assert outputs["eta_dot"].tolist() == sim.eta_dot.tolist()
    assert outputs["acoustic_energy"] == sim.acoustic_energy()


@pytest.mark.parametrize("variant", ["expanded", "linear_delay", "kings_law"])
def test_an_internal_step_longer_than_the_delay_is_capped_at_it(variant):
    # the delayed value must come from the history, never from inside the step being
    # taken: max_internal_step > tau behaves exactly as tau
    p = duct_parameters(2, heat_release=variant)

    def final(max_step):
        sim = DuctSimulation(p, ETA0, ETA_DOT0, max_step=max_step)
        for _ in range(4):
            sim.step(0.3, np.zeros(2))
        return sim.z

    assert final(1.0).tolist() == final(p.tau).tolist()


@pytest.mark.parametrize("variant", ["linear_delay", "kings_law"])
def test_without_delay_the_delayed_variants_are_their_undelayed_equations(variant):
    """At tau = 0 the linear-delay plant is the expanded one at tau = 0 (both linear,
    integrated exactly); King's law at tau = 0 is integrated by RK4 and agrees with the
    same linear plant at small amplitude (the difference falls as the amplitude squared)."""
    def final(v, scale):
        sim = DuctSimulation(duct_parameters(2, heat_release=v, tau=0.0), scale * ETA0, scale * ETA_DOT0,
                             max_step=0.001)
        for _ in range(10):
            sim.step(0.05, np.zeros(2))
        return sim.z / scale

    if variant == "linear_delay":
        assert final(variant, 1.0).tolist() == final("expanded", 1.0).tolist()
    else:
        gaps = [np.linalg.norm(final(variant, s) - final("expanded", s)) for s in (1e-2, 5e-3)]
        assert gaps[0] / gaps[1] == pytest.approx(2.0, rel=0.05) and gaps[0] < 1e-2


@pytest.mark.parametrize("variant, tau", [("expanded", None), ("linear_delay", None), ("kings_law", None),
                                          ("kings_law", 0.0)])
def test_a_disturbance_is_a_modal_acceleration_like_an_actuators(variant, tau):
    """Spec eq. (8): d enters each mode's equation as g u does, so a disturbance d and
    the command u = g^-1 d move the plant alike (to round-off), in every variant and on
    every integration path (exact, delayed, RK4 without delay)."""
    overrides = {} if tau is None else {"tau": tau}
    p = duct_parameters(2, heat_release=variant, **overrides)
    g = modal_matrices(p).input_matrix
    d = np.array([0.4, -0.3])
    by_disturbance = DuctSimulation(p, ETA0, ETA_DOT0, max_step=0.01)
    by_command = DuctSimulation(p, ETA0, ETA_DOT0, max_step=0.01)
    for _ in range(20):
        by_disturbance.step(0.05, np.zeros(2), d)
        by_command.step(0.05, np.linalg.solve(g, d))
    np.testing.assert_allclose(by_disturbance.z, by_command.z, rtol=1e-10, atol=1e-12)
    undisturbed = DuctSimulation(p, ETA0, ETA_DOT0, max_step=0.01)
    for _ in range(20):
        undisturbed.step(0.05, np.zeros(2))
    assert np.linalg.norm(undisturbed.z - by_disturbance.z) > 1e-2  # the disturbance did act


@pytest.mark.parametrize("variant", ["expanded", "linear_delay", "kings_law"])
def test_rollback_returns_to_the_checkpoint_bit_for_bit(variant):
    sim = DuctSimulation(duct_parameters(2, heat_release=variant), ETA0, ETA_DOT0, noise_std=0.01)
    sim.step(0.05, np.zeros(2))
    before, readings = sim.get_state(), [r.tolist() for r in sim.measure()]
    mark = sim.checkpoint()
    for _ in range(3):
        sim.step(0.05, np.array([1.0, -1.0]))
    sim.rollback(mark)
    after = sim.get_state()
    assert after.keys() == before.keys()
    assert all(np.array_equal(after[k], before[k]) for k in before)
    assert [r.tolist() for r in sim.measure()] == readings
    sim.step(0.05, np.zeros(2))  # and it steps on from there as it would have
    fresh = DuctSimulation(duct_parameters(2, heat_release=variant), ETA0, ETA_DOT0, noise_std=0.01)
    fresh.step(0.05, np.zeros(2))
    fresh.step(0.05, np.zeros(2))
    assert sim.z.tolist() == fresh.z.tolist()


def test_kings_law_keeps_its_digits_at_small_velocities_and_at_the_reversal():
    """Q = K (sqrt|1/3 + v| - sqrt(1/3)), 1/3 as the law writes it in binary, against
    50-digit decimal arithmetic: within a few units in the last place, also where the two
    roots nearly cancel (small v, where the plant's linearisation lives: the difference
    of the roots as written lost half the digits at v = 1e-8 and gave 0 below 1e-17) and
    at and past the reversal v = -1/3."""
    from decimal import Decimal, getcontext

    from rijke_cosim.plant.heat_release import ONE_THIRD, delayed_heat_release

    getcontext().prec = 50
    kings_constant = 5.299493367566761
    law = delayed_heat_release("kings_law", kings_constant)
    third = Decimal(ONE_THIRD)  # the binary value, exactly
    for v in [1e-30, -1e-22, 3e-17, 1e-12, -1e-8, 1e-3, 0.25, -0.3, -ONE_THIRD + 1e-9, -0.34, -2.0, 5.0]:
        exact = Decimal(kings_constant) * (abs(third + Decimal(v)).sqrt() - third.sqrt())
        got = law([v])[0]
        assert abs(Decimal(got) - exact) <= 8 * abs(exact) * Decimal(2.0**-52), (v, got, exact)
