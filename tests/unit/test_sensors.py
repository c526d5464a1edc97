"""Sensor noise: seeded, reproducible per sample, of the requested size, off by default."""
import numpy as np
import pytest

from rijke_cosim.plant import DuctSimulation, default_initial_eta, duct_parameters, sensor_noise


def test_noise_is_a_pure_function_of_seed_and_sample():
    a = sensor_noise(3, 17, 4, 0.1)
    assert all(np.array_equal(x, y) for x, y in zip(a, sensor_noise(3, 17, 4, 0.1), strict=True))
    assert not np.array_equal(a[0], sensor_noise(3, 18, 4, 0.1)[0])
    assert not np.array_equal(a[0], sensor_noise(4, 17, 4, 0.1)[0])


def test_noise_has_the_requested_spread_and_no_bias():
    draws = np.concatenate([np.concatenate(sensor_noise(1, n, 4, 0.05)) for n in range(4000)])
    assert draws.std() == pytest.approx(0.05, rel=0.03)
    assert abs(draws.mean()) < 4 * 0.05 / np.sqrt(draws.size)


def test_readings_are_noise_free_by_default_and_noisy_on_request():
    p = duct_parameters(2)
    clean = DuctSimulation(p, default_initial_eta(2))
    noisy = DuctSimulation(p, default_initial_eta(2), noise_std=0.01, noise_seed=5)
    for sim in (clean, noisy):
        sim.step(0.01, np.zeros(2))
    pressure, velocity = clean.measure()
    np.testing.assert_array_equal(pressure, clean.pressures())
    noisy_p, noisy_v = noisy.measure()
    np.testing.assert_allclose(np.r_[noisy_p - pressure, noisy_v - velocity],
                               np.concatenate(sensor_noise(5, 1, 4, 0.01)), rtol=0, atol=1e-15)


@pytest.mark.parametrize("std", [1.0, 0.25])
def test_every_reading_carries_the_noise_of_its_seed_and_sample(std):
    """A reading is the noise-free one plus sensor_noise(seed, steps taken, S, std), into
    an output buffer as into a fresh array; the default seed is 0."""
    p = duct_parameters(2)
    quiet = DuctSimulation(p, default_initial_eta(2))
    noisy = DuctSimulation(p, default_initial_eta(2), noise_std=std)
    for sample in range(3):
        clean_p, clean_v = quiet.measure()
        noise_p, noise_v = sensor_noise(0, sample, 4, std)
        p_read, v_read = noisy.measure()
        np.testing.assert_allclose(p_read, clean_p + noise_p, rtol=0, atol=1e-15)
        np.testing.assert_allclose(v_read, clean_v + noise_v, rtol=0, atol=1e-15)
        out = np.empty(8)
        noisy.measure_into(out)
        np.testing.assert_allclose(out, np.r_[clean_p + noise_p, clean_v + noise_v], rtol=0, atol=1e-15)
        assert np.abs(noise_p).max() > 0.01 * std  # noise there is
        quiet.step(0.01, np.zeros(2))
        noisy.step(0.01, np.zeros(2))
