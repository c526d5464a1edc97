"""Parameters of the Rijke duct (spec §6) and their validation.

All model quantities are nondimensional (spec §1) except the physical constants of
:class:`PhysicalConstants`, which are SI values used only to compute King's constant
and the default hot-wire lag.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .memo import remembered
from .sensors import sensor_matrices
from .shapes import actuator_matrix

HEAT_RELEASE_VARIANTS = ("expanded", "linear_delay", "kings_law")
"""Heat-release models of spec §2: the paper's delay-expanded linear law, the
linearised law with a true delay, and King's law with a true delay."""

# Spec §4 and §6: the values the paper uses or the spec fixes.
SPEC_SENSOR_POSITIONS = (0.15, 0.35, 0.55, 0.85)
SPEC_ACTUATOR_POSITIONS = {2: (0.25, 0.75), 3: (0.2, 0.5, 0.8)}
SPEC_INITIAL_ETA = (1.0, 0.8, 0.6)
DEFAULT_ACTUATOR_AREA = 0.01


@dataclass(frozen=True)
class PhysicalConstants:
    """Dimensional constants of Table 2 (SI units).

    Attributes:
        rho0: mean density [kg/m^3]
        c_v: specific heat at constant volume [J/(kg K)]
        L0: duct length [m]
        c0: speed of sound [m/s]
        T0: mean temperature [K]
        d_w: hot-wire diameter [m]
        p0: mean pressure [Pa]
        thermal_conductivity: lambda, thermal conductivity of the gas [W/(m K)]
        gamma: ratio of specific heats [-]
        L_w: hot-wire length [m]
        u0: mean flow velocity [m/s]
        T_w: hot-wire temperature [K]
        duct_area: duct cross-section S [m^2] (the paper's table prints "m")
    """

    rho0: float = 1.025
    c_v: float = 719.0
    L0: float = 1.0
    c0: float = 344.0
    T0: float = 295.0
    d_w: float = 0.5e-3
    p0: float = 8.69e4
    thermal_conductivity: float = 0.0328
    gamma: float = 1.4
    L_w: float = 2.5
    u0: float = 0.3
    T_w: float = 1680.0
    duct_area: float = 1.56e-3

    def validate(self) -> None:
        """Raise ValueError naming the first constant that is not finite and > 0
        (gamma must be > 1, T_w > T0)."""
        for name, value in self.__dict__.items():
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        if self.gamma <= 1:
            raise ValueError(f"gamma must be > 1, got {self.gamma!r}")
        if self.T_w <= self.T0:
            raise ValueError(f"T_w must be > T0 = {self.T0}, got {self.T_w!r}")


CONSTANT_DESCRIPTIONS = {
    "rho0": "Mean density rho0 [kg/m3]",
    "c_v": "Specific heat at constant volume c_v [J/(kg K)]",
    "L0": "Duct length L0 [m]",
    "c0": "Speed of sound c0 [m/s]",
    "T0": "Mean temperature T0 [K]",
    "d_w": "Hot-wire diameter d_w [m]",
    "p0": "Mean pressure p0 [Pa]",
    "thermal_conductivity": "Thermal conductivity of the gas lambda [W/(m K)]",
    "gamma": "Ratio of specific heats gamma [-]",
    "L_w": "Hot-wire length L_w [m]",
    "u0": "Mean flow velocity u0 [m/s]",
    "T_w": "Hot-wire temperature T_w [K]",
    "duct_area": "Duct cross-section S [m2]",
}
"""Description (with unit) of every field of PhysicalConstants, for FMI variables."""

CONSTANT_UNITS = {
    "rho0": "kg/m3", "c_v": "J/(kg.K)", "L0": "m", "c0": "m/s", "T0": "K", "d_w": "m", "p0": "Pa",
    "thermal_conductivity": "W/(m.K)", "gamma": "1", "L_w": "m", "u0": "m/s", "T_w": "K", "duct_area": "m2",
}
"""SI unit of every field of PhysicalConstants (Table 2), for FMI's unit attributes."""


def kings_constant(c: PhysicalConstants) -> float:
    """King's constant K of spec §2 (nondimensional); 5.2995 with Table 2."""
    return (
        2 * c.L_w * (c.T_w - c.T0)
        / (math.sqrt(3) * c.u0 * c.duct_area * c.gamma * c.p0)
        * math.sqrt(math.pi * c.thermal_conductivity * c.c_v * c.rho0 * c.d_w * c.u0 / 2)
    )


def default_time_delay(c: PhysicalConstants) -> float:
    """Hot-wire lag tau = 0.2 d_w/u0 (dimensional) in units of L0/c0; 0.11467 with Table 2."""
    return 0.2 * c.d_w / c.u0 * c.c0 / c.L0


def damping_coefficients(n_modes: int) -> np.ndarray:
    """zeta_j = 0.04 j^2 + 0.004 sqrt(j), j = 1..n_modes (spec §6), shape (n_modes,)."""
    j = np.arange(1, n_modes + 1, dtype=float)
    return 0.04 * j**2 + 0.004 * np.sqrt(j)


def default_actuator_positions(n_actuators: int) -> tuple[float, ...]:
    """The spec's positions for 2 and 3 actuators, else the midpoints (k - 1/2)/K,
    where sin(j pi x) forms a well-conditioned (DST-II) matrix."""
    if n_actuators in SPEC_ACTUATOR_POSITIONS:
        return SPEC_ACTUATOR_POSITIONS[n_actuators]
    return tuple((k + 0.5) / n_actuators for k in range(n_actuators))


def default_sensor_positions(n_sensors: int, n_modes: int) -> tuple[float, ...]:
    """The spec's four positions when S = 4 and N <= 3, else x_i = (2i - 1)/(2S + 1),
    i = 1..S, where both cos(j pi x) and sin(j pi x), j = 1..N <= S, stay well
    conditioned (condition number below 7 for every N <= 20, S <= N + 4; the plain
    midpoints (i - 1/2)/S put every sensor on a velocity node of mode S)."""
    if n_sensors == len(SPEC_SENSOR_POSITIONS) and n_modes <= 3:
        return SPEC_SENSOR_POSITIONS
    return tuple((2 * i + 1) / (2 * n_sensors + 1) for i in range(n_sensors))


def default_initial_eta(n_modes: int) -> np.ndarray:
    """eta(0) = (1, 0.8, 0.6, 0, ...) (spec §6), shape (n_modes,)."""
    eta = np.zeros(n_modes)
    m = min(n_modes, len(SPEC_INITIAL_ETA))
    eta[:m] = SPEC_INITIAL_ETA[:m]
    return eta


@dataclass(frozen=True)
class DuctParameters:
    """Everything that defines the modal duct model (nondimensional unless noted).

    Attributes:
        n_modes: number of Galerkin modes N >= 1
        x_f: heater position x_f in (0, 1)
        tau: heat-release time delay (>= 0), in units of L0/c0
        zeta: damping coefficients zeta_j, shape (N,), each >= 0
        x_actuator: actuator positions in (0, 1), shape (K,)
        alpha_actuator: area ratios alpha_k, shape (K,)
        x_sensor: sensor positions in (0, 1), shape (S,), S >= N
        heat_release: one of HEAT_RELEASE_VARIANTS
        constants: the dimensional constants (King's constant is derived from them)
    """

    n_modes: int = 2
    x_f: float = 0.7
    tau: float = field(default_factory=lambda: default_time_delay(PhysicalConstants()))
    zeta: tuple[float, ...] = ()
    x_actuator: tuple[float, ...] = ()
    alpha_actuator: tuple[float, ...] = ()
    x_sensor: tuple[float, ...] = ()
    heat_release: str = "kings_law"
    constants: PhysicalConstants = field(default_factory=PhysicalConstants)

    @property
    def n_actuators(self) -> int:
        return len(self.x_actuator)

    @property
    def n_sensors(self) -> int:
        return len(self.x_sensor)

    @property
    def kings_constant(self) -> float:
        return kings_constant(self.constants)

    def with_(self, **changes) -> DuctParameters:
        """A copy with some fields changed (a thin alias of dataclasses.replace)."""
        return replace(self, **changes)


def duct_parameters(
    n_modes: int = 2,
    n_actuators: int | None = None,
    n_sensors: int = 4,
    **overrides,
) -> DuctParameters:
    """DuctParameters with the spec's defaults for the given sizes.

    K defaults to N. Any DuctParameters field can be overridden by keyword; array fields
    accept any sequence. The result is validated (see :func:`validate`).
    """
    if not isinstance(n_modes, (int, np.integer)) or n_modes < 1:
        raise ValueError(f"n_modes must be an integer >= 1, got {n_modes!r}")
    k = n_modes if n_actuators is None else n_actuators
    if not isinstance(k, (int, np.integer)) or k < 1:
        raise ValueError(f"n_actuators must be an integer >= 1, got {k!r}")
    if not isinstance(n_sensors, (int, np.integer)) or n_sensors < 1:
        raise ValueError(f"n_sensors must be an integer >= 1, got {n_sensors!r}")
    values: dict[str, Any] = dict(
        n_modes=int(n_modes),
        zeta=tuple(damping_coefficients(n_modes)),
        x_actuator=default_actuator_positions(k),
        alpha_actuator=(DEFAULT_ACTUATOR_AREA,) * k,
        x_sensor=default_sensor_positions(n_sensors, n_modes),
    )
    values.update(overrides)
    for name in ("zeta", "x_actuator", "alpha_actuator", "x_sensor"):
        values[name] = tuple(float(v) for v in np.atleast_1d(values[name]))
    for name in ("x_f", "tau"):
        if name in values:
            values[name] = float(values[name])
    params = DuctParameters(**values)
    validate(params)
    return params


DUCT_VALUE_NAMES = (
    "x_f", "tau", "zeta", "x_actuator", "alpha_actuator", "x_sensor", "heat_release", *CONSTANT_DESCRIPTIONS,
)
"""The names (as the FMUs name their parameters) that :func:`duct_parameters_from_values` takes."""


def duct_parameters_from_values(
    n_modes: int, n_actuators: int, n_sensors: int, values: Mapping[str, Any]
) -> DuctParameters:
    """DuctParameters from values named as the FMU parameters are (``x_f``, ``zeta``,
    ``rho0``, ...; arrays as sequences). Missing names keep the spec defaults; an
    unknown name raises ValueError. The result is validated."""
    unknown = sorted(set(values) - set(DUCT_VALUE_NAMES))
    if unknown:
        raise ValueError(f"unknown duct parameter(s) {', '.join(unknown)}; known: {', '.join(DUCT_VALUE_NAMES)}")
    constants = replace(PhysicalConstants(), **{k: float(v) for k, v in values.items() if k in CONSTANT_DESCRIPTIONS})
    others = {k: v for k, v in values.items() if k not in CONSTANT_DESCRIPTIONS}
    if "heat_release" in others:
        others["heat_release"] = str(others["heat_release"])
    return duct_parameters(n_modes, n_actuators, n_sensors, constants=constants, **others)


def _check_open_unit_interval(name: str, values) -> None:
    for i, x in enumerate(np.atleast_1d(values).astype(float).tolist(), start=1):
        if not (math.isfinite(x) and 0.0 < x < 1.0):
            label = name if np.ndim(values) == 0 else f"{name}[{i}]"
            raise ValueError(f"{label} must lie in the open interval (0, 1), got {x!r}")


@remembered(maxsize=64)  # found valid once, not checked again: the rank checks are SVDs
def validate(p: DuctParameters) -> None:
    """Raise ValueError naming the first parameter outside its allowed range.

    Checks N >= 1; x_f and every position in (0, 1); tau >= 0; zeta >= 0 with N
    entries; actuator areas > 0; S >= N; a heat-release variant from
    HEAT_RELEASE_VARIANTS; an actuator matrix sin(j pi x_ak) of full rank min(N, K);
    sensor matrices of full column rank N (so the modes can be reconstructed).
    """
    if p.n_modes < 1:
        raise ValueError(f"n_modes must be >= 1, got {p.n_modes!r}")
    p.constants.validate()
    if p.heat_release not in HEAT_RELEASE_VARIANTS:
        raise ValueError(
            f"heat_release must be one of {', '.join(HEAT_RELEASE_VARIANTS)}; got {p.heat_release!r}"
        )
    _check_open_unit_interval("x_f", p.x_f)
    if not (math.isfinite(p.tau) and p.tau >= 0):
        raise ValueError(f"tau must be finite and >= 0, got {p.tau!r}")
    if len(p.zeta) != p.n_modes:
        raise ValueError(f"zeta must have N = {p.n_modes} entries, got {len(p.zeta)}")
    for j, z in enumerate(p.zeta, start=1):
        if not (math.isfinite(z) and z >= 0):
            raise ValueError(f"zeta[{j}] must be finite and >= 0, got {z!r}")
    if p.n_actuators < 1:
        raise ValueError("x_actuator must give at least one actuator position")
    _check_open_unit_interval("x_actuator", p.x_actuator)
    if len(p.alpha_actuator) != p.n_actuators:
        raise ValueError(
            f"alpha_actuator must have K = {p.n_actuators} entries, got {len(p.alpha_actuator)}"
        )
    for k, a in enumerate(p.alpha_actuator, start=1):
        if not (math.isfinite(a) and a > 0):
            raise ValueError(f"alpha_actuator[{k}] must be finite and > 0, got {a!r}")
    if p.n_sensors < p.n_modes:
        raise ValueError(
            f"x_sensor must give S >= N = {p.n_modes} sensors to reconstruct the modes, got S = {p.n_sensors}"
        )
    _check_open_unit_interval("x_sensor", p.x_sensor)

    phi_a = actuator_matrix(p.x_actuator, p.n_modes)
    rank_needed = min(p.n_modes, p.n_actuators)
    if np.linalg.matrix_rank(phi_a, tol=1e-8) < rank_needed:
        raise ValueError(
            f"x_actuator = {p.x_actuator} makes the actuator matrix sin(j pi x_ak) rank-deficient "
            f"(rank < min(N, K) = {rank_needed}); move actuators off the modes' nodes"
        )
    velocity, pressure = sensor_matrices(p.x_sensor, p.n_modes)
    for label, matrix in (("velocity", velocity), ("pressure", pressure)):
        if np.linalg.matrix_rank(matrix, tol=1e-8) < p.n_modes:
            raise ValueError(
                f"x_sensor = {p.x_sensor} gives a rank-deficient {label} sensor matrix "
                f"(rank < N = {p.n_modes}); the modes cannot be reconstructed"
            )
