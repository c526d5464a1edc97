"""Heat release of the hot wire (spec §2): three variants of King's law.

v_f is the acoustic velocity at the heater, v_f = psi_f^T eta. All values nondimensional.
"""
from __future__ import annotations

import math

SQRT_THIRD = math.sqrt(1.0 / 3.0)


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
    if variant == "kings_law":
        return kings_constant * (math.sqrt(abs(SQRT_THIRD**2 + v_f_delayed)) - SQRT_THIRD)
    slope = math.sqrt(3.0) * kings_constant / 2.0  # dQ/dv_f at v_f = 0
    if variant == "linear_delay":
        return slope * v_f_delayed
    if variant == "expanded":
        return slope * (v_f - tau * v_f_dot)
    raise ValueError(f"heat_release must be expanded, linear_delay or kings_law; got {variant!r}")


def uses_true_delay(variant: str) -> bool:
    """True for the variants that need the history of v_f (delay differential equations)."""
    return variant in ("linear_delay", "kings_law")


def expanded_coefficients(kings_constant: float, tau: float) -> tuple[float, float]:
    """(c_v, c_vdot) of the expanded law Q = c_v v_f + c_vdot dv_f/dt (paper eq. 11)."""
    slope = math.sqrt(3.0) * kings_constant / 2.0
    return slope, -tau * slope
