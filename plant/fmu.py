"""RijkePlant: the duct of :mod:`plant` as an FMI co-simulation slave (FMI 2.0 with
pythonfmu, FMI 3.0 with pythonfmu3: the builder combines this class with one version's
glue, fmi_adapter/fmi2.py or fmi3.py).

A thin adapter: it maps FMI variables to :class:`plant.dynamics.DuctSimulation` and
back; the physics lives in the plant package. N, K and S are fixed when the FMU is built
(``rijke-cosim build --modes N --actuators K --sensors S``) and read from
``resources/rijke_build.json``.

Imports are absolute (``from plant...``): the builder ships these packages under a name
unique to their source, so FMUs built from different sources never collide.
"""
import numpy as np

from ..fmi_adapter.build_config import build_sizes
from ..fmi_adapter.slave import GuardedSlave
from .dynamics import (
    DEFAULT_MAX_STEP,
    PLANT_OUTPUTS,
    SIMULATION_VALUE_NAMES,
    DuctSimulation,
    duct_simulation_from_values,
)
from .parameters import CONSTANT_DESCRIPTIONS, CONSTANT_UNITS, DuctParameters, default_initial_eta, duct_parameters


class DuctParameterSlave(GuardedSlave):
    """A slave that holds the duct's parameters as attributes (register_duct_parameters):
    the plant, and the controller for its nominal model."""

    x_f: float
    tau: float
    zeta: np.ndarray
    x_actuator: np.ndarray
    alpha_actuator: np.ndarray
    x_sensor: np.ndarray


def register_duct_parameters(slave: DuctParameterSlave, defaults: DuctParameters, note: str = "") -> None:
    """Register the duct's parameters (Table 2 constants, x_f, tau, zeta[j], x_actuator[k],
    alpha_actuator[k], x_sensor[i]) on a slave, with the library's names and defaults.
    ``note`` prefixes each description (the controller's "Nominal model: ")."""
    n, k, s = defaults.n_modes, defaults.n_actuators, defaults.n_sensors
    for name, text in CONSTANT_DESCRIPTIONS.items():
        setattr(slave, name, float(getattr(defaults.constants, name)))
        slave.add_scalar(name, "real", "parameter", note + text, unit=CONSTANT_UNITS[name])
    slave.x_f = defaults.x_f
    slave.tau = defaults.tau
    slave.add_scalar("x_f", "real", "parameter", f"{note}Heater position x_f in (0, 1) [-]")
    slave.add_scalar("tau", "real", "parameter", f"{note}Heat-release time delay tau >= 0, in units of L0/c0 [-]")
    slave.zeta = np.array(defaults.zeta)
    slave.add_array("zeta", n, "parameter", lambda j: f"{note}Damping coefficient of mode {j} (>= 0) [-]")
    slave.x_actuator = np.array(defaults.x_actuator)
    slave.add_array("x_actuator", k, "parameter", lambda i: f"Position of actuator {i} in (0, 1) [-]")
    slave.alpha_actuator = np.array(defaults.alpha_actuator)
    slave.add_array("alpha_actuator", k, "parameter", lambda i: f"Area ratio alpha of actuator {i} (> 0) [-]")
    slave.x_sensor = np.array(defaults.x_sensor)
    slave.add_array("x_sensor", s, "parameter", lambda i: f"Position of sensor {i} in (0, 1) [-]")


class RijkePlant(DuctParameterSlave):
    """Rijke duct: N acoustic modes, a hot wire with King's-law heat release and delay,
    K monopole actuators and S pressure/velocity sensors (nondimensional)."""

    author = "rijke-cosim"
    description = (
        "Rijke-tube thermoacoustic plant: modal Galerkin duct with hot-wire heat release "
        "(expanded, linear_delay or kings_law), monopole actuators and sensor arrays"
    )

    variable_length_state = frozenset({"pending", "history_t", "history_v", "history_dv", "history_crossings"})
    experiment = (0.0, 50.0, 0.01)  # DefaultExperiment (start, stop, step): case1's

    def declare(self) -> None:
        n, k, s = self.n_modes, self.n_actuators, self.n_sensors = build_sizes(self.resources)
        defaults = duct_parameters(n, k, s)
        self.simulation: DuctSimulation = None  # type: ignore[assignment]  # made by initialize()

        register_duct_parameters(self, defaults)
        self.heat_release = "kings_law"
        self.add_scalar("heat_release", "string", "parameter",
                        "Heat-release model: expanded (paper eq. 11), linear_delay or kings_law")
        self.eta_start = default_initial_eta(n)
        self.add_array("eta_start", n, "parameter", lambda j: f"Initial modal amplitude eta_{j}(0) [-]")
        self.eta_dot_start = np.zeros(n)
        self.add_array("eta_dot_start", n, "parameter", lambda j: f"Initial modal rate d eta_{j}/dt (0) [-]")
        self.noise_std = 0.0
        self.add_scalar("noise_std", "real", "parameter",
                        "Standard deviation of Gaussian noise added to every sensor reading (>= 0; 0 = off) [-]")
        self.noise_seed = 0
        self.add_scalar("noise_seed", "integer", "parameter", "Seed of the sensor noise")
        self.max_internal_step = DEFAULT_MAX_STEP
        self.add_scalar("max_internal_step", "real", "parameter",
                        "Longest internal integration step (> 0); each communication step is split into equal "
                        "sub-steps (the expanded variant is exact and takes one) [-]")
        self.kings_constant = defaults.kings_constant
        self.add_scalar("kings_constant", "real", "calculatedParameter",
                        "King's constant K, computed from the physical parameters [-]")

        self.actuator = np.zeros(k)
        self.add_array("actuator", k, "input", lambda i: f"Command u_{i} of actuator {i} [-]")
        self.disturbance = np.zeros(n)
        self.add_array("disturbance", n, "input",
                       lambda j: f"External disturbance acceleration d_{j} added to the equation of mode {j} [-]")

        self._declare_outputs(n, s)
        # Every output is a function of the state only: no direct feedthrough from
        # actuator or disturbance inputs (the default of declare_dependencies).

    def _declare_outputs(self, n: int, s: int) -> None:
        """The outputs in the order of PLANT_OUTPUTS (the monolithic reference's columns)."""
        arrays = {
            "pressure": (s, lambda i: f"Acoustic pressure p at sensor {i} [-]"),
            "velocity": (s, lambda i: f"Acoustic velocity v at sensor {i} [-]"),
            "eta": (n, lambda j: f"Modal amplitude eta_{j} [-]"),
            "eta_dot": (n, lambda j: f"Modal rate d eta_{j}/dt [-]"),
        }
        for name in PLANT_OUTPUTS:
            if name in arrays:
                size, text = arrays[name]
                setattr(self, name, np.zeros(size))
                self.add_array(name, size, "output", text, in_place=True)
            else:
                setattr(self, name, 0.0)
                self.add_scalar(name, "real", "output", "Acoustic energy in the duct, integral of (p^2 + v^2)/2 "
                                "over x [-]")

    def initialize(self) -> None:
        values = {name: getattr(self, name) for name in SIMULATION_VALUE_NAMES}
        self.simulation = duct_simulation_from_values(
            self.n_modes, self.n_actuators, self.n_sensors, values, self.start_time
        )
        self.kings_constant = self.simulation.params.kings_constant
        self._array_outputs = self.port_view("pressure", "velocity", "eta", "eta_dot")
        self._update_outputs()

    def advance(self, current_time: float, step_size: float) -> None:
        # the FMU's binary has checked that current_time is where the last step ended and
        # that step_size is finite and > 0; the inputs are float arrays of sizes K and N
        self.simulation.advance(step_size, self.actuator, self.disturbance)
        self._update_outputs()

    def _update_outputs(self) -> None:
        # the array outputs are written where the FMU's binary serves them (in_place), in
        # one copy: the simulation's outputs are (p, v, eta, eta_dot) as they lie there
        sim = self.simulation
        sim.outputs_into(self._array_outputs)
        self.acoustic_energy = sim.acoustic_energy()

    def checkpoint(self):
        return self.simulation.checkpoint()

    def rollback(self, mark) -> None:
        self.simulation.rollback(mark)
        self._update_outputs()

    def internal_state(self) -> dict:
        return {} if self.simulation is None else self.simulation.get_state()

    def restore_internal_state(self, state: dict) -> None:
        self.simulation.set_state(state)
        self._update_outputs()
