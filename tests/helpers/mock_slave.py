"""A component in Python with the surface the co-simulation core uses (libcosim's
mock_slave in spirit): Real inputs and outputs, a step function of your choosing, and a
log of every call, so the core's algorithms, loop, observers and manipulators can be
tested in-process, without building or loading an FMU."""
from __future__ import annotations

import ctypes
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rijke_cosim.orchestration.cosim.errors import ComponentError


@dataclass(frozen=True)
class MockVariable:
    name: str
    type: str
    causality: str
    variability: str = "continuous"


class MockChannel:
    def __init__(self, names: list[str]):
        self.names = names
        self.values = (ctypes.c_double * len(names))()
        self.array = np.frombuffer(self.values, dtype=np.float64)
        self.takes_pointer = True  # as the FMI 2.0 channel: it copies from any buffer


class MockSlave:
    """``step(t, h, inputs, state) -> outputs`` (dicts by name) advances it; ``state`` is
    a dict the function may keep things in (saved and restored with the FMU state).
    ``feedthrough``: whether the outputs depend directly on the inputs. ``fail_at``: the
    step time at which do_step raises ComponentError (as a failing FMU does)."""

    def __init__(self, name: str, inputs=(), outputs=("y",), step: Callable | None = None,
                 feedthrough: bool = False, fail_at: float | None = None, calls: list | None = None):
        self.name = name
        self.variables = {n: MockVariable(n, "Real", "input") for n in inputs}
        self.variables.update({n: MockVariable(n, "Real", "output") for n in outputs})
        self.variables["gain"] = MockVariable("gain", "Real", "parameter", "tunable")
        self.feedthrough = {o: (set(inputs) if feedthrough else set()) for o in outputs}
        self.real_outputs = list(outputs)
        self.inputs = {n: 0.0 for n in inputs}
        self.parameters = {"gain": 1.0}
        self.state: dict = {}
        self._outputs = np.zeros(len(outputs))
        self._step = step or (lambda t, h, u, state: {})
        self.fail_at = fail_at
        self.calls = calls if calls is not None else []
        self.states_freed = 0

    # the model description's side (what structure.py reads)
    def names(self, causality: str) -> list[str]:
        return [v.name for v in self.variables.values() if v.causality == causality]

    def expand(self, name: str) -> list[str]:
        if name not in self.variables:
            raise ComponentError(f"{self.name} has no variable {name!r}")
        return [name]

    # the instance's side (what links, algorithms, the master and observers call)
    def channel(self, names: list[str]) -> MockChannel:
        return MockChannel(names)

    def write(self, channel: MockChannel, values) -> None:
        self.calls.append(("set", self.name, tuple(channel.names)))
        self.inputs.update(zip(channel.names, np.frombuffer(values, dtype=np.float64).tolist(), strict=True))

    def output_values(self) -> np.ndarray:
        return self._outputs

    def output_indices(self, names: list[str]) -> np.ndarray:
        return np.array([self.real_outputs.index(n) for n in names], dtype=int)

    def output_pointer(self, names: list[str]):
        return None  # always gathered: the mock's buffer is no ctypes array

    def reader(self, names: list[str]) -> Callable[[], np.ndarray]:
        indices = self.output_indices(names)
        return lambda: self._outputs[indices]

    def do_step(self, t: float, h: float) -> None:
        self.calls.append(("step", self.name, t))
        if self.fail_at is not None and abs(t - self.fail_at) < 1e-12:
            raise ComponentError(f"{self.name}: doStep at t = {t:g} failed")
        out = self._step(t, h, dict(self.inputs), self.state)
        for name, value in out.items():
            self._outputs[self.real_outputs.index(name)] = value

    def setup(self, start_time: float, stop_time: float) -> None:
        self.calls.append(("setup", self.name))

    def enter_initialization(self) -> None:
        self.calls.append(("enter", self.name))

    def exit_initialization(self) -> None:
        self.calls.append(("exit", self.name, dict(self.inputs)))

    def set_value(self, name: str, value) -> None:
        (self.inputs if name in self.inputs else self.parameters)[name] = value

    def get_value(self, name: str):
        return self.inputs[name] if name in self.inputs else self.parameters[name]

    def get_state(self):
        return (dict(self.inputs), dict(self.state), self._outputs.copy())

    def set_state(self, state) -> None:
        inputs, kept, outputs = state
        self.inputs, self.state, self._outputs[:] = dict(inputs), dict(kept), outputs

    def free_state(self, state) -> None:
        self.states_freed += 1

    def free(self) -> None:
        self.calls.append(("free", self.name))
