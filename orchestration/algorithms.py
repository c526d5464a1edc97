"""Co-simulation algorithms: how the components step and when they exchange values.

An algorithm is a small object with ``step(master, t, h)``; the master supplies the
stepping order and the exchanges (:meth:`Master.transfer_into`, :meth:`Master.transfer`).
A new algorithm is a new class in :data:`ALGORITHMS`, not a branch in the master.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from .master import Master


class Algorithm(Protocol):
    name: str

    def step(self, master: "Master", t: float, h: float) -> None:
        """One communication step of every component from t to t + h."""


class GaussSeidel:
    """Components step one after another in the master's order; each first takes its
    inputs from the newest outputs of its sources. With a controller whose commands
    depend directly on its inputs stepped before the plant, the command of t_n uses the
    measurement of t_n."""

    name = "gauss-seidel"

    def step(self, master: "Master", t: float, h: float) -> None:
        for component, links_into in master.stepping_plan:  # = transfer_into, then the step
            for link in links_into:
                link.transfer()
            component.do_step(t, h)


class Jacobi:
    """Every component steps from the outputs at t_n (exchanged after the last step),
    then all connections are exchanged: a one-step delay on every connection with
    direct feedthrough."""

    name = "jacobi"

    def step(self, master: "Master", t: float, h: float) -> None:
        for component in master.stepping:
            component.do_step(t, h)
        master.transfer()


ALGORITHMS: dict[str, type] = {algorithm.name: algorithm for algorithm in (GaussSeidel, Jacobi)}
"""The algorithms by the name a scenario's ``algorithm`` gives."""
