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


def measured_dominant_root(variant, t_start=30.0, t_end=50.0, dt=0.05, max_step=0.01):
    sim = DuctSimulation(duct_parameters(N, heat_release=variant), default_initial_eta(N), max_step=max_step)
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


def test_linear_delay_root_converges_at_fourth_order_as_the_internal_step_shrinks():
    """The measured root converges as max_internal_step halves with differences falling
    by about 2^4 (the integrator's order), to the characteristic root of the delay
    equation (Newton, from the spec's printed numbers: K to five digits, hence 5e-5)."""
    eig = expanded_eigenvalues()
    expected = delay_root(eig[np.argmax(eig.real + 1e-9 * eig.imag)])
    steps = (0.1, 0.05, 0.025, 0.0125)
    roots = [measured_dominant_root("linear_delay", dt=0.1, max_step=h) for h in steps]
    differences = [abs(a - b) for a, b in zip(roots, roots[1:], strict=False)]
    orders = [np.log2(a / b) for a, b in zip(differences, differences[1:], strict=False)]
    assert all(3.3 < order < 4.7 for order in orders), (differences, orders)
    assert abs(roots[-1] - expected) < 5e-5 * abs(expected), (roots[-1], expected)


def limit_cycle(eta_start, t_end=600.0, variant="kings_law"):
    """Acoustic energy and heater velocity v_f over time, every 0.01, without control."""
    sim = DuctSimulation(duct_parameters(N, heat_release=variant), np.array(eta_start))
    energy, v_f = [], []
    for _ in range(int(round(t_end / 0.01))):
        sim.step(0.01, np.zeros(N))
        energy.append(sim.acoustic_energy())
        v_f.append(float(sim.model.psi_f.dot(sim.eta)))
    return np.array(energy), np.array(v_f)


@pytest.mark.slow
def test_kings_law_saturates_onto_one_attractor_whatever_the_start():
    """Past its transient (t >= 100) King's law holds the oscillation on one attractor:
    from three initial states, small, the paper's and large, the mean acoustic energy over
    [100, 350) and [350, 600) is the same to 3 %, neither growing nor decaying; the
    saturation is the law's kink, so the heater's flow reverses (1/3 + v_f < 0) for much
    of the time; and the same delay without the saturation (linear_delay) grows past
    1e6 by t = 100."""
    means, reversed_flow = [], []
    for eta_start in ([0.1, 0.05], [1.0, 0.8], [2.0, -1.0]):
        energy, v_f = limit_cycle(eta_start)
        means += [energy[10000:35000].mean(), energy[35000:].mean()]
        reversed_flow.append(np.mean(v_f[10000:] < -1 / 3))
    assert max(means) / min(means) < 1.03, means
    assert all(0.1 < fraction < 0.5 for fraction in reversed_flow), reversed_flow
    energy, _ = limit_cycle([1.0, 0.8], t_end=100.0, variant="linear_delay")
    assert energy[-1] > 1e6 * energy[0]
