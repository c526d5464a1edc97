"""FMI floor: a pythonfmu FMU with the controller's ports (N = 2, K = 2, S = 4) and no law."""
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class FloorController(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = [0.0] * 12
        self.y = [0.0] * 7  # actuator[1..2], k1, k2, d_hat[1..2], cost
        self.flag, self.count = True, 0
        names_in = ([f"pressure[{i}]" for i in range(1, 5)] + [f"velocity[{i}]" for i in range(1, 5)]
                    + ["eta[1]", "eta[2]", "eta_dot[1]", "eta_dot[2]"])
        names_out = ["actuator[1]", "actuator[2]", "k1", "k2", "d_hat[1]", "d_hat[2]", "cost"]
        for i, name in enumerate(names_in):
            self.register_variable(Real(name, causality=Fmi2Causality.input,
                                        getter=lambda i=i: self.u[i], setter=lambda v, i=i: self.u.__setitem__(i, v)))
        for i, name in enumerate(names_out):
            self.register_variable(Real(name, causality=Fmi2Causality.output, getter=lambda i=i: self.y[i]))
        self.register_variable(Boolean("stability_condition_met", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete, getter=lambda: self.flag))
        self.register_variable(Integer("held_commands", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete, getter=lambda: self.count))

    def do_step(self, current_time, step_size):
        return True
