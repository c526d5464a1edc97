"""The controllers of :mod:`controller` as FMI co-simulation slaves (FMI 2.0 with
pythonfmu, FMI 3.0 with pythonfmu3: the builder combines a class with one version's
glue, fmi_adapter/fmi2.py or fmi3.py): LearningController (the paper's), and two
baselines with the same ports, FixedGainController (the learning law with its learning
rates fixed at 0) and LqrController (state feedback by LQR on the same nominal model).

Thin adapters over one base, :class:`SampledControllerSlave`. At each doStep(t_n, h) a
controller reads the sensor inputs set at t_n, takes sample n and outputs u_n, held over
[t_n, t_n + h): a zero-order hold whose sample period is the communication step. At
exitInitializationMode it outputs the command for the initial inputs (no learning).
The actuator outputs depend directly on the sensor inputs (declared in ModelStructure).

N, K and S are fixed at build time (``resources/rijke_build.json``); the nominal model's
physical parameters and positions carry the plant's names, so one value can feed both.
"""

import math
from typing import Any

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
    LEARNING_RATES,
    START_DEFAULTS,
    LearningSettings,
    learning_controller_from_values,
)
from .lqr import LQR_VALUE_NAMES, default_weights, lqr_controller_from_values

FEEDBACK_MODES = ("sensors", "modal")
BAD_INPUT_POLICIES = ("error", "hold")


class SampledControllerSlave(DuctParameterSlave):
    """What the controllers share: the nominal model's parameters (the plant's names) and
    mass factor s, the sensor and modal inputs, the actuator output, the feedback in use
    and the policy for non-finite feedback. A subclass declares its law's parameters
    (:meth:`declare_law`) and outputs (:meth:`declare_outputs`) and makes its sampled
    controller (:meth:`make_controller`: preview, sample_feedback, feedback_map,
    checkpoint/rollback, get_state/set_state)."""

    author = "rijke-cosim"
    experiment = (0.0, 50.0, 0.01)  # DefaultExperiment (start, stop, step): case1's
    value_names: tuple[str, ...] = ()
    """The parameters :meth:`make_controller` passes to the law's library function."""

    def declare(self) -> None:
        n, k, s = self.n_modes, self.n_actuators, self.n_sensors = build_sizes(self.resources)
        defaults = duct_parameters(n, k, s, heat_release="expanded")
        self.controller: Any = None  # made by initialize()
        self.estimator: ModalEstimator = None  # type: ignore[assignment]  # likewise
        self.held_commands = 0

        # nominal model: the plant's parameters, same names
        register_duct_parameters(self, defaults, note="Nominal model: ")
        self.mass_scale = START_DEFAULTS["mass_scale"]
        self.add_scalar("mass_scale", "real", "parameter",
                        "Model uncertainty s: the nominal model uses M_hat = s M (> 0; paper Case 3: 0.75, 1.25) [-]")
        self.declare_law(n, k)
        self._declare_feedback()
        pressure, velocity, eta, eta_dot = self._declare_inputs(n, s)
        self.actuator = np.zeros(k)
        actuator = self.declare_outputs(n, k)
        self.declare_dependencies(actuator, pressure + velocity + eta + eta_dot)

    def declare_law(self, n: int, k: int) -> None:
        """Declare the law's parameters (N modes, K actuators)."""
        raise NotImplementedError

    def declare_outputs(self, n: int, k: int) -> list[str]:
        """Declare the outputs; return the actuator's element names."""
        raise NotImplementedError

    def make_controller(self, values: dict[str, Any], feedback_map: np.ndarray | None) -> Any:
        """The sampled controller from the parameters (:attr:`value_names`) and the
        feedback map (None: modal feedback); ValueError names a bad value."""
        raise NotImplementedError

    def _declare_feedback(self) -> None:
        self.feedback = "sensors"
        self.add_scalar("feedback", "string", "parameter",
                        "Feedback: 'sensors' (reconstruct eta, eta_dot from pressure and velocity by least "
                        "squares) or 'modal' (use the eta, eta_dot inputs directly)")
        self.on_bad_input = "error"
        self.add_scalar("on_bad_input", "string", "parameter",
                        "Non-finite feedback: 'error' (refuse the step with fmi2Error) or 'hold' "
                        "(keep the last command, skip the sample, count it in held_commands)")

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

    def _declare_actuator(self, k: int) -> list[str]:
        return list(self.add_array("actuator", k, "output",
                                   lambda i: f"Command u_{i} to actuator {i}, held over the step [-]") or ())

    def _declare_held_commands(self) -> None:
        self.add_scalar("held_commands", "integer", "output",
                        "Steps whose feedback was non-finite and whose command was held (on_bad_input = 'hold')")

    def initialize(self) -> None:
        for name, allowed in (("feedback", FEEDBACK_MODES), ("on_bad_input", BAD_INPUT_POLICIES)):
            if getattr(self, name) not in allowed:
                raise SlaveError(f"{name} must be one of {', '.join(allowed)}; got {getattr(self, name)!r}")
        values = {name: getattr(self, name) for name in self.value_names}
        self.estimator = modal_estimator(self.x_sensor, self.n_modes)
        self._sensor_inputs, self._modal_inputs = (
            self.port_view("pressure", "velocity"),
            self.port_view("eta", "eta_dot"),
        )
        # what a sample takes, straight from the inputs: the readings (p, v), through the
        # estimator's map folded into the sample's product, or (eta, eta_dot) as they are
        sensors = self.feedback == "sensors"
        self._feedback_inputs = self._sensor_inputs if sensors else self._modal_inputs
        self.controller = self.make_controller(values, self.estimator.readings_map if sensors else None)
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
        """Copy the controller's outputs beyond the command to their variables."""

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


class LearningController(SampledControllerSlave):
    """Learning-enabled robust controller (Reyhanoglu & Jafari 2025): feedback
    linearisation with gains k1, k2 and disturbance estimate d_hat learnt online."""

    description = (
        "Learning-enabled robust controller for thermoacoustic oscillations: feedback "
        "linearisation on a nominal modal model; k1, k2 and d_hat learn by gradient descent"
    )
    value_names = CONTROLLER_VALUE_NAMES
    learns = True  # False: the learning rates are 0 and no parameters (FixedGainController)

    def declare_law(self, n: int, k: int) -> None:
        settings = LearningSettings() if self.learns else LearningSettings().fixed_gain()
        rates = LEARNING_RATES if self.learns else {}
        for name, text in (
            ("k1d", "Target gain k1d of the error dynamics c = z2' + k2d z2 + k1d z1"),
            ("k2d", "Target gain k2d of the error dynamics c = z2' + k2d z2 + k1d z1"),
            *((name, f"Learning rate of {target} (>= 0)") for name, target in rates.items()),
            ("u_max", "Actuator saturation |u_k| <= u_max (> 0), or 0 for none"),
        ):
            setattr(self, name, float(getattr(settings, name)))
            self.add_scalar(name, "real", "parameter", f"{text} [-]")
        for name in set(LEARNING_RATES) - set(rates):
            setattr(self, name, 0.0)
        what = "Initial gain" if self.learns else "Gain (fixed)"
        self.k1_start, self.k2_start = START_DEFAULTS["k1_start"], START_DEFAULTS["k2_start"]
        self.add_scalar("k1_start", "real", "parameter", f"{what} k1(0) [-]")
        self.add_scalar("k2_start", "real", "parameter", f"{what} k2(0) [-]")
        self.d_hat_start = np.zeros(n)
        what = "Initial disturbance estimate" if self.learns else "Disturbance estimate (fixed)"
        self.add_array("d_hat_start", n, "parameter", lambda j: f"{what} d_hat_{j}(0) [-]")

    def declare_outputs(self, n: int, k: int) -> list[str]:
        """The outputs in the order of CONTROLLER_OUTPUTS (the monolithic reference's
        columns); returns the actuator's element names."""
        declared = {
            "actuator": lambda: self._declare_actuator(k),
            "k1": lambda: self.add_scalar("k1", "real", "output", "Learnt gain k1 [-]"),
            "k2": lambda: self.add_scalar("k2", "real", "output", "Learnt gain k2 [-]"),
            "d_hat": lambda: self.add_array("d_hat", n, "output", lambda j: f"Disturbance estimate d_hat_{j} [-]"),
            "cost": lambda: self.add_scalar("cost", "real", "output",
                                            "Cost C = c^T c / 2 at the last learning update [-]"),
            "stability_condition_met": lambda: self.add_scalar(
                "stability_condition_met", "boolean", "output",
                "Paper eq. (30) holds for the initial gains (necessary, not sufficient)"),
            "held_commands": self._declare_held_commands,
        }
        self.d_hat = np.zeros(n)
        self.k1, self.k2, self.cost, self.stability_condition_met = 1.0, 1.0, 0.0, False
        names = {name: declared[name]() for name in CONTROLLER_OUTPUTS}
        return list(names["actuator"] or ())

    def make_controller(self, values: dict[str, Any], feedback_map: np.ndarray | None) -> Any:
        controller = learning_controller_from_values(self.n_modes, self.n_actuators, self.n_sensors, values,
                                                     feedback_map)
        self.stability_condition_met = controller.stability_condition_met
        if not self.in_initialization_mode:  # not for every preview a master asks for
            if self.stability_condition_met:
                self.log("stability condition (30) holds for the initial gains")
            else:
                self.warn("stability condition (30) does NOT hold for the initial gains; the run continues")
        return controller

    def _update_outputs(self) -> None:
        learning = self.controller.learning
        # the learning state is replaced at each update, never changed in place: no copies
        self.k1, self.k2, self.d_hat = learning.k1, learning.k2, learning.d_hat
        self.cost = self.controller.last_cost


class FixedGainController(LearningController):
    """The learning controller's feedback linearisation with its learning rates fixed at 0:
    u = g_hat^-1 (-f_hat(z) - k1 z1 - k2 z2 - d_hat) with constant k1, k2, d_hat."""

    description = (
        "Fixed-gain feedback-linearising controller for thermoacoustic oscillations: the learning "
        "controller's law on a nominal modal model with constant gains k1, k2 and d_hat (no learning)"
    )
    learns = False


class LqrController(SampledControllerSlave):
    """Linear-quadratic state feedback u = -K z on the nominal modal model, K from the
    continuous Riccati equation at initialisation (controller/lqr.py)."""

    description = (
        "LQR state-feedback controller for thermoacoustic oscillations: u = -K (eta, eta_dot) on a "
        "nominal modal model, K from the continuous algebraic Riccati equation with diagonal weights"
    )
    value_names = LQR_VALUE_NAMES

    def declare_law(self, n: int, k: int) -> None:
        weights = default_weights(n, k)
        self.q_eta = np.array(weights.q_eta)
        self.add_array("q_eta", n, "parameter", lambda j: f"LQR weight of eta_{j} in Q (> 0) [-]")
        self.q_eta_dot = np.array(weights.q_eta_dot)
        self.add_array("q_eta_dot", n, "parameter", lambda j: f"LQR weight of d eta_{j}/dt in Q (> 0) [-]")
        self.r_actuator = np.array(weights.r_actuator)
        self.add_array("r_actuator", k, "parameter", lambda i: f"LQR weight of u_{i} in R (> 0) [-]")
        self.u_max = 0.0
        self.add_scalar("u_max", "real", "parameter", "Actuator saturation |u_k| <= u_max (> 0), or 0 for none [-]")

    def declare_outputs(self, n: int, k: int) -> list[str]:
        actuator = self._declare_actuator(k)
        self._declare_held_commands()
        return actuator

    def make_controller(self, values: dict[str, Any], feedback_map: np.ndarray | None) -> Any:
        return lqr_controller_from_values(self.n_modes, self.n_actuators, self.n_sensors, values, feedback_map)
