"""The exchanges a system structure implies between instantiated components.

Connections are grouped per (source, target) pair into one :class:`Link`: the source's
outputs come from its ``output_values()`` (one getReal per change, shared with the
recorder) and go to the target in one setReal, straight from the source's buffer where
they lie there in order (the usual case), else gathered into the link's own channel.
"""
from __future__ import annotations

import ctypes
from collections.abc import Mapping

import numpy as np

from . import call_lists
from .fmu import FMUComponent
from .structure import SystemStructure


class Link:
    """The connections from one source to one target: the source's ``outputs`` to the
    target's ``inputs`` (Real variables, element by element)."""

    def __init__(self, source: FMUComponent, outputs: list[str], target: FMUComponent, inputs: list[str]):
        self.source, self.target = source, target
        self.channel = target.channel(inputs)
        self.indices = source.output_indices(outputs)
        pointer = source.output_pointer(outputs) if self.channel.takes_pointer else None
        self._gathers = pointer is None
        # what the target's setReal takes: the source's buffer, or this link's channel
        self.values = self.channel.values if self._gathers else pointer
        # (position, amount) added to one value by transfer() while set: the stability
        # analysis's perturbation (stability.py); None in every run
        self.offset: tuple[int, float] | None = None

    def calls(self) -> list[tuple] | None:
        """:meth:`transfer` as a call list's entries (call_lists.py), the source's outputs
        being current: a gather into the channel if they are not contiguous, then the
        target's set. None if either component cannot take part in a call list."""
        if not (hasattr(self.source, "outputs_address") and hasattr(self.channel, "set_call")):
            return None
        doubles = np.dtype(np.float64).itemsize
        if self._gathers:
            indices = self._gather_indices = np.ascontiguousarray(self.indices, dtype=np.intp)
            gather = (call_lists.GATHER, 0, indices.ctypes.data, self.source.outputs_address(), len(indices),
                      ctypes.addressof(self.channel.values))
            set_call = self.channel.set_call(ctypes.addressof(self.channel.values))
            return None if set_call is None else [(gather, None, ""), (set_call, self.target, "setReal")]
        set_call = self.channel.set_call(self.source.outputs_address() + int(self.indices[0]) * doubles)
        return None if set_call is None else [(set_call, self.target, "setReal")]

    def gather(self) -> None:
        """Bring the source's outputs up to date (and into the channel, if not contiguous)."""
        outputs = self.source.output_values()
        if self._gathers:
            outputs.take(self.indices, out=self.channel.array)

    def transfer(self) -> None:
        """Set the target's inputs from the source's current outputs."""
        self.gather()
        if self.offset is None:
            self.target.write(self.channel, self.values)
        else:
            self.write_offset()

    def write_offset(self) -> None:
        """Set the target's inputs from the source's current outputs plus ``offset``."""
        index, amount = self.offset or (0, 0.0)
        self.source.output_values().take(self.indices, out=self.channel.array)
        self.channel.array[index] += amount
        self.target.write(self.channel, self.channel.values)


class Links:
    """Every link of ``structure`` between ``components`` (name -> instance).

    Attributes:
        into: target name -> the links into it.
        all: every link, grouped by target in the structure's component order.
    """

    def __init__(self, structure: SystemStructure, components: Mapping[str, FMUComponent]):
        self.into: dict[str, list[Link]] = {name: [] for name in structure.names}
        for src in structure.names:
            for dst in structure.names:
                conns = structure.between(src, dst)
                if conns:
                    self.into[dst].append(Link(components[src], [c.output for c in conns],
                                               components[dst], [c.input for c in conns]))
        self.all = [link for name in structure.names for link in self.into[name]]

    def transfer_into(self, target: str) -> None:
        """Set the connected inputs of ``target`` from its sources' current outputs."""
        for link in self.into[target]:
            link.transfer()

    def transfer_all(self) -> None:
        """Every connected input from the current outputs: all read before any is set,
        so no output read reflects an input set in the same exchange."""
        for link in self.all:
            link.gather()
        # a source's buffer is only refilled by its next output_values(), after this
        for link in self.all:
            link.target.write(link.channel, link.values)
