"""The baseline controllers (FixedGainController, LqrController) against truths formed
here from the model's equations (spec §3), not from the project's code:

- the gain each FMU applies, measured at its ports (modal feedback, unit inputs);
- the LQR's continuous closed loop A - B K has the stable half of the Hamiltonian's
  eigenvalues (which characterise the Riccati solution), and its cost is a minimum;
- the fixed-gain law places every mode at the roots of s^2 + k2 s + k1 (feedback
  linearisation on an exact model);
- co-simulated, the coupled step's spectral radius equals that of the exactly sampled
  loop Phi - Gamma K (zero-order hold, Phi = e^{Ah}).
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from fmpy.fmi1 import FMICallException
from helpers.fmu_helpers import LoadedFMU

from rijke_cosim.orchestration.config.scenario import ScenarioError, load_scenario
from rijke_cosim.orchestration.stability_analysis import stability

ERROR = r"status 3 \(error\)"  # fmi2Error
GAMMA, X_F, TAU = 1.4, 0.7, 0.11466666666666668  # spec Table 2 and §6 (case1's duct)
X_ACTUATOR, ALPHA = (0.25, 0.75), (0.01, 0.01)  # spec §4, N = K = 2


def zeta(j: np.ndarray) -> np.ndarray:
    """Spec §6: zeta_j = 0.04 j^2 + 0.004 sqrt(j)."""
    return 0.04 * j**2 + 0.004 * np.sqrt(j)


def plant_matrices(kings_constant: float, n: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of z' = A z + B u, z = (eta, eta_dot), for the expanded duct, written from
    spec §3: M = diag(1/(j pi)), C = D_d - a tau phi psi^T, G = W + a phi psi^T,
    B = -2 gamma Phi_a diag(alpha)."""
    w = np.pi * np.arange(1, n + 1)
    a = (GAMMA - 1.0) * np.sqrt(3.0) * kings_constant
    phi, psi = np.sin(w * X_F), np.cos(w * X_F)
    m = np.diag(1.0 / w)
    c = m @ np.diag(zeta(np.arange(1, n + 1))) - a * TAU * np.outer(phi, psi)
    g = m @ np.diag(w**2) + a * np.outer(phi, psi)
    b = -2.0 * GAMMA * np.sin(np.outer(w, X_ACTUATOR)) * np.asarray(ALPHA)
    m_inv = np.linalg.inv(m)
    return (np.block([[np.zeros((n, n)), np.eye(n)], [-m_inv @ g, -m_inv @ c]]),
            np.vstack([np.zeros((n, len(X_ACTUATOR))), m_inv @ b]))


@pytest.fixture(scope="module")
def kings_constant() -> float:
    from rijke_cosim.plant import duct_parameters

    return duct_parameters(2).kings_constant  # a value of Table 2's constants, not an equation of §3


def applied_gain(fmu_path, parameters: dict, n: int = 2) -> np.ndarray:
    """K of u = -K z as the FMU applies it: modal feedback, each unit state at its
    inputs in turn, one sample each."""
    fmu = LoadedFMU(fmu_path)
    fmu.initialize({"feedback": "modal", **parameters})
    columns = []
    for i in range(2 * n):
        z = np.eye(2 * n)[i]
        fmu.set({**{f"eta[{j + 1}]": z[j] for j in range(n)}, **{f"eta_dot[{j + 1}]": z[n + j] for j in range(n)}})
        fmu.fmu.doStep(0.01 * i, 0.01)
        columns.append(fmu.real("actuator[1]", "actuator[2]"))
    fmu.free()
    return -np.array(columns).T


LQR_WEIGHTS = {"q_eta[1]": 2.0, "q_eta[2]": 0.5, "q_eta_dot[1]": 1.0, "q_eta_dot[2]": 3.0,
               "r_actuator[1]": 0.01, "r_actuator[2]": 0.002}


def test_lqr_closed_loop_has_the_stable_half_of_the_hamiltonian_spectrum(build, kings_constant):
    gain = applied_gain(build("LqrController"), LQR_WEIGHTS)
    a, b = plant_matrices(kings_constant)
    q = np.diag([LQR_WEIGHTS[k] for k in ("q_eta[1]", "q_eta[2]", "q_eta_dot[1]", "q_eta_dot[2]")])
    r = np.diag([LQR_WEIGHTS["r_actuator[1]"], LQR_WEIGHTS["r_actuator[2]"]])
    hamiltonian = np.block([[a, -b @ np.linalg.solve(r, b.T)], [-q, -a.T]])
    stable_half = np.sort_complex(np.array([z for z in np.linalg.eigvals(hamiltonian) if z.real < 0]))
    closed_loop = np.sort_complex(np.linalg.eigvals(a - b @ gain))
    print("LQR closed-loop eigenvalues:", np.round(closed_loop, 4))
    assert len(stable_half) == 4 and np.all(closed_loop.real < 0)
    np.testing.assert_allclose(closed_loop, stable_half, rtol=1e-8)


def test_lqr_gain_is_a_minimum_of_the_quadratic_cost(build, kings_constant):
    """J(K) = trace(P_K) (the cost averaged over unit initial states), with P_K from the
    closed loop's Lyapunov equation: every nearby stabilising gain costs more."""
    gain = applied_gain(build("LqrController"), LQR_WEIGHTS)
    a, b = plant_matrices(kings_constant)
    q = np.diag([2.0, 0.5, 1.0, 3.0])
    r = np.diag([0.01, 0.002])

    def cost(k: np.ndarray) -> float:
        closed = a - b @ k
        assert np.all(np.linalg.eigvals(closed).real < 0)
        return float(np.trace(scipy.linalg.solve_continuous_lyapunov(closed.T, -(q + k.T @ r @ k))))

    best, rng = cost(gain), np.random.default_rng(3)
    for _ in range(20):
        other = cost(gain + 1e-3 * np.abs(gain).max() * rng.standard_normal(gain.shape))
        assert other > best
    print(f"LQR cost trace(P) = {best:.6g}")


def test_fixed_gain_law_places_every_mode_at_the_target_roots(build, kings_constant):
    k1, k2 = 1.3, 0.9
    gain = applied_gain(build("FixedGainController"), {"k1_start": k1, "k2_start": k2})
    a, b = plant_matrices(kings_constant)
    target = np.array([1.0, k2, k1])  # each of the two modes: s^2 + k2 s + k1
    # compared as characteristic polynomials: a double root is ill-conditioned, its coefficients are not
    np.testing.assert_allclose(np.poly(a - b @ gain), np.polymul(target, target), rtol=0, atol=1e-9)


def test_fixed_gain_controller_has_no_learning_rates(build):
    names = set(LoadedFMU(build("FixedGainController")).vr)
    assert not names & {"alpha1", "alpha2", "alpha_d"}
    assert {"k1_start", "k2_start", "actuator[1]", "pressure[4]", "eta_dot[2]"} <= names


def sampled_radius(a: np.ndarray, b: np.ndarray, gain: np.ndarray, h: float) -> float:
    """The spectral radius of the exactly sampled loop z_{n+1} = (Phi - Gamma K) z_n."""
    n, m = b.shape
    augmented = scipy.linalg.expm(np.block([[a, b], [np.zeros((m, n + m))]]) * h)
    phi, gamma = augmented[:n, :n], augmented[:n, n:]
    return float(np.max(np.abs(np.linalg.eigvals(phi - gamma @ gain))))


@pytest.mark.parametrize("model, parameters", [("LqrController", {}), ("FixedGainController", {})])
def test_coupled_step_has_the_spectral_radius_of_the_exactly_sampled_loop(build, kings_constant, fmu_dir, model,
                                                                          parameters):
    gain = applied_gain(build(model), parameters)
    a, b = plant_matrices(kings_constant)
    scenario = load_scenario("case1").with_overrides(controller_model=model, stop_time=20.0)
    steps = [0.01, 0.05, 0.1]
    [result] = stability(scenario, steps, fmu_dir=fmu_dir)
    expected = [sampled_radius(a, b, gain, h) for h in steps]
    print(f"{model}: rho(h) coupled {result.spectral_radius}, exactly sampled {expected}")
    np.testing.assert_allclose(result.spectral_radius, expected, rtol=0, atol=1e-6)


@pytest.mark.parametrize("name, value, needle", [
    ("q_eta[2]", 0.0, "q_eta[2]"), ("q_eta_dot[1]", -1.0, "q_eta_dot[1]"), ("r_actuator[2]", float("nan"),
                                                                            "r_actuator[2]"),
])
def test_lqr_weights_that_are_not_positive_definite_are_refused(build, name, value, needle):
    fmu = LoadedFMU(build("LqrController"))
    fmu.fmu.setupExperiment(startTime=0.0)
    fmu.fmu.enterInitializationMode()
    fmu.set({name: value})
    with pytest.raises(FMICallException, match=ERROR):
        fmu.fmu.exitInitializationMode()
    assert any(needle in m and "positive definite" in m for m in fmu.errors()), fmu.messages
    fmu.fmu.freeInstance()


def test_lqr_refuses_a_nominal_model_it_cannot_stabilise(build):
    """Mode 2 undamped, with the heater and the one actuator on its node (x = 0.5): an
    oscillation nothing moves, which no gain can make decay."""
    fmu = LoadedFMU(build("LqrController", 2, 1, 4))
    fmu.fmu.setupExperiment(startTime=0.0)
    fmu.fmu.enterInitializationMode()
    fmu.set({"x_actuator[1]": 0.5, "x_f": 0.5, "zeta[2]": 0.0})
    with pytest.raises(FMICallException, match=ERROR):
        fmu.fmu.exitInitializationMode()
    assert any("not stabilisable" in m and "x_actuator" in m for m in fmu.errors()), fmu.messages
    fmu.fmu.freeInstance()


def test_lqr_controls_more_modes_than_it_has_actuators(build):
    """Unlike the learning law (which needs K >= N), LQR needs only a stabilisable pair."""
    fmu = LoadedFMU(build("LqrController", 3, 2, 4))
    fmu.initialize({"feedback": "modal"})
    fmu.set({"eta[2]": 1.0})
    fmu.fmu.doStep(0.0, 0.01)
    assert np.all(np.isfinite(fmu.real("actuator[1]", "actuator[2]"))) and fmu.errors() == []
    fmu.free()


def test_an_unknown_controller_is_refused_with_the_list(tmp_path):
    with pytest.raises(ScenarioError, match="LearningController, FixedGainController, LqrController"):
        load_scenario("case1").with_overrides(controller_model="PidController")
