"""FMI floor: a pythonfmu FMU with the plant's ports (N = 2, K = 2, S = 4) and no physics."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class FloorPlant(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = [0.0] * 4  # actuator[1..2], disturbance[1..2]
        self.y = [0.0] * 13  # pressure[1..4], velocity[1..4], eta[1..2], eta_dot[1..2], acoustic_energy
        names_in = ["actuator[1]", "actuator[2]", "disturbance[1]", "disturbance[2]"]
        names_out = ([f"pressure[{i}]" for i in range(1, 5)] + [f"velocity[{i}]" for i in range(1, 5)]
                     + ["eta[1]", "eta[2]", "eta_dot[1]", "eta_dot[2]", "acoustic_energy"])
        for i, name in enumerate(names_in):
            self.register_variable(Real(name, causality=Fmi2Causality.input,
                                        getter=lambda i=i: self.u[i], setter=lambda v, i=i: self.u.__setitem__(i, v)))
        for i, name in enumerate(names_out):
            self.register_variable(Real(name, causality=Fmi2Causality.output, getter=lambda i=i: self.y[i]))

    def do_step(self, current_time, step_size):
        return True
