"""The summary of a run: status and timing (any run) and the closed loop's figures of
merit (the plant role's ||eta|| settling, the controller role's peak |actuator|, final
gains and d_hat, the stability condition; controller/performance.py computes them)."""
from __future__ import annotations

from typing import Any

from ...controller.performance import controller_figures, modal_figures
from ..cosim.result import RunResult
from .roles import STATE

STUDY_METRICS = (
    "status", "error", "time_reached", "converged_0.1pct", "settling_time_1pct", "settling_time_0.1pct",
    "peak_abs_actuator", "final_k1", "final_k2", "eta_norm_final", "stability_condition_met", "wall_time_s",
)
"""The summary entries a study's table has per run, after the run's values."""


def summarize(result: RunResult) -> dict[str, Any]:
    """The JSON summary of ``result`` (see the module docstring)."""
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
    plant, controller = result.roles.get("plant"), result.roles.get("controller")
    if plant is not None and len(rows) and result.columns(f"{plant}.{STATE}"):
        summary.update(modal_figures(rows["time"], result.matrix(f"{plant}.{STATE}"), result.complete))
    if controller is not None and len(rows):
        summary.update(_controller_summary(result, controller))
    return summary


def _controller_summary(result: RunResult, controller: str) -> dict[str, Any]:
    rows = result.rows
    final = {n: float(rows[f"{controller}.{n}"][-1]) for n in ("k1", "k2", "cost")
             if f"{controller}.{n}" in rows.dtype.names}
    stability = f"{controller}.stability_condition_met"
    return controller_figures(result.matrix(f"{controller}.actuator"), final, result.matrix(f"{controller}.d_hat"),
                              bool(rows[stability][0]) if stability in rows.dtype.names else None)


def summary_line(result: RunResult) -> str:
    """One line: the run's status, its settling times, peak |u| and final gains."""
    summary = summarize(result)
    line = f"{result.name}: {result.status}"
    if "settling_time_0.1pct" in summary:
        end = summary["time_reached"]
        for label, key in (("1 %", "settling_time_1pct"), ("0.1 %", "settling_time_0.1pct")):
            t = summary.get(key)
            line += f", settles to {label} at t = {t:.2f}" if t is not None else f", not settled to {label} by t = {end:g}"
    if "peak_abs_actuator" in summary:
        line += f", peak |u| = {summary['peak_abs_actuator']:.4g}"
    if "final_k1" in summary:
        line += f", k1 = {summary['final_k1']:.4g}, k2 = {summary['final_k2']:.4g}"
    return line
