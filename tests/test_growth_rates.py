"""Open-loop growth rate and frequency against independent eigenvalue computations.

The truth is built here from the spec's printed numbers (K = 5.2995, tau = 0.11467,
zeta_j = 0.04 j^2 + 0.004 sqrt j), not from the plant package's matrices. The simulated
rate is read off the trajectory by a rank-2 dynamic mode decomposition of late samples,
when the rightmost root dominates.
"""
import numpy as np
import pytest

from rijke_cosim.plant import DuctSimulation, default_initial_eta, duct_parameters

N, X_F, K_SPEC, TAU_SPEC, GAMMA = 2, 0.7, 5.2995, 0.11467, 1.4


def spec_pieces(n=N):
    j = np.arange(1, n + 1)
    w = j * np.pi
    zeta = np.diag(0.04 * j**2 + 0.004 * np.sqrt(j))
    a = (GAMMA - 1) * np.sqrt(3) * K_SPEC
    coupling = a * np.diag(w) @ np.outer(np.sin(w * X_F), np.cos(w * X_F))  # a M^-1 phi psi^T
    return zeta, np.diag(w**2), coupling


def expanded_eigenvalues(n=N):
    zeta, omega2, coupling = spec_pieces(n)
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-omega2 - coupling, -zeta + TAU_SPEC * coupling]])
    return np.linalg.eigvals(a)


def delay_root(s0, n=N):
    """Newton on det(s^2 I + s Z + Omega^2 + a M^-1 phi psi^T e^{-s tau}) = 0."""
    zeta, omega2, coupling = spec_pieces(n)

    def det(s):
        return np.linalg.det(s**2 * np.eye(n) + s * zeta + omega2 + coupling * np.exp(-s * TAU_SPEC))

    s = complex(s0)
    for _ in range(50):
        h = 1e-7 * max(1.0, abs(s))
        ds = det(s) / ((det(s + h) - det(s - h)) / (2 * h))
        s -= ds
        if abs(ds) < 1e-13:
            return s
    raise AssertionError("Newton did not converge")


def measured_dominant_root(variant, t_start=30.0, t_end=50.0, dt=0.05):
    sim = DuctSimulation(duct_parameters(N, heat_release=variant), default_initial_eta(N))
    snapshots = []
    while sim.time < t_end - 1e-9:
        sim.step(dt, np.zeros(N))
        if sim.time >= t_start - 1e-9:
            snapshots.append(np.r_[sim.eta, sim.eta_dot])
    z = np.array(snapshots).T
    u, s, vh = np.linalg.svd(z[:, :-1], full_matrices=False)
    u, s, vh = u[:, :2], s[:2], vh[:2]
    mu = np.linalg.eigvals(u.T @ z[:, 1:] @ vh.T / s)
    lam = np.log(mu) / dt
    return lam[np.argmax(lam.imag)]


def assert_root_close(measured, expected, rel=0.005):
    assert measured.real == pytest.approx(expected.real, rel=rel), "growth rate"
    assert measured.imag == pytest.approx(expected.imag, rel=rel), "frequency"


def test_expanded_growth_matches_state_matrix_eigenvalue():
    eig = expanded_eigenvalues()
    expected = eig[np.argmax(eig.real + 1e-9 * eig.imag)]
    assert expected.real > 0  # the open loop is unstable
    assert_root_close(measured_dominant_root("expanded"), expected)


def test_linear_delay_growth_matches_characteristic_root():
    eig = expanded_eigenvalues()
    start = eig[np.argmax(eig.real + 1e-9 * eig.imag)]
    expected = delay_root(start)
    assert expected.real > 0
    # the true delay moves the root measurably away from the expanded one
    assert abs(expected - start) > 0.01
    assert_root_close(measured_dominant_root("linear_delay"), expected)


def test_kings_law_saturates_into_a_limit_cycle():
    sim = DuctSimulation(duct_parameters(N, heat_release="kings_law"), default_initial_eta(N))
    energy = []
    for _ in range(10000):  # t = 100
        sim.step(0.01, np.zeros(N))
        energy.append(sim.acoustic_energy())
    energy = np.array(energy)
    late, later = energy[5000:7500], energy[7500:]
    # bounded and sustained: neither decays nor keeps growing exponentially
    assert late.max() < 50 and later.max() < 50
    assert later.mean() > 0.1
    assert later.max() / late.max() == pytest.approx(1.0, abs=0.5)
