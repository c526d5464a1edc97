"""King's-law plant through reversals of the wire's flow: fourth order against an
independent solution (tests/helpers/delay_reference.py: the method of steps with
scipy's DOP853, split where the flow reverses), from the default start, whose flow
reverses 13 times in t in [0, 10] (v_f(0) = -0.34 < -1/3)."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from helpers.delay_reference import kings_law_reference

from rijke_cosim.plant import DuctSimulation, default_initial_eta, duct_parameters

STOP = 10.0
MAX_STEPS = (0.04, 0.02, 0.01, 0.005)  # three halvings, each a whole number of steps to STOP


@pytest.fixture(scope="module")
def reference() -> np.ndarray:
    p = duct_parameters(2, heat_release="kings_law")
    with warnings.catch_warnings():  # DOP853 says it raises an rtol below 2.2e-14 to that
        warnings.simplefilter("ignore", UserWarning)
        return kings_law_reference(p.zeta, p.x_f, p.tau, p.kings_constant, p.constants.gamma,
                                   default_initial_eta(2), STOP, rtol=1e-14)


def error_at(max_step: float, reference: np.ndarray) -> tuple[float, int]:
    """Relative error at STOP stepping by max_step, and the reversals the plant met."""
    sim = DuctSimulation(duct_parameters(2, heat_release="kings_law"), default_initial_eta(2), max_step=max_step)
    met = set()
    for _ in range(round(STOP / max_step)):
        sim.step(max_step, np.zeros(2))
        met.update(round(t, 3) for t in sim.history.crossings_between(-1.0, STOP))
    return float(np.linalg.norm(sim.z - reference) / np.linalg.norm(reference)), len(met)


def test_fourth_order_through_reversals_of_the_flow(reference):
    errors, reversals = zip(*(error_at(h, reference) for h in MAX_STEPS), strict=True)
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    print("max_internal_step", MAX_STEPS, "relative error", [f"{e:.3g}" for e in errors],
          "orders", np.round(orders, 2), "reversals", reversals)
    assert all(n == 13 for n in reversals[1:])  # the coarsest step may see one less (a near miss)
    assert np.all(orders >= 3.5), orders
    assert np.log2(errors[0] / errors[-1]) / 3 >= 3.5
    assert errors[2] < 1e-7  # at the default step, three orders of magnitude better than halving (1.2e-4)


def test_the_reference_is_converged_beyond_what_the_test_measures(reference):
    p = duct_parameters(2, heat_release="kings_law")
    looser = kings_law_reference(p.zeta, p.x_f, p.tau, p.kings_constant, p.constants.gamma,
                                 default_initial_eta(2), STOP, rtol=1e-12)
    assert np.linalg.norm(looser - reference) / np.linalg.norm(reference) < 1e-10  # the finest error above: 5e-10
