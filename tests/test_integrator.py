"""Convergence order of the plant's RK4 integrator, and the delay history's interpolation."""
import numpy as np
import pytest
from scipy.linalg import expm

from plant import DelayHistory, DuctSimulation, duct_parameters, modal_matrices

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


def test_expanded_converges_at_fourth_order_to_the_exact_solution():
    p = duct_parameters(2, heat_release="expanded")
    exact = expm(modal_matrices(p).state_matrix() * 2.0) @ np.r_[ETA0, ETA_DOT0]
    errors = [np.linalg.norm(final_state("expanded", dt) - exact) for dt in STEPS]
    assert observed_orders(errors) == pytest.approx([4.0] * 3, abs=0.15)


@pytest.mark.parametrize("variant", ["linear_delay", "kings_law"])
def test_delayed_variants_converge_at_fourth_order(variant):
    # Self-convergence over a refinement series (no closed form for a delay equation).
    # The amplitude keeps |v_f| < 1/3, where King's law is smooth; with eta_dot(0) != 0
    # the solution's derivative jumps at t = tau, which the integrator must step onto.
    states = [final_state(variant, dt) for dt in STEPS + [STEPS[-1] / 2]]
    errors = [np.linalg.norm(a - b) for a, b in zip(states[:-1], states[1:])]
    assert observed_orders(errors) == pytest.approx([4.0] * 3, abs=0.15)


def test_internal_step_is_independent_of_communication_step():
    # The same max internal step through communication steps of 0.01 and 0.04 lands
    # on the same result to the integrator's accuracy.
    a = final_state("kings_law", 0.0025, h=0.01)
    b = final_state("kings_law", 0.0025, h=0.04)
    assert np.linalg.norm(a - b) < 1e-7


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
