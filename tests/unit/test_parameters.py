"""Parameters against the numbers printed in spec §6, and their validation."""
import math

import numpy as np
import pytest

from rijke_cosim.plant import (
    PhysicalConstants,
    damping_coefficients,
    default_time_delay,
    duct_parameters,
    kings_constant,
)


def test_kings_constant_matches_spec():
    assert kings_constant(PhysicalConstants()) == pytest.approx(5.2995, abs=5e-5)


def test_default_delay_matches_spec():
    assert default_time_delay(PhysicalConstants()) == pytest.approx(0.11467, abs=5e-6)


def test_damping_matches_table_and_extends_by_formula():
    assert damping_coefficients(3) == pytest.approx([0.0440, 0.1657, 0.3669], abs=5e-5)
    j = 10
    assert damping_coefficients(10)[-1] == pytest.approx(0.04 * j**2 + 0.004 * math.sqrt(j))


def test_spec_defaults():
    p = duct_parameters(2)
    assert p.x_actuator == (0.25, 0.75)
    assert p.x_sensor == (0.15, 0.35, 0.55, 0.85)
    assert p.alpha_actuator == (0.01, 0.01)
    assert p.x_f == 0.7
    assert duct_parameters(3).x_actuator == (0.2, 0.5, 0.8)


@pytest.mark.parametrize("n", [1, 2, 3, 10, 20])
def test_any_number_of_modes_gets_valid_defaults(n):
    s = max(4, n + 2)
    p = duct_parameters(n, n_sensors=s)
    assert p.n_modes == n and p.n_actuators == n and len(p.zeta) == n
    j = np.arange(1, n + 1)
    np.testing.assert_allclose(p.zeta, 0.04 * j**2 + 0.004 * np.sqrt(j), rtol=1e-12)  # spec §6's formula
    x_a, x_s = np.array(p.x_actuator), np.array(p.x_sensor)
    assert np.all((0 < x_a) & (x_a < 1)) and np.all((0 < x_s) & (x_s < 1)) and len(x_s) == s
    # actuators that reach every mode, sensors from which eta and eta_dot can be solved
    # (spec §4), written out here: sin(j pi x) for the actuators and velocities, cos for pressures
    assert np.linalg.cond(np.sin(np.outer(j * np.pi, x_a))) < 1e3
    assert np.linalg.cond(np.sin(np.outer(x_s, j * np.pi))) < 1e3
    assert np.linalg.cond(np.cos(np.outer(x_s, j * np.pi))) < 1e3


@pytest.mark.parametrize(
    "overrides, needle",
    [
        (dict(x_f=1.2), "x_f"),
        (dict(x_f=0.0), "x_f"),
        (dict(x_actuator=(0.25, 1.5)), "x_actuator[2]"),
        (dict(x_sensor=(0.15, -0.1, 0.5, 0.8)), "x_sensor[2]"),
        (dict(tau=-0.1), "tau"),
        (dict(zeta=(0.04, -0.1)), "zeta[2]"),
        (dict(x_actuator=(0.5, 0.5)), "rank-deficient"),
        (dict(x_sensor=(0.3,)), "S >= N"),
        (dict(heat_release="quadratic"), "heat_release"),
        (dict(alpha_actuator=(0.01, 0.0)), "alpha_actuator[2]"),
        (dict(constants=PhysicalConstants(T_w=200.0)), "T_w"),
    ],
)
def test_bad_parameters_are_refused_by_name(overrides, needle):
    with pytest.raises(ValueError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        duct_parameters(2, **overrides)


def test_zero_modes_refused():
    with pytest.raises(ValueError, match="n_modes"):
        duct_parameters(0)


def test_node_sensors_refused():
    # x = 0.5 is a velocity node of mode 1 and a pressure node of mode 2: two sensors
    # there cannot see both modes.
    with pytest.raises(ValueError, match="rank-deficient"):
        duct_parameters(2, n_sensors=2, x_sensor=(0.5, 0.5))
    assert np.isfinite(duct_parameters(2, n_sensors=2, x_sensor=(0.2, 0.6)).x_sensor).all()


def test_an_unknown_heat_release_law_is_refused_by_name():
    from rijke_cosim.plant.heat_release import delayed_heat_release

    with pytest.raises(ValueError) as refused:
        delayed_heat_release("quadratic", 5.2995)
    assert str(refused.value) == "heat_release must be expanded, linear_delay or kings_law; got 'quadratic'"


def test_parameters_are_refused_every_time_though_valid_ones_are_checked_once():
    # validate() remembers parameters it found valid (a sweep asks again and again);
    # an invalid set is refused at every call, and equal parameters built anew pass
    from dataclasses import replace

    from rijke_cosim.plant.parameters import validate

    good = duct_parameters(2)
    bad = replace(good, x_f=1.5)
    for _ in range(2):
        validate(good)
        validate(duct_parameters(2))
        with pytest.raises(ValueError, match="x_f"):
            validate(bad)
    with pytest.raises(ValueError, match=r"zeta\[2\]"):  # fields of lists: checked, not remembered
        validate(replace(good, zeta=[0.1, -1.0]))
