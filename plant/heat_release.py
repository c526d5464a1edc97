"""Heat release of the hot wire (spec §2): three variants of King's law.

v_f is the acoustic velocity at the heater, v_f = psi_f^T eta. All values nondimensional.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from math import sqrt

SQRT_THIRD = sqrt(1.0 / 3.0)
ONE_THIRD = SQRT_THIRD**2  # as King's law is written (it rounds to 1/3 exactly)


def heat_release(
    variant: str,
    kings_constant: float,
    tau: float,
    v_f: float,
    v_f_dot: float,
    v_f_delayed: float,
) -> float:
    """Heat-release rate Q(t) for one of the variants of spec §2.

    Args:
        variant: "expanded" (paper eq. 11, delay expanded to first order: uses v_f and
            v_f_dot now), "linear_delay" (linearised, true delay) or "kings_law"
            (nonlinear, true delay); the last two use v_f_delayed = v_f(t - tau).
        kings_constant: K of spec §2.
        tau: the time delay (used by "expanded" only; the others get v_f(t - tau)).
        v_f, v_f_dot: velocity at the heater and its time derivative at t.
        v_f_delayed: v_f(t - tau).
    """
    if variant == "expanded":
        return _slope(kings_constant) * (v_f - tau * v_f_dot)
    return delayed_heat_release(variant, kings_constant)((v_f_delayed,))[0]


def delayed_heat_release(variant: str, kings_constant: float) -> Callable[[Sequence[float]], list[float]]:
    """Q at each of a few values of v_f(t - tau), for the true-delay variants
    ("linear_delay", "kings_law"; spec §2), the variant resolved once: the delayed plant
    evaluates Q at the four nodes of every internal step, in one call."""
    if variant == "kings_law":
        def kings_law(v_f_delayed: Sequence[float]) -> list[float]:
            # sqrt|1/3 + v| - sqrt(1/3) = (|1/3 + v| - 1/3) / (sqrt|1/3 + v| + sqrt(1/3)), whose
            # numerator is v (or -2/3 - v where the flow reverses): the difference of two
            # close roots without their cancellation, which at small v loses the digits a
            # linearisation needs (and gives Q = 0 for |v| < 1e-17)
            return [kings_constant * (v if v >= -ONE_THIRD else -v - 2.0 * ONE_THIRD)
                    / (sqrt(abs(ONE_THIRD + v)) + SQRT_THIRD) for v in v_f_delayed]
        return kings_law
    if variant == "linear_delay":
        slope = _slope(kings_constant)
        return lambda v_f_delayed: [slope * v for v in v_f_delayed]
    raise ValueError(f"heat_release must be expanded, linear_delay or kings_law; got {variant!r}")


def _slope(kings_constant: float) -> float:
    """dQ/dv_f at v_f = 0: the linearised law's gain."""
    return sqrt(3.0) * kings_constant / 2.0


def uses_true_delay(variant: str) -> bool:
    """True for the variants that need the history of v_f (delay differential equations)."""
    return variant in ("linear_delay", "kings_law")


def expanded_coefficients(kings_constant: float, tau: float) -> tuple[float, float]:
    """(c_v, c_vdot) of the expanded law Q = c_v v_f + c_vdot dv_f/dt (paper eq. 11)."""
    slope = _slope(kings_constant)
    return slope, -tau * slope
