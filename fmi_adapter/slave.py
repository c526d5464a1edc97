"""The base class of the project's models as FMU slaves: a life cycle that never lets an
exception escape, in either FMI version.

:class:`GuardedSlave` composes the FMU glue, one concern a module:

- variables.py (its base class): declaring and serving variables;
- fmi2.py, fmi3.py: the glue of one FMI version and its library (pythonfmu,
  pythonfmu3), which a model class is combined with (:func:`fmi2.fmi2_slave`, the
  FMI 3.0 entry script); nothing above them names a version;
- guard.py: every FMI entry point guarded (nothing escapes, KeyboardInterrupt
  included; failures logged and reported as fmi2Error / fmi3Error through the shared block);
- declarations.py: variables, array ports, units, dependencies;
- port_block.py: the block shared with the FMU's binary (status and port values);
- fmu_state.py: the whole state in FMI get/set state and serialisation, checked as a
  whole before anything is applied;
- model_description.py: units, capability flags and an honest ModelStructure.

It also checks that inputs are finite before a step and outputs after it. A model
subclasses it and implements :meth:`declare`, :meth:`initialize`, :meth:`advance`,
:meth:`internal_state` and :meth:`restore_internal_state`.
"""
from __future__ import annotations

import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from . import fmu_state
from .guard import DEFERRED_INTERRUPT, ERROR, OK, SlaveError, failure_message, guarded
from .port_block import STATUS, PortBlock, binary_memory, port_positions
from .variables import VariablesModel

__all__ = ["ERROR", "OK", "GuardedSlave", "SlaveError"]


class GuardedSlave(VariablesModel):
    """Base class of the project's models as FMU slaves (see the module docstring); the
    class an FMU instantiates combines a model with one version's glue (fmi2.py, fmi3.py)."""

    author: str | None = None
    description: str | None = None
    experiment: tuple[float, float, float] = (0.0, 1.0, 0.01)
    """The DefaultExperiment: start time, stop time, step size."""

    variable_length_state: frozenset[str] = frozenset()
    """Internal-state entries whose length may differ from the current one (buffers)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # the library's __init__ blanks these; the model's class says them
        model = type(self)
        self.author, self.description = model.author, model.description
        start, stop, step = model.experiment
        self.default_experiment = self.DEFAULT_EXPERIMENT(start_time=start, stop_time=stop, step_size=step)
        # pythonfmu puts the resources folder at the front of sys.path once per instance;
        # keep one entry, or sys.path (and every later import) grows with each instance.
        if self.resources is not None:
            while sys.path.count(self.resources) > 1:
                sys.path.remove(self.resources)
            DEFERRED_INTERRUPT.install(self.resources)
        self.start_time = 0.0
        self._initialized = False
        self._unchecked_step: tuple | None = None  # (rollback mark, end time) until the binary checked the outputs
        self._block = np.zeros(1)  # the status slot, until the ports are known
        self.declare()
        self._attach_ports()
        self.apply_build_defaults()

    def _attach_ports(self) -> None:
        """Lay the ports out in the block: the binary's own when this slave runs inside
        the project's FMU binary, a private one otherwise."""
        n_slots = sum(self._declared.sizes[vr] for vr in port_positions(self._port_layout()))
        self._binary_functions = (self._step_for_binary, self._refuse_step_for_binary,
                                  self.setup_experiment)  # the binary borrows them
        binary = self.binary_path(type(self).__name__)
        memory = binary_memory(binary, n_slots, *self._binary_functions)
        self._ports = PortBlock(self, self._declared, memory)
        self._block = self._ports.values
        self._by_name = {v.name: v for v in self.vars.values()}
        # what an FMU state saves (every variable with a setter), and its parameters
        self._saved_variables = {v.name: v for v in self.vars.values() if v.setter is not None}
        self._saved_parameters = [n for n, v in self._saved_variables.items() if v.causality.name == "parameter"]
        self._state_shapes = {self.vars[vr].name: (kind, size) for vr, kind, _, size in self._port_layout()}

    def binary_path(self, model: str):
        """Where the FMU's binary of this platform is (the glue's BINARY_FOLDER), or None
        outside an FMU."""
        folder = None if self.resources is None else Path(self.resources).parent / "binaries" / self.BINARY_FOLDER
        return None if folder is None else folder / f"{model}.so"

    def _port_layout(self) -> list[tuple[int, str, str, int]]:
        """(value reference, kind, causality, size) of every variable: port_positions' input."""
        declared = self._declared
        return [(vr, declared.kinds[vr], v.causality.name, declared.sizes[vr]) for vr, v in self.vars.items()]

    # --- what a model implements -----------------------------------------------------------

    def advance(self, current_time: float, step_size: float) -> None:
        """Advance the model by one communication step (inputs are finite)."""
        raise NotImplementedError

    def internal_state(self) -> dict[str, np.ndarray]:
        """Everything not held in a registered variable that determines the future."""
        raise NotImplementedError

    def restore_internal_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore :meth:`internal_state`; raise SlaveError naming what does not fit
        (the slave then puts back the state it had)."""
        raise NotImplementedError

    def check_inputs(self, current_time: float) -> None:
        """Refuse a step whose real inputs are not finite. A model may override it to
        refuse fewer (only the inputs it uses), never more: it is skipped when every Real
        input is known to be finite."""
        self._ports.check_finite("input", lambda: f"at t = {current_time:g} is not finite; step refused")

    def checkpoint(self) -> Any:
        """A marker of the model's state for :meth:`rollback` (default: a full copy; a
        model may return something cheaper)."""
        return self.internal_state()

    def rollback(self, mark: Any) -> None:
        self.restore_internal_state(mark)

    @property
    def in_initialization_mode(self) -> bool:
        """True between enterInitializationMode and exitInitializationMode, where
        :meth:`initialize` also runs to preview the outputs."""
        return self._in_initialization

    # --- FMI calls, guarded ----------------------------------------------------------------

    def _fail(self, where: str, exc: BaseException) -> None:
        self._block[STATUS] = ERROR  # first: the binary must see the refusal whatever follows
        try:
            self.log(failure_message(where, exc), self.STATUS.error)
        except BaseException:  # noqa: BLE001 - a second interrupt while reporting the first
            pass

    @guarded("setupExperiment")
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.start_time = float(start_time)

    @guarded("enterInitializationMode")
    def enter_initialization_mode(self):
        self._in_initialization = True

    @guarded("exitInitializationMode")
    def exit_initialization_mode(self):
        self._in_initialization = False  # before initialize(): this run is the real one
        try:
            self.initialize()
            self._ports.publish(self)
            self._check_outputs(lambda: "initialization")
            self._initialized = True
        except BaseException:
            self._initialized = False
            self._in_initialization = True  # still in initialisation mode: parameters may be corrected
            raise

    @guarded("terminate")
    def terminate(self):
        pass

    # --- doStep ------------------------------------------------------------------------------

    @guarded("doStep", lambda self, *args: False)
    def do_step(self, current_time: float, step_size: float) -> bool:
        # the FMU's binary checks the step size before it calls _step_for_binary; a model's
        # advance() may count on it
        if not (math.isfinite(step_size) and step_size > 0):
            raise SlaveError(f"step size {step_size!r} at t = {current_time!r} must be finite and > 0")
        return self._step(current_time, step_size)

    def _step_for_binary(self, current_time: float, step_size: float, inputs_finite: int) -> int:
        """doStep as the FMU binary calls it. The binary has checked whether every Real
        input is finite (``inputs_finite``) and checks the Real outputs after the step
        (calling :meth:`_refuse_step_for_binary` if one is not). Returns bit 0 set if
        the step was refused, bit 1 if log messages wait (the binary then has pythonfmu
        send them). Guarded as :func:`guarded` does it, written out: a wrapper frame
        costs as much as the rest of this function, and this runs every step."""
        try:
            self._step(current_time, step_size, inputs_finite == 1, True)
        except BaseException as exc:  # noqa: BLE001 - nothing may escape a slave
            self._fail("doStep", exc)
            return 1 | (2 if self.log_queue else 0)
        return 2 if self.log_queue else 0

    @guarded("doStep")
    def _refuse_step_for_binary(self) -> None:
        """Undo the last step, whose outputs the binary found not finite, and say which."""
        assert self._unchecked_step is not None  # the binary refuses only a step it was handed
        mark, end = self._unchecked_step
        self._unchecked_step = None
        try:
            self._check_outputs(lambda: f"t = {end:g}")  # raises, naming the output
            raise SlaveError(f"at t = {end:g}: an output is not finite; step refused")
        except BaseException:
            self._undo(mark)
            raise

    def _step(self, current_time: float, step_size: float, inputs_finite: bool = False,
              outputs_checked_after: bool = False) -> bool:
        """One step; raises to refuse it, and then changes nothing. ``inputs_finite``: every
        Real input is known to be finite, so :meth:`check_inputs`, which refuses only
        non-finite ones, would pass and is skipped. ``outputs_checked_after``: the caller
        checks the published outputs and calls :meth:`_refuse_step_for_binary` if one is
        not finite (the FMU binary does, in C)."""
        self._unchecked_step = None
        if not self._initialized:
            raise SlaveError("the FMU was not initialised successfully; no step is possible")
        ports = self._ports
        if ports.scalar_inputs:
            ports.pull_scalar_inputs(self)
        if not inputs_finite:
            self.check_inputs(current_time)
        mark = self.checkpoint()
        try:
            self.advance(current_time, step_size)  # numpy's overflow warnings: see guard.py
            ports.publish(self)
            if outputs_checked_after:
                self._unchecked_step = (mark, current_time + step_size)
            else:
                self._check_outputs(lambda: f"t = {current_time + step_size:g}")
            if DEFERRED_INTERRUPT.pending and DEFERRED_INTERRUPT.take():
                raise KeyboardInterrupt
        except BaseException:
            self._unchecked_step = None
            self._undo(mark)  # a refused step changes nothing
            raise
        return True

    def _undo(self, mark: Any) -> None:
        try:
            self.rollback(mark)
            self._ports.publish(self)
        except BaseException:  # noqa: BLE001 - the state is unknown now: no further step
            self._initialized = False
            self._block[STATUS] = ERROR
            self.log("doStep: the refused step could not be rolled back; reset or restore a state", self.STATUS.error)

    def _check_outputs(self, when: Callable[[], str]) -> None:
        self._ports.check_finite("output", lambda: f"at {when()}: the model diverged; step refused")

    # --- FMU state (fmu_state.py) ---------------------------------------------------------

    def _snapshot(self) -> dict[str, Any]:
        return fmu_state.snapshot(type(self).__name__, self._initialized, self._saved_variables, self.internal_state)

    @guarded("getFMUstate", lambda self: {})
    def _get_fmu_state(self) -> dict[str, Any]:
        return fmu_state.SavedState(self, self._snapshot())

    @guarded("setFMUstate")
    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        own = fmu_state.saved_by(state, self)  # then it fits this slave as it is
        values, internal, initialized = (fmu_state.unpacked(state) if own else fmu_state.checked(
            state, type(self).__name__, self._saved_variables, self._state_shapes))
        rebuild = not self._initialized or any(self._by_name[n].getter() != values[n] for n in self._saved_parameters)
        # a state of its own is refused only where the model is rebuilt: else no copy to go back to
        before = None if own and not rebuild else self._snapshot()
        try:
            self._apply_state(values, internal, initialized, rebuild, check=not own)
        except BaseException:
            if before is None:  # half applied: no step until a state is set or the FMU reset
                self._initialized = False
            else:
                self._apply_state(*fmu_state.unpacked(before), rebuild=True, check=False)  # refused as a whole
            raise

    def _apply_state(self, values: dict, internal: dict, initialized: bool, rebuild: bool, check: bool) -> None:
        # rebuild: the model, from the state's parameters; check: its model state (not one it saved)
        for name, value in values.items():
            self._by_name[name].setter(value)
        self._initialized = initialized
        if initialized:
            if rebuild:
                self.initialize()
            if check:
                fmu_state.check_internal(self.internal_state(), internal, self.variable_length_state)
            self.restore_internal_state(internal)
            self._ports.publish(self)

    _fmu_state_to_bytes = staticmethod(fmu_state.to_bytes)
    _fmu_state_from_bytes = staticmethod(fmu_state.from_bytes)
