"""The modal estimator: exact reconstruction from noise-free readings (against the mode
shapes written out here), and a refusal that says which readings cannot be inverted."""
import dataclasses

import numpy as np
import pytest

from rijke_cosim.controller import modal_estimator


def test_noise_free_readings_give_the_modes_back_exactly():
    x = np.array([0.15, 0.35, 0.55, 0.85])
    j = np.arange(1, 3)
    eta, eta_dot = np.array([0.7, -0.2]), np.array([0.05, 0.4])
    # spec §1: u'(x) = sum_j eta_j cos(j pi x), p'(x) = -sum_j (eta_dot_j / (j pi)) sin(j pi x)
    velocity = np.cos(np.outer(x, j * np.pi)) @ eta
    pressure = -np.sin(np.outer(x, j * np.pi)) @ (eta_dot / (j * np.pi))
    estimator = modal_estimator(tuple(x), 2)
    got_eta, got_eta_dot = estimator.estimate(pressure, velocity)
    np.testing.assert_allclose(got_eta, eta, rtol=1e-12)
    np.testing.assert_allclose(got_eta_dot, eta_dot, rtol=1e-12)
    # the one product a controller FMU takes over its (p, v) inputs: the same modes
    np.testing.assert_allclose(estimator.estimate_stacked(np.concatenate((pressure, velocity))),
                               np.concatenate((eta, eta_dot)), rtol=1e-12)
    with pytest.raises(dataclasses.FrozenInstanceError):  # shared between samples: it never changes
        estimator.velocity_pinv = None


@pytest.mark.parametrize("x_sensor, n, readings", [
    ((0.1234567, 0.1234567, 0.1234567), 2, "velocity"),  # three sensors in one place
    ((1.0,), 1, "pressure"),  # at the closed end the pressure of mode 1 vanishes, its velocity does not
])
def test_sensors_that_cannot_see_every_mode_are_refused_by_name(x_sensor, n, readings):
    with pytest.raises(ValueError) as refused:
        modal_estimator(x_sensor, n)
    shown = tuple(round(x, 6) for x in x_sensor)
    assert str(refused.value) == (f"x_sensor = {shown} cannot reconstruct N = {n} modes from {readings} readings "
                                  "(rank-deficient sensor matrix; need S >= N off the nodes)")
