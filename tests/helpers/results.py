"""Run results made by hand, for the figure code (no FMU, no run)."""
import numpy as np

from rijke_cosim.orchestration.cosim.result import RunResult


def closed_loop(t: np.ndarray, eta: np.ndarray, events=(), n: int = 2) -> RunResult:
    """A closed-loop result over ``t`` with eta[1] = ``eta``, eta[2] = eta / 2, constant
    gains and zero estimates and commands."""
    columns = {"plant.eta[1]": eta, "plant.eta[2]": 0.5 * eta, "controller.k1": np.ones_like(t),
               "controller.k2": np.ones_like(t), **{f"controller.d_hat[{j}]": 0 * t for j in range(1, n + 1)},
               **{f"controller.actuator[{k}]": 0 * t for k in (1, 2)}}
    rows = np.zeros(len(t), dtype=[("time", float)] + [(c, float) for c in columns])
    rows["time"] = t
    for c, v in columns.items():
        rows[c] = v
    return RunResult("r", "s", rows, settings={"step": 0.1, "events": list(events)},
                     roles={"plant": "plant", "controller": "controller"})
