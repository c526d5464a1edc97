"""Modal matrices and mode shapes against the PDE and the spec's formulas."""
import numpy as np
import pytest

from rijke_cosim.plant import acoustic_energy, duct_parameters, modal_matrices, pressure_shapes, velocity_shapes

SPEC_K = 5.2995  # spec §6
SPEC_TAU = 0.11467


def test_mode_shapes_satisfy_momentum_equation():
    """v_t + p_x = 0 for v = cos(j pi x) eta, p = -sin(j pi x)/(j pi) eta_dot."""
    n, x, dx = 4, np.linspace(0.05, 0.95, 19), 1e-6
    rng = np.random.default_rng(1)
    eta_dot = rng.standard_normal(n)
    v_t = velocity_shapes(x, n) @ eta_dot  # d/dt of v = V eta
    p_x = (pressure_shapes(x + dx, n) - pressure_shapes(x - dx, n)) / (2 * dx) @ eta_dot
    np.testing.assert_allclose(v_t + p_x, 0.0, atol=1e-8)


def test_energy_is_the_integral_of_the_fields():
    n = 5
    rng = np.random.default_rng(2)
    eta, eta_dot = rng.standard_normal(n), rng.standard_normal(n)
    x = np.linspace(0, 1, 20001)
    p = pressure_shapes(x, n) @ eta_dot
    v = velocity_shapes(x, n) @ eta
    assert acoustic_energy(eta, eta_dot) == pytest.approx(np.trapezoid(0.5 * (p**2 + v**2), x), rel=1e-8)


@pytest.mark.parametrize("n", [1, 2, 3, 10, 20])
def test_modal_matrices_match_spec_formulas(n):
    p = duct_parameters(n, n_sensors=max(4, n))
    m = modal_matrices(p)
    j = np.arange(1, n + 1)
    w = j * np.pi
    zeta = 0.04 * j**2 + 0.004 * np.sqrt(j)
    a = 0.4 * np.sqrt(3) * SPEC_K
    phi, psi = np.sin(w * 0.7), np.cos(w * 0.7)
    np.testing.assert_allclose(m.M, np.diag(1 / w))
    # the spec prints K and tau to 5 digits: compare to that precision of the largest term
    np.testing.assert_allclose(m.C, np.diag(zeta / w) - a * SPEC_TAU * np.outer(phi, psi), atol=1e-4 * a * SPEC_TAU)
    np.testing.assert_allclose(m.G, np.diag(w) + a * np.outer(phi, psi), rtol=1e-4)
    phi_a = np.sin(np.outer(w, p.x_actuator))
    np.testing.assert_allclose(m.B, -2 * 1.4 * phi_a * 0.01)


def test_mass_scale_scales_only_mass_dependent_terms():
    p = duct_parameters(2)
    m1, m2 = modal_matrices(p), modal_matrices(p, mass_scale=1.25)
    np.testing.assert_allclose(m2.M, 1.25 * m1.M)
    coupling = m1.a * np.outer(m1.phi_f, m1.psi_f)
    np.testing.assert_allclose(m2.G - coupling, 1.25 * (m1.G - coupling))
    np.testing.assert_allclose(m2.C + p.tau * coupling, 1.25 * (m1.C + p.tau * coupling))
    np.testing.assert_array_equal(m2.B, m1.B)
