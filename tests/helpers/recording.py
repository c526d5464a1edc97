"""A master's run recorded at every step, for the tests of the master and its call lists."""
from __future__ import annotations

import numpy as np

from rijke_cosim.orchestration.cosim.master import Master
from rijke_cosim.orchestration.cosim.observers import Recorder


def recorded_steps(master: Master, recorded: list[tuple[str, str, str]], h: float, n_steps: int) -> np.ndarray:
    """Initialise ``master``, step it ``n_steps`` times by ``h`` with a Recorder of
    ``recorded`` ((column, component, variable)) at the start and after every step, free
    it, and return the rows."""
    recorder = Recorder.of_components(master.components, recorded, capacity=n_steps + 1)
    master.initialize(0.0, n_steps * h, {})
    recorder.start(0.0)
    for n in range(n_steps):
        master.step(n * h, h)
        recorder.observe(n + 1, (n + 1) * h)
    master.free()
    return recorder.rows()
