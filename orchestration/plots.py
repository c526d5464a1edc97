"""Figures like the paper's (matplotlib, headless): modes, actuator commands, gains and
disturbance estimates per run, and a comparison of runs."""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

import matplotlib

matplotlib.use("Agg")  # files only; no display needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


FORMATS = ("png", "pdf", "svg")


def _save(fig, path: Path, atomic: Callable | None, fmt: str = "png", dpi: int = 120) -> Path:
    def write(target: Path) -> None:
        fig.savefig(target, dpi=dpi, format=fmt)

    if atomic is None:
        path.parent.mkdir(parents=True, exist_ok=True)
        write(path)
    else:
        atomic(path, write)
    plt.close(fig)
    return path


def _lines(ax, t, columns: dict[str, np.ndarray], ylabel: str, title: str) -> None:
    for label, values in columns.items():
        ax.plot(t, values, label=label, lw=1.0)
    ax.set_xlabel("time t [-]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    if columns:
        ax.legend(loc="best", fontsize="small")


def plot_run(result, out_dir: Path, atomic: Callable | None = None) -> list[Path]:
    """<name>_modes.png, and with a controller <name>_actuators.png, <name>_gains.png,
    <name>_d_hat.png."""
    rows, t = result.rows, result.rows["time"]
    status = "" if result.complete else f" ({result.status} at t = {t[-1]:g})"
    title = f"{result.name}{status}"
    files = []
    plant = result.roles.get("plant")
    if plant is not None:
        fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
        _lines(ax, t, {c.split(".", 1)[1]: rows[c] for c in result.columns(f"{plant}.eta")},
               "modal amplitude eta_j [-]", f"{title}: modes")
        files.append(_save(fig, out_dir / f"{result.name}_modes.png", atomic))
    controller = result.roles.get("controller")
    if controller is not None:
        panels = (
            ("actuators", {c.split(".", 1)[1]: rows[c] for c in result.columns(f"{controller}.actuator")},
             "actuator command u_k [-]", "actuator commands"),
            ("gains", {k: rows[f"{controller}.{k}"] for k in ("k1", "k2") if f"{controller}.{k}" in rows.dtype.names},
             "gain [-]", "learnt gains"),
            ("d_hat", {c.split(".", 1)[1]: rows[c] for c in result.columns(f"{controller}.d_hat")},
             "disturbance estimate [-]", "disturbance estimates"),
        )
        for suffix, columns, ylabel, what in panels:
            fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
            _lines(ax, t, columns, ylabel, f"{title}: {what}")
            files.append(_save(fig, out_dir / f"{result.name}_{suffix}.png", atomic))
    return files


def plot_comparison(results: Sequence, path: Path, atomic: Callable | None = None) -> Path:
    """||eta(t)|| / ||eta(0)|| of several runs on a log scale."""
    fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
    for r in results:
        norm = r.state_norm()
        if norm is not None:
            ax.semilogy(r.rows["time"], norm / norm[0], label=r.name, lw=1.0)
    for level, text in ((1e-2, "1 %"), (1e-3, "0.1 %")):
        ax.axhline(level, color="grey", lw=0.6, ls="--")
        ax.text(0, level, text, va="bottom", fontsize="small", color="grey")
    ax.set_xlabel("time t [-]")
    ax.set_ylabel("||eta(t)|| / ||eta(0)||")
    ax.set_title("Comparison of the cases")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return _save(fig, path, atomic)


def _is_number(x) -> bool:
    return isinstance(x, float) and np.isfinite(x)


def plot_study_map(rows: list[dict], x: str, y: str, value: str, path: Path, facet: str | None = None,
                   atomic: Callable | None = None) -> Path:
    """A stability map: one marker per run at (x, y), coloured by ``value`` (e.g. the
    settling time), crossed where the run did not converge; one panel per ``facet``."""
    groups = sorted({r.get(facet) for r in rows}, key=str) if facet else [None]
    fig, axes = plt.subplots(1, len(groups), figsize=(5.5 * len(groups), 4.5), constrained_layout=True,
                             squeeze=False)
    finite = [r[value] for r in rows if _is_number(r.get(value))]
    vmin, vmax = (min(finite), max(finite)) if finite else (0.0, 1.0)
    scatter = None
    for ax, group in zip(axes[0], groups):
        mine = [r for r in rows if facet is None or r.get(facet) == group]
        good = [r for r in mine if _is_number(r.get(value))]
        bad = [r for r in mine if not _is_number(r.get(value))]
        if good:
            scatter = ax.scatter([r[x] for r in good], [r[y] for r in good], c=[r[value] for r in good],
                                 cmap="viridis", vmin=vmin, vmax=vmax, s=60)
        if bad:
            ax.scatter([r[x] for r in bad], [r[y] for r in bad], marker="x", color="red", s=50,
                       label="not converged / failed")
            ax.legend(loc="best", fontsize="small")
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        xs = [r[x] for r in mine if isinstance(r.get(x), float)]
        if xs and len(xs) == len(mine) and min(xs) > 0 and max(xs) / min(xs) > 10:
            ax.set_xscale("log")  # e.g. communication steps over decades
        ax.set_title(f"{facet} = {group}" if facet else value)
        ax.grid(True, alpha=0.3)
    if scatter is not None:
        fig.colorbar(scatter, ax=axes[0].tolist(), label=value)
    return _save(fig, path, atomic)


def plot_study_histogram(rows: list[dict], value: str, path: Path, atomic: Callable | None = None) -> Path:
    """The distribution of ``value`` over the runs (e.g. Monte Carlo settling times)."""
    values = [r[value] for r in rows if _is_number(r.get(value))]
    failed = len(rows) - len(values)
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    if values:
        ax.hist(values, bins=min(30, max(5, len(values) // 5)), color="tab:blue", alpha=0.8)
    ax.set_xlabel(value)
    ax.set_ylabel("runs")
    ax.set_title(f"{len(values)} runs" + (f"; {failed} did not converge or failed" if failed else ""))
    ax.grid(True, alpha=0.3)
    return _save(fig, path, atomic)


def plot_csv(rows: np.ndarray, variables: Sequence[str], path: Path, title: str, fmt: str = "png", dpi: int = 120,
             atomic: Callable | None = None) -> Path:
    """Variables of any result (fmpy's, libcosim's, fmusim's, this project's) over time,
    one panel per variable name (arrays ``x[i]`` share the panel of ``x``).

    ``rows``: a structured array with a ``time`` field (fmpy.util.read_csv's result)."""
    from ..fmi_adapter.names import element_index

    def base(name: str) -> str:
        return name[: name.rindex("[")] if element_index(name) else name

    panels: dict[str, list[str]] = {}
    for name in variables:
        panels.setdefault(base(name), []).append(name)
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.2 + 1.8 * len(panels)), sharex=True, squeeze=False,
                             constrained_layout=True)
    for ax, (panel, names) in zip(axes[:, 0], panels.items()):
        for name in names:
            ax.plot(rows["time"], rows[name].astype(float), lw=1.0, label=name)
        ax.set_ylabel(panel)
        ax.grid(True, alpha=0.3)
        if len(names) > 1:
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)
    axes[-1, 0].set_xlabel("time")
    axes[0, 0].set_title(title)
    return _save(fig, path, atomic, fmt, dpi)
