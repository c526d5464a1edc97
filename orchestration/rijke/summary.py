"""The summary of a run: status and timing (any run) and the closed loop's figures of
merit (the plant role's ||eta|| settling, the controller role's peak |actuator|, final
gains and d_hat, the stability condition; controller/performance.py computes them)."""
from __future__ import annotations

from typing import Any

import numpy as np

from ...controller.performance import ControllerFigures, ModalFigures
from ...fmi_adapter.names import expand
from ..cosim.result import RunResult
from .roles import STATE

STUDY_METRICS = (
    "status", "error", "time_reached", "converged_0.1pct", "settling_time_1pct", "settling_time_0.1pct",
    "peak_abs_actuator", "final_k1", "final_k2", "eta_norm_final", "stability_condition_met", "wall_time_s",
)
"""The summary entries a study's table has per run, after the run's values."""


class RunFigures:
    """The closed loop's figures of merit of a run whose columns are ``fields`` (names
    ``component.variable``, "time" not among them), fed blocks of rows in time order: a
    long run's rows as they are recorded (results.py streams them), or all rows at once."""

    def __init__(self, roles: dict[str, str], fields: list[str]):
        index = {name: i for i, name in enumerate(fields)}

        def columns(prefix: str) -> list[int]:
            return [index[n] for n in expand(prefix, fields) if n != prefix]

        plant, controller = roles.get("plant"), roles.get("controller")
        self.eta = columns(f"{plant}.{STATE}") if plant is not None else []
        self._modal = ModalFigures(fit_growth=controller is None) if self.eta else None
        self._controller = ControllerFigures() if controller is not None else None
        if self._controller is not None:
            self._actuator, self._d_hat = columns(f"{controller}.actuator"), columns(f"{controller}.d_hat")
            self._final = {n: index[f"{controller}.{n}"] for n in ("k1", "k2", "cost") if f"{controller}.{n}" in index}
            self._stability = index.get(f"{controller}.stability_condition_met")
        self.rows = 0

    def update(self, time: np.ndarray, block: np.ndarray) -> None:
        """``block``: shape (rows, len(fields)), the rows at ``time``."""
        if self._modal is not None:
            self._modal.update(time, block[:, self.eta])
        if self._controller is not None:
            self._controller.update(block[:, self._actuator], {n: block[:, i] for n, i in self._final.items()},
                                    block[:, self._d_hat],
                                    None if self._stability is None else block[:, self._stability])
        self.rows += len(time)

    def figures(self, complete: bool) -> dict:
        if not self.rows:
            return {}
        figures = self._modal.figures(complete) if self._modal is not None else {}
        if self._modal is not None and self._controller is None:  # the open loop: how it grows
            figures |= self._modal.growth_figures()
        return figures | (self._controller.figures() if self._controller is not None else {})


TIMES = ("time_reached", "settling_time_1pct", "settling_time_0.1pct")
"""The summary's times: sample times t_n = t_0 + n h, shown to 12 significant digits
(20.08, not the 20.080000000000002 that n h computes)."""


def _shown(summary: dict[str, Any]) -> dict[str, Any]:
    return {k: float(f"{v:.12g}") if k in TIMES and isinstance(v, float) else v for k, v in summary.items()}


def summarize(result: RunResult) -> dict[str, Any]:
    """The JSON summary of ``result`` (see the module docstring). Its figures of merit are
    the ones computed on the way (``result.figures``, a streamed run), else from its rows."""
    rows = result.rows
    summary: dict[str, Any] = {
        "name": result.name,
        "scenario": result.scenario,
        "status": result.status,
        "complete": result.complete,
        "error": result.error or None,
        **result.settings,
        "time_reached": float(rows["time"][-1]) if len(rows) else None,
        "steps": result.steps,
        "wall_time_s": result.wall_time,
        "steps_per_second": result.steps / result.wall_time if result.wall_time > 0 else None,
    }
    if result.figures is not None:
        return _shown(summary | result.figures)
    fields = [n for n in rows.dtype.names or () if n != "time"]
    figures = RunFigures(result.roles, fields)
    if len(rows):
        figures.update(rows["time"], np.column_stack([rows[n].astype(float) for n in fields]) if fields
                       else np.empty((len(rows), 0)))
    return _shown(summary | figures.figures(result.complete))


def summary_line(result: RunResult) -> str:
    """One line: the run's status, its settling times, peak |u| and final gains."""
    summary = summarize(result)
    line = f"{result.name}: {result.status}"
    if "settling_time_0.1pct" in summary:
        end = summary["time_reached"]
        for label, key in (("1 %", "settling_time_1pct"), ("0.1 %", "settling_time_0.1pct")):
            t = summary.get(key)
            line += (
                f", settles to {label} at t = {t:.2f}" if t is not None else f", not settled to {label} by t = {end:g}"
            )
    if "growth_fit_r2" in summary:
        rate = summary.get("growth_rate")
        line += (f", ||eta|| ~ exp({rate:.3g} t)" if rate is not None else
                 ", bounded (no exponential fits ||eta||)" if summary["growth_fit_r2"] is not None else "")
    if "peak_abs_actuator" in summary:
        line += f", peak |u| = {summary['peak_abs_actuator']:.4g}"
    if "final_k1" in summary:
        line += f", k1 = {summary['final_k1']:.4g}, k2 = {summary['final_k2']:.4g}"
    return line
