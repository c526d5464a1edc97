"""LearningController: the controller of :mod:`controller` as an FMI co-simulation
slave (FMI 2.0 with pythonfmu, FMI 3.0 with pythonfmu3: the builder combines this class
with one version's glue, fmi_adapter/fmi2.py or fmi3.py).

A thin adapter. At each doStep(t_n, h) it reads the sensor inputs set at t_n, takes
sample n (learning update for n >= 1, then the command u_n) and outputs u_n, held over
[t_n, t_n + h): a zero-order hold whose sample period is the communication step. At
exitInitializationMode it outputs the command for the initial inputs without learning.
The actuator outputs depend directly on the sensor inputs (declared in ModelStructure).

N, K and S are fixed at build time (``resources/rijke_build.json``); the nominal model's
physical parameters and positions carry the plant's names, so one value can feed both.
"""

import math

import numpy as np

from ..fmi_adapter.build_config import build_sizes
from ..fmi_adapter.names import element_name
from ..fmi_adapter.slave import SlaveError
from ..plant.fmu import DuctParameterSlave, register_duct_parameters
from ..plant.parameters import duct_parameters
from .estimation import ModalEstimator, modal_estimator
from .learning import (
    CONTROLLER_OUTPUTS,
    CONTROLLER_VALUE_NAMES,
    START_DEFAULTS,
    LearningSettings,
    learning_controller_from_values,
)
from .learning import LearningController as SampledController

FEEDBACK_MODES = ("sensors", "modal")
BAD_INPUT_POLICIES = ("error", "hold")


class LearningController(DuctParameterSlave):
    """Learning-enabled robust controller (Reyhanoglu & Jafari 2025): feedback
    linearisation with gains k1, k2 and disturbance estimate d_hat learnt online."""

    author = "rijke-cosim"
    description = (
        "Learning-enabled robust controller for thermoacoustic oscillations: feedback "
        "linearisation on a nominal modal model; k1, k2 and d_hat learn by gradient descent"
    )

    experiment = (0.0, 50.0, 0.01)  # DefaultExperiment (start, stop, step): case1's

    def declare(self) -> None:
        n, k, s = self.n_modes, self.n_actuators, self.n_sensors = build_sizes(self.resources)
        defaults = duct_parameters(n, k, s, heat_release="expanded")
        self.controller: SampledController = None  # type: ignore[assignment]  # made by initialize()
        self.estimator: ModalEstimator = None  # type: ignore[assignment]  # likewise
        self.held_commands = 0

        # nominal model: the plant's parameters, same names
        register_duct_parameters(self, defaults, note="Nominal model: ")
        self.mass_scale = START_DEFAULTS["mass_scale"]
        self.add_scalar("mass_scale", "real", "parameter",
                        "Model uncertainty s: the nominal model uses M_hat = s M (> 0; paper Case 3: 0.75, 1.25) [-]")

        self._declare_learning(n)
        pressure, velocity, eta, eta_dot = self._declare_inputs(n, s)
        actuator = self._declare_outputs(n, k)
        self.declare_dependencies(actuator, pressure + velocity + eta + eta_dot)

    def _declare_learning(self, n: int) -> None:
        settings = LearningSettings()
        for name, text in (
            ("k1d", "Target gain k1d of the error dynamics c = z2' + k2d z2 + k1d z1"),
            ("k2d", "Target gain k2d of the error dynamics c = z2' + k2d z2 + k1d z1"),
            ("alpha1", "Learning rate of k1 (>= 0)"),
            ("alpha2", "Learning rate of k2 (>= 0)"),
            ("alpha_d", "Learning rate of d_hat (>= 0)"),
            ("u_max", "Actuator saturation |u_k| <= u_max (> 0), or 0 for none"),
        ):
            setattr(self, name, float(getattr(settings, name)))
            self.add_scalar(name, "real", "parameter", f"{text} [-]")
        self.k1_start, self.k2_start = START_DEFAULTS["k1_start"], START_DEFAULTS["k2_start"]
        self.add_scalar("k1_start", "real", "parameter", "Initial gain k1(0) [-]")
        self.add_scalar("k2_start", "real", "parameter", "Initial gain k2(0) [-]")
        self.d_hat_start = np.zeros(n)
        self.add_array("d_hat_start", n, "parameter", lambda j: f"Initial disturbance estimate d_hat_{j}(0) [-]")
        self.feedback = "sensors"
        self.add_scalar("feedback", "string", "parameter",
                        "Feedback: 'sensors' (reconstruct eta, eta_dot from pressure and velocity by least "
                        "squares) or 'modal' (use the eta, eta_dot inputs directly)")
        self.on_bad_input = "error"
        self.add_scalar("on_bad_input", "string", "parameter",
                        "Non-finite feedback: 'error' (refuse the step with fmi2Error) or 'hold' "
                        "(keep the last command, skip learning, count it in held_commands)")

    def _declare_inputs(self, n: int, s: int) -> tuple[list[str], list[str], list[str], list[str]]:
        self.pressure = np.zeros(s)
        pressure = self.add_array("pressure", s, "input", lambda i: f"Acoustic pressure at sensor {i} [-]")
        self.velocity = np.zeros(s)
        velocity = self.add_array("velocity", s, "input", lambda i: f"Acoustic velocity at sensor {i} [-]")
        self.eta = np.zeros(n)
        eta = self.add_array("eta", n, "input", lambda j: f"Modal amplitude eta_{j} (used when feedback = 'modal') [-]")
        self.eta_dot = np.zeros(n)
        eta_dot = self.add_array("eta_dot", n, "input",
                                 lambda j: f"Modal rate d eta_{j}/dt (used when feedback = 'modal') [-]")
        return pressure, velocity, eta, eta_dot

    def _declare_outputs(self, n: int, k: int) -> list[str]:
        """The outputs in the order of CONTROLLER_OUTPUTS (the monolithic reference's
        columns); returns the actuator's element names."""
        declared = {
            "actuator": lambda: self.add_array("actuator", k, "output",
                                               lambda i: f"Command u_{i} to actuator {i}, held over the step [-]"),
            "k1": lambda: self.add_scalar("k1", "real", "output", "Learnt gain k1 [-]"),
            "k2": lambda: self.add_scalar("k2", "real", "output", "Learnt gain k2 [-]"),
            "d_hat": lambda: self.add_array("d_hat", n, "output", lambda j: f"Disturbance estimate d_hat_{j} [-]"),
            "cost": lambda: self.add_scalar("cost", "real", "output",
                                            "Cost C = c^T c / 2 at the last learning update [-]"),
            "stability_condition_met": lambda: self.add_scalar(
                "stability_condition_met", "boolean", "output",
                "Paper eq. (30) holds for the initial gains (necessary, not sufficient)"),
            "held_commands": lambda: self.add_scalar(
                "held_commands", "integer", "output",
                "Steps whose feedback was non-finite and whose command was held (on_bad_input = 'hold')"),
        }
        self.actuator, self.d_hat = np.zeros(k), np.zeros(n)
        self.k1, self.k2, self.cost, self.stability_condition_met = 1.0, 1.0, 0.0, False
        names = {name: declared[name]() for name in CONTROLLER_OUTPUTS}
        return list(names["actuator"] or ())

    def initialize(self) -> None:
        for name, allowed in (("feedback", FEEDBACK_MODES), ("on_bad_input", BAD_INPUT_POLICIES)):
            if getattr(self, name) not in allowed:
                raise SlaveError(f"{name} must be one of {', '.join(allowed)}; got {getattr(self, name)!r}")
        values = {name: getattr(self, name) for name in CONTROLLER_VALUE_NAMES}
        self.estimator = modal_estimator(self.x_sensor, self.n_modes)
        self._sensor_inputs, self._modal_inputs = (
            self.port_view("pressure", "velocity"),
            self.port_view("eta", "eta_dot"),
        )
        # what a sample takes, straight from the inputs: the readings (p, v), through the
        # estimator's map folded into the sample's product, or (eta, eta_dot) as they are
        sensors = self.feedback == "sensors"
        self._feedback_inputs = self._sensor_inputs if sensors else self._modal_inputs
        self.controller = learning_controller_from_values(self.n_modes, self.n_actuators, self.n_sensors, values,
                                                          self.estimator.readings_map if sensors else None)
        self.stability_condition_met = self.controller.stability_condition_met
        if not self.in_initialization_mode:  # not for every preview a master asks for
            if self.stability_condition_met:
                self.log("stability condition (30) holds for the initial gains")
            else:
                self.warn("stability condition (30) does NOT hold for the initial gains; the run continues")
        self.held_commands = 0
        z, n = self._modal_state(), self.n_modes
        self.actuator = self.controller.preview(z[:n], z[n:]) if np.isfinite(z).all() else np.zeros(self.n_actuators)
        self._update_outputs()

    def _modal_state(self) -> np.ndarray:
        """(eta, eta_dot) as the controller sees them, shape (2N,): its feedback map (the
        estimator's, or the identity) over the inputs in use."""
        return self.controller.feedback_map.dot(self._feedback_inputs)

    def _used_inputs(self) -> tuple[tuple[str, np.ndarray], tuple[str, np.ndarray]]:
        if self.feedback == "modal":
            return ("eta", self.eta), ("eta_dot", self.eta_dot)
        return ("pressure", self.pressure), ("velocity", self.velocity)

    def check_inputs(self, current_time: float) -> None:
        """Only the feedback in use must be finite; with on_bad_input = 'hold' a bad
        reading holds the command instead (see advance)."""
        if self.on_bad_input == "hold":
            return
        (_, first), (_, second) = used = self._used_inputs()
        if math.isfinite(sum(first.tolist()) + sum(second.tolist())):  # Python floats: cheaper on a few values
            return
        for name, values in used:
            bad = np.nonzero(~np.isfinite(values))[0]
            if bad.size:
                raise SlaveError(
                    f"input {element_name(name, int(bad[0]) + 1)} = {values[bad[0]]!r} at t = {current_time:g} "
                    "is not finite; step refused"
                )

    def advance(self, current_time: float, step_size: float) -> None:
        # with on_bad_input = "error", check_inputs has already refused non-finite feedback
        if self.on_bad_input == "error" or np.isfinite(self._modal_state()).all():
            self.actuator = self.controller.sample_feedback(current_time, self._feedback_inputs)  # a new array
        else:  # on_bad_input == "hold"; check_inputs refused the step otherwise
            self.held_commands += 1
            self.warn(f"non-finite feedback at t = {current_time:g}: command held "
                      f"({self.held_commands} held so far)")
        self._update_outputs()

    def _update_outputs(self) -> None:
        learning = self.controller.learning
        # the learning state is replaced at each update, never changed in place: no copies
        self.k1, self.k2, self.d_hat = learning.k1, learning.k2, learning.d_hat
        self.cost = self.controller.last_cost

    def checkpoint(self):
        return self.controller.checkpoint(), self.actuator, self.held_commands

    def rollback(self, mark) -> None:
        controller_mark, self.actuator, self.held_commands = mark
        self.controller.rollback(controller_mark)
        self._update_outputs()

    def internal_state(self) -> dict:
        if self.controller is None:
            return {}
        return {**self.controller.get_state(), "actuator": self.actuator.copy(),
                "held_commands": np.array(self.held_commands)}

    def restore_internal_state(self, state: dict) -> None:
        self.controller.set_state(state)
        self.actuator = np.array(state["actuator"], dtype=float)
        self.held_commands = int(state["held_commands"])
        self._update_outputs()

