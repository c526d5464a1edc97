"""The controller's sample() against numbers worked out here, element by element in plain
Python, from the spec's equations (§5): for sample n >= 1, z2' by the backward
difference (eta_dot_n - eta_dot_(n-1)) / h, c = z2' + k2d z2 + k1d z1, C = c.c / 2, one
explicit Euler step k1 += h a1 c.z1, k2 += h a2 c.z2, d_hat += h a_d c, then
u = g_hat^-1 (M^-1 G z1 + M^-1 C z2 - k1 z1 - k2 z2 - d_hat) with the updated values;
sample 0 only computes u_0. Only the nominal model's matrices are read from the code."""
import math

import numpy as np
import pytest

from rijke_cosim.controller import LearningController, LearningSettings, nominal_model
from rijke_cosim.plant import duct_parameters


def matvec(a, x):
    return [sum(a[i][j] * x[j] for j in range(len(x))) for i in range(len(a))]


def dot(x, y):
    return sum(p * q for p, q in zip(x, y, strict=True))


def law(model, k1, k2, d_hat, z1, z2):
    stiffness, damping, inverse = (m.tolist() for m in (model.stiffness, model.damping, model.input_inverse))
    minus_f = [a + b for a, b in zip(matvec(stiffness, z1), matvec(damping, z2), strict=True)]  # -f_hat(z)
    return matvec(inverse, [m - k1 * p - k2 * q - d for m, p, q, d in zip(minus_f, z1, z2, d_hat, strict=True)])


SAMPLES = [  # (t, z1 = eta, z2 = eta_dot); intervals 0.01, 0.015, 0.005, 0.01 (a host may vary its step)
    (0.0, [1.0, 0.8], [0.0, 0.0]),
    (0.01, [0.999, 0.7993], [-0.2, -0.14]),
    (0.025, [0.994, 0.7964], [-0.45, -0.29]),
    (0.03, [0.9905, 0.7951], [-0.52, -0.33]),
    (0.04, [0.9851, 0.7912], [-0.66, -0.41]),
]


# The defaults share values (k2d = a1 = a_d = 1.5, k1 = k2 = 1 at the start, d_hat = 0 on
# every mode): a law that took one for another would pass with them. The second set gives
# every setting and start value its own number.
DISTINCT = (LearningSettings(k1d=0.7, k2d=1.9, alpha1=2.3, alpha2=0.45, alpha_d=3.1), 0.8, 1.35, [0.2, -0.1])


@pytest.mark.parametrize("settings, k1_start, k2_start, d_hat_start",
                         [(LearningSettings(), 1.0, 1.0, [0.0, 0.0]), DISTINCT], ids=["defaults", "distinct"])
@pytest.mark.parametrize("mass_scale", [1.0, 1.25])
def test_the_first_samples_follow_the_spec_by_hand(mass_scale, settings, k1_start, k2_start, d_hat_start):
    model = nominal_model(duct_parameters(2, heat_release="expanded"), mass_scale)
    controller = LearningController(model, settings, k1_start, k2_start, np.array(d_hat_start))
    k1, k2, d_hat = k1_start, k2_start, list(d_hat_start)
    previous = None
    for t, z1, z2 in SAMPLES:
        if previous is not None:
            h = t - previous[0]
            z2_dot = [(now - before) / h for now, before in zip(z2, previous[2], strict=True)]
            c = [z2_dot[j] + settings.k2d * z2[j] + settings.k1d * z1[j] for j in range(2)]
            cost = 0.5 * dot(c, c)
            k1, k2 = k1 + h * settings.alpha1 * dot(c, z1), k2 + h * settings.alpha2 * dot(c, z2)
            d_hat = [d + h * settings.alpha_d * cj for d, cj in zip(d_hat, c, strict=True)]
        expected = law(model, k1, k2, d_hat, z1, z2)
        u = controller.sample(t, np.array(z1), np.array(z2))
        assert u.tolist() == pytest.approx(expected, rel=1e-12, abs=1e-12), t
        assert controller.learning.k1 == pytest.approx(k1, rel=1e-13)
        assert controller.learning.k2 == pytest.approx(k2, rel=1e-13)
        assert controller.learning.d_hat.tolist() == pytest.approx(d_hat, rel=1e-13, abs=1e-15)
        if previous is not None:
            assert controller.last_cost == pytest.approx(cost, rel=1e-13)
        previous = (t, z1, z2)
    assert controller.samples == len(SAMPLES)
    assert k1 != k1_start and k2 != k2_start and d_hat != d_hat_start  # the updates did something to compare


def test_saturation_clips_each_command_and_the_fixed_gain_controller_learns_nothing():
    model = nominal_model(duct_parameters(2, heat_release="expanded"))
    free = LearningController(model, LearningSettings())
    clipped = LearningController(model, LearningSettings(u_max=50.0))
    fixed = LearningController(model, LearningSettings().fixed_gain())
    for t, z1, z2 in SAMPLES:
        u = free.sample(t, np.array(z1), np.array(z2))
        assert clipped.sample(t, np.array(z1), np.array(z2)).tolist() == [max(-50.0, min(50.0, x)) for x in u]
        v = fixed.sample(t, np.array(z1), np.array(z2))
        assert v.tolist() == pytest.approx(law(model, 1.0, 1.0, [0.0, 0.0], z1, z2), rel=1e-12)
    assert any(abs(x) > 50 for x in law(model, 1.0, 1.0, [0.0, 0.0], SAMPLES[0][1], SAMPLES[0][2]))
    assert (fixed.learning.k1, fixed.learning.k2, fixed.learning.d_hat.tolist()) == (1.0, 1.0, [0.0, 0.0])
    assert math.isclose(free.learning.k1, 1.0) is False
