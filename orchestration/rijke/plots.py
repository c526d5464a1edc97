"""Figures like the paper's (matplotlib, headless): modes, actuator commands, gains and
disturbance estimates per run, and a comparison of runs.

Symbols are Unicode text (η₁, d̂₂, ‖η‖, 10⁻³ on log axes), not matplotlib mathtext: its
parser took a third of a short run's figure time (pyparsing and font look-ups, by
cProfile), and the text reads the same."""
from __future__ import annotations

import logging
import textwrap
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import matplotlib


def _cache_not_saved(record: logging.LogRecord) -> bool:
    """False for matplotlib's note that it could not save its font cache: processes that
    import it at once on a machine without that cache (the figure workers start together)
    may find its lock taken; the cache is then built again next time, which costs time,
    not figures, and is no news to a user."""
    return not record.getMessage().startswith("Could not save font_manager cache")


logging.getLogger("matplotlib.font_manager").addFilter(_cache_not_saved)

matplotlib.use("Agg")  # files only; no display needed
matplotlib.rcParams["svg.fonttype"] = "none"  # SVG text stays text: editable, searchable
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import TwoSlopeNorm  # noqa: E402
from matplotlib.ticker import LogFormatterSciNotation  # noqa: E402

from ...controller.performance import GrowthFit  # noqa: E402
from .roles import state_norm  # noqa: E402


def _fit_legends(fig) -> None:
    """Widen the right margin of a figure with fixed margins (_RUN_MARGINS) to its widest
    legend beside the axes: one text measurement instead of a whole layout pass."""
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    if not legends or fig.get_layout_engine() is not None:
        return
    renderer = fig.canvas.get_renderer()
    width = max(legend.get_window_extent(renderer).width for legend in legends) / fig.dpi  # inches
    fig.subplots_adjust(right=max(0.5, 1.0 - (width + 0.2) / fig.get_figwidth()))


def _save(fig, path: Path, atomic: Callable | None, fmt: str = "png", dpi: int = 120) -> Path:
    _fit_legends(fig)

    def write(target: Path) -> None:
        fig.savefig(target, dpi=dpi, format=fmt)

    if atomic is None:
        path.parent.mkdir(parents=True, exist_ok=True)
        write(path)
    else:
        atomic(path, write)
    plt.close(fig)
    return path


_SYMBOLS = {"eta": "η", "eta_dot": "η\u0307", "d_hat": "d\u0302", "actuator": "u", "disturbance": "d",
            "k1": "k₁", "k2": "k₂"}  # U+0307, U+0302: the combining dot and hat above
_SUBSCRIPT = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")
_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def math_label(name: str) -> str:
    """'eta[2]' -> 'η₂', 'd_hat[1]' -> 'd̂₁', 'k1' -> 'k₁'; other names as they are."""
    from ...fmi_adapter.names import element_index

    index = element_index(name)
    base = name[: name.rindex("[")] if index else name
    symbol = _SYMBOLS.get(base)
    if symbol is None:
        return name
    return symbol + str(index).translate(_SUBSCRIPT) if index else symbol


class PowerOfTenFormatter(LogFormatterSciNotation):
    """A log axis's tick labels as matplotlib chooses them, written 10⁻³ and 2×10⁻³ in
    plain text instead of its mathtext ($\\mathdefault{10^{-3}}$)."""

    def __call__(self, x, pos=None) -> str:
        text = super().__call__(x, pos)
        if not text.startswith("$\\mathdefault{"):
            return text
        inner = text[len("$\\mathdefault{"):-2].replace("\\times", "×")
        mantissa, _, exponent = inner.partition("^")
        return mantissa + exponent.strip("{}").translate(_SUPERSCRIPT)


def _log_ticks(axis) -> None:
    """Tick labels of a log ``axis`` (``ax.xaxis``, ``ax.yaxis``) without mathtext
    (PowerOfTenFormatter)."""
    axis.set_major_formatter(PowerOfTenFormatter())
    axis.set_minor_formatter(PowerOfTenFormatter(labelOnlyBase=False))


def _caption(result) -> str:
    """What a reader needs to place a figure: scenario, run, step, plant variant, algorithm."""
    s = result.settings
    parts = [f"scenario {result.scenario}" + (f", run {result.name}" if result.name != result.scenario else "")]
    adaptive = s.get("tolerance") is not None  # steps chosen by their error, the scenario's step the largest
    if s.get("step") is not None:
        parts.append(f"h {'≤' if adaptive else '='} {s['step']:g}")
    if s.get("plant_variant"):
        parts.append(f"plant {s['plant_variant']}")
    if s.get("algorithm"):
        parts.append(f"{s['algorithm']}" + (f" (TOL {s['tolerance']:g})" if adaptive else "")
                     + (" (monolithic, no FMI)" if s.get("mode") == "monolithic" else ""))
    status = "" if result.complete else f"; {result.status} at t = {result.rows['time'][-1]:g}"
    second = [part for part in (_controller_settings(result), _start_and_disturbance(result)) if part]
    return ", ".join(parts) + status + ("\n" + "; ".join(second) if second else "")


def _controller_settings(result) -> str | None:
    """The controller's settings as the run had them: its parameters of the scenario (or
    shared), else the defaults of its model (controller/learning.py, controller/lqr.py)."""
    from ...controller.learning import START_DEFAULTS, LearningSettings
    from ...controller.lqr import default_weights

    controller = result.roles.get("controller")
    if controller is None:
        return None
    model = (result.settings.get("models") or {}).get(controller, "LearningController")
    given = {**(result.settings.get("shared") or {}), **(result.settings.get("parameters") or {}).get(controller, {})}
    if model == "LqrController":
        defaults = default_weights(1, 1)
        weights = ", ".join(f"{name} = {_weights_text(given.get(name, getattr(defaults, name)[0]))}"
                            for name in ("q_eta", "q_eta_dot", "r_actuator"))
        text = f"controller: LQR, {weights}, s = {given.get('mass_scale', START_DEFAULTS['mass_scale']):g}"
        return text + (f", |u| ≤ {given['u_max']:g}" if given.get("u_max") else "")
    learning = LearningSettings() if model != "FixedGainController" else LearningSettings().fixed_gain()
    v = {name: given.get(name, default) for name, default in {**vars(learning), **START_DEFAULTS}.items()}
    gains = (f"fixed gains k = ({v['k1_start']:g}, {v['k2_start']:g})" if model == "FixedGainController" else
             f"α₁ = {v['alpha1']:g}, α₂ = {v['alpha2']:g}, α_d = {v['alpha_d']:g}, "
             f"k(0) = ({v['k1_start']:g}, {v['k2_start']:g})")
    text = f"controller: k1d = {v['k1d']:g}, k2d = {v['k2d']:g}, {gains}, s = {v['mass_scale']:g}"
    return text + (f", |u| ≤ {v['u_max']:g}" if v["u_max"] else "")


def _weights_text(value) -> str:
    """One weight, or a list of them, as a caption shows it."""
    values = value if isinstance(value, (list, tuple)) else [value]
    text = ", ".join(f"{float(x):g}" for x in values)
    return text if len(values) == 1 else f"({text})"


def _start_and_disturbance(result) -> str | None:
    """η(0) as recorded, and the disturbance the scenario's events apply."""
    plant = result.roles.get("plant")
    columns = result.columns(f"{plant}.eta") if plant is not None and len(result.rows) else []
    parts = ["η(0) = (" + ", ".join(f"{result.rows[c][0]:.3g}" for c in columns) + ")"] if columns else []
    for ev in result.settings.get("events") or []:
        start, end = ev["acts_at"], ev.get("ends_at")
        window = f"[{start:g}, {end:g})" if end is not None else f"t ≥ {start:g}"
        parts.append(f"{ev['set'].split('.', 1)[-1]} = {ev['value']} on {window}")
    return ", ".join(parts) or None


def _legend(ax) -> None:
    """The legend beside the axes, so that it never hides a curve."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)


def _lines(ax, t, columns: dict[str, np.ndarray], ylabel: str, title: str, drawstyle: str = "default") -> None:
    """``drawstyle`` "steps-pre" for values held over each step: the row at t_n holds what
    applied over [t_(n-1), t_n) (a sampled controller's outputs)."""
    for i, (label, values) in enumerate(columns.items()):  # the first on top: a larger later one hides nothing
        ax.plot(t, values, label=math_label(label), lw=1.0, zorder=3 - i / max(1, len(columns)), alpha=0.9,
                drawstyle=drawstyle)
    ax.set_xlabel("time t [-]")
    ax.set_ylabel(ylabel)
    ax.ticklabel_format(axis="y", useOffset=False)  # values as they are, not as a difference from an offset
    # at the top (y = 1), where matplotlib's automatic placement puts it above axes with
    # nothing on top, without its measuring every tick label at each draw (the same pixels)
    ax.set_title(title, y=1.0)
    ax.grid(True, alpha=0.3)
    if columns:
        _legend(ax)


def _event_windows(ax, result, labelled: bool = True) -> None:
    """Shade the intervals on which the scenario's timed events act (in the legend once a
    figure: ``labelled``)."""
    for i, ev in enumerate(result.settings.get("events") or []):
        end = ev["ends_at"] if ev.get("ends_at") is not None else result.rows["time"][-1]
        ax.axvspan(ev["acts_at"], end, color="tab:red", alpha=0.12, lw=0,
                   label=f"event on {ev['set']}" if i == 0 and labelled else None)


# A run's figures have fixed margins, the legends in the right one: matplotlib's
# constrained layout measures every artist at each draw, much of a short run's time.
_RUN_MARGINS = dict(left=0.13, right=0.8, bottom=0.11, top=0.86)  # left: room for "−400000" and a label


def _suptitle(fig, caption: str) -> None:
    """The caption above the panels, each of its lines wrapped to the figure's width (none
    for an empty one)."""
    if not caption:
        return
    width = int(fig.get_figwidth() * 14)  # characters of the small font an inch holds
    text = "\n".join(textwrap.fill(line, width) for line in caption.splitlines())
    fig.suptitle(text, fontsize="small", color="0.3")


def _figure(result):
    fig, ax = plt.subplots(figsize=(8, 4.5))
    fig.subplots_adjust(**_RUN_MARGINS)
    _suptitle(fig, _caption(result))
    return fig, ax


def _settled(result, t: np.ndarray, norm: np.ndarray, fraction: float) -> float:
    """The settling time to ``fraction`` of ||eta(0)||: the summary's, computed from every
    row as they were recorded, where the result keeps only its figures' rows (a long
    streamed run, results.py); else from the rows. NaN if not settled."""
    from ...controller.performance import settling_time

    if result.figures is not None:
        key = {1e-2: "settling_time_1pct", 1e-3: "settling_time_0.1pct"}[fraction]
        value = result.figures.get(key)
        return float("nan") if value is None else float(value)
    return settling_time(t, norm, fraction)


def _modes(result, plant: str, out_dir: Path, atomic, fmt: str, dpi: int) -> Path:
    """The modes over time, and ||eta|| on a log scale: the settling times marked (a
    controlled run) or the fitted growth rate (a run without controller)."""
    rows, t = result.rows, result.rows["time"]
    fig, (ax, axn) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True, gridspec_kw={"height_ratios": [3, 2]})
    fig.subplots_adjust(**{**_RUN_MARGINS, "bottom": 0.08, "top": 0.9, "hspace": 0.12})
    _suptitle(fig, _caption(result))
    _lines(ax, t, {c.split(".", 1)[1]: rows[c] for c in result.columns(f"{plant}.eta")},
           "modal amplitude ηⱼ [-]", "modes")
    ax.set_xlabel("")
    _event_windows(ax, result)
    _legend(ax)
    norm = state_norm(result)
    assert norm is not None  # the modes figure is drawn only where the modes were recorded
    controlled = result.roles.get("controller") is not None
    bottom = _log_limits(axn, norm, norm[0], 1e-3 * norm[0]) if controlled else _log_limits(axn, norm, np.nanmax(norm))
    below = norm < bottom
    axn.semilogy(t, np.where(below, np.nan, norm), color="k", lw=1.0,
                 label="‖η‖" + (f" (not drawn below {_power_text(LOG_FLOOR)} ‖η(0)‖)" if below.any() else ""))
    _event_windows(axn, result, labelled=False)
    _log_ticks(axn.yaxis)
    if result.status == "diverged" and result.settings.get("max_state_norm") is not None:
        axn.axhline(result.settings["max_state_norm"], color="tab:red", lw=0.8,
                    label=f"max_state_norm = {result.settings['max_state_norm']:g}: diverged")
    if controlled:
        for fraction, text, style in ((1e-2, "1 %", "--"), (1e-3, "0.1 %", ":")):
            settled = _settled(result, t, norm, fraction)
            axn.axhline(fraction * norm[0], color="0.5", lw=0.6, ls=style, label=f"{text} of ‖η(0)‖")
            if np.isfinite(settled):  # a colour of no mode's line
                axn.axvline(settled, color="0.2", lw=0.8, ls=style, label=f"settled to {text} at t = {settled:.2f}")
    elif len(t) > 2 and np.all(norm > 0):
        _growth_or_bound(axn, t, norm)
    axn.set_xlabel("time t [-]")
    axn.set_ylabel("‖η‖ [-]")
    axn.grid(True, which="both", alpha=0.3)
    _legend(axn)
    return _save(fig, out_dir / f"{result.name}_modes.{fmt}", atomic, fmt, dpi)


LOG_FLOOR = 1e-6
"""A log panel of ‖η‖ ends this far below its reference (‖η(0)‖ for a controlled run, else
the largest value): three decades below the 0.1 % criterion, the lowest drawn. Below it
lies only the asymptotic decay down to round-off (1e-16), which would fill most of the
panel; the curve is not drawn there, and its label says so."""


def _log_limits(ax, values: np.ndarray, reference: float, lowest_level: float = np.inf) -> float:
    """Set a log axis from just below the lowest value, or the lowest level drawn (a
    settling criterion), but at most LOG_FLOOR times ``reference`` below it, to twice the
    largest value; return the bottom."""
    finite = values[np.isfinite(values) & (values > 0)]
    if not finite.size or not reference > 0:
        return 0.0
    bottom = max(min(float(finite.min()), lowest_level) / 2, LOG_FLOOR * float(reference))
    ax.set_ylim(bottom, 2 * max(float(finite.max()), bottom))
    return bottom


def _power_text(value: float) -> str:
    """1e-06 -> 10⁻⁶ (plain text, as the tick labels)."""
    return "10" + str(int(round(np.log10(value)))).translate(_SUPERSCRIPT)


def _growth_or_bound(ax, t: np.ndarray, norm: np.ndarray) -> None:
    """Without a controller: the growth rate fitted to ||eta|| where it grows (or decays)
    exponentially, i.e. where a line explains log ||eta|| (R^2 >= 0.8); else the run is
    bounded (King's law saturates it: a limit cycle, or an irregular oscillation) and its
    largest ||eta|| over the second half is marked."""
    fit = GrowthFit().update(t, norm).fit()  # the summary's method (its growth_rate), on the rows drawn
    rate, offset, explained = fit if fit is not None else (0.0, 0.0, 0.0)
    if explained >= GrowthFit.EXPONENTIAL:
        ax.semilogy(t, np.exp(offset + rate * t), color="tab:orange", lw=0.8, ls="--",
                    label=f"fit exp(σt), σ = {rate:.3f}")
        return
    late = t >= t[0] + (t[-1] - t[0]) / 2
    ax.axhline(norm[late].max(), color="tab:orange", lw=0.8, ls="--",
               label=f"bounded: max ‖η‖ = {norm[late].max():.3g} for t ≥ {t[late][0]:g}")


def plot_run(result, out_dir: Path, atomic: Callable | None = None, fmt: str = "png", dpi: int = 120,
             part: tuple[int, int] = (0, 1)) -> list[Path]:
    """<name>_modes, and with a controller <name>_actuators, <name>_gains, <name>_d_hat
    (in ``fmt``: png, pdf or svg), each captioned with the run's scenario, step, plant
    variant and algorithm. ``part`` = (i, n): only the i-th of n parts of them (for n
    processes drawing a run together), the four dealt in order, in runs of about equal
    length (n = 2: the modes and the actuators, then the gains and d̂; each figure takes
    about as long to draw, the modes' two axes a little longer); n = 1: all."""
    index, parts = part
    if not 0 <= index < parts:
        raise ValueError(f"part must be (i, n) with 0 <= i < n, got {part!r}")

    def mine(figure: int) -> bool:  # figure 0 is the modes, 1-3 the controller's: the
        # parts' files one after the other are all of them, in order
        return index == figure * parts // 4

    files = []
    plant, controller = result.roles.get("plant"), result.roles.get("controller")
    if mine(0) and plant is not None and result.columns(f"{plant}.eta"):
        files.append(_modes(result, plant, out_dir, atomic, fmt, dpi))
    if controller is None:
        return files
    for figure, panel in enumerate(_controller_panels(result, controller), start=1):
        if mine(figure):
            files.append(_controller_figure(result, *panel, out_dir, atomic, fmt, dpi))
    return files


def _controller_panels(result, controller: str) -> tuple[tuple[str, dict, str, str], ...]:
    """(file suffix, the columns by label, y label, title) of the controller's figures."""
    rows = result.rows
    return (
        ("actuators", {c.split(".", 1)[1]: rows[c] for c in result.columns(f"{controller}.actuator")},
         "actuator command uₖ [-]", "actuator commands (held over each step)"),
        ("gains", {k: rows[f"{controller}.{k}"] for k in ("k1", "k2") if f"{controller}.{k}" in rows.dtype.names},
         "gain [-]", "learnt gains"),
        ("d_hat", {c.split(".", 1)[1]: rows[c] for c in result.columns(f"{controller}.d_hat")},
         "disturbance dⱼ (applied), estimate d\u0302ⱼ [-]", "disturbance estimates"),
    )


def _controller_figure(result, suffix: str, columns: dict, ylabel: str, what: str, out_dir: Path, atomic,
                       fmt: str, dpi: int) -> Path:
    fig, ax = _figure(result)
    _lines(ax, result.rows["time"], columns, ylabel, what, drawstyle="steps-pre")  # sampled, held over each step
    _event_windows(ax, result)
    if suffix == "d_hat":
        _true_disturbance(ax, result, result.rows["time"])
    if ax.get_legend_handles_labels()[0]:
        _legend(ax)
    return _save(fig, out_dir / f"{result.name}_{suffix}.{fmt}", atomic, fmt, dpi)


def _true_disturbance(ax, result, t: np.ndarray) -> None:
    """The disturbance the plant received, against d_hat: per mode, the scenario's events
    on ``plant.disturbance`` (every mode) or ``plant.disturbance[j]`` (one), 0 elsewhere."""
    plant, controller = result.roles.get("plant"), result.roles.get("controller")
    n = len(result.columns(f"{controller}.d_hat"))
    if plant is None or n == 0:
        return
    applied = np.zeros((n, len(t)))
    for ev in result.settings.get("events") or []:
        modes = _disturbed_modes(ev["set"], f"{plant}.disturbance", n)
        end = ev["ends_at"] if ev.get("ends_at") is not None else np.inf
        during = (t >= ev["acts_at"]) & (t < end)
        for j, value in zip(modes, _per_mode(ev["value"], len(modes)), strict=True):
            if _is_number(value):  # "nan"/"inf" (as the JSON holds them) are not drawn
                applied[j] = np.where(during, float(value), applied[j])
    if not applied.any():
        ax.axhline(0.0, color="k", lw=1.0, ls="--", label="dⱼ = 0 (applied)", zorder=1)
        return
    if all(np.array_equal(applied[0], row) for row in applied):  # one line, not n on top of each other
        ax.step(t, applied[0], where="post", color="k", lw=1.0, ls="--", label="dⱼ (applied, every mode)")
        return
    colors = [line.get_color() for line in ax.get_lines()]
    for j in range(n):
        ax.step(t, applied[j], where="post", color=colors[j] if j < len(colors) else "k", lw=1.0, ls="--",
                label=f"d{str(j + 1).translate(_SUBSCRIPT)} (applied)")


def _disturbed_modes(target: str, disturbance: str, n: int) -> list[int]:
    """The modes (0-based) an event on ``target`` sets: all for the array, one for an element."""
    from ...fmi_adapter.names import element_index

    if target == disturbance:
        return list(range(n))
    index = element_index(target)
    return [index - 1] if index and target.startswith(f"{disturbance}[") and index <= n else []


def _per_mode(value, count: int) -> list:
    """An event's value for each of ``count`` modes: a list as it is, a scalar for all."""
    values = value if isinstance(value, list) else [value] * count
    return [float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in values]


def plot_comparison(results: Sequence, path: Path, atomic: Callable | None = None, fmt: str = "png",
                    dpi: int = 120) -> Path:
    """||eta(t)|| / ||eta(0)|| of several runs on a log scale, each run's 1 % settling time
    marked and its timed events shaded; the settings the runs share in the caption."""
    fig, ax = plt.subplots(figsize=(9, 4.8), constrained_layout=True)
    for level, text in ((1e-2, "1 %"), (1e-3, "0.1 %")):
        ax.axhline(level, color="grey", lw=0.6, ls="--")
        ax.text(0, level, text, va="bottom", fontsize="small", color="grey")
    runs, windows, lowest = [], [], []
    norms = [(r, norm) for r in results if (norm := state_norm(r)) is not None]
    for (r, norm), marker in zip(norms, _MARKERS * len(results), strict=False):
        t = r.rows["time"]
        settled = _settled(r, t, norm, 1e-2)
        label = r.name + (f": 1 % at t = {settled:.3g}" if np.isfinite(settled) else ": not settled to 1 %")
        # a marker of its own (open, at the settling time on the 1 % line): two runs that
        # settle at nearly the same time stay told apart
        [line] = ax.semilogy(t, norm / norm[0], lw=1.0, marker=marker, markevery=[], mfc="none", label=label)
        lowest.append(line)
        if np.isfinite(settled):
            ax.plot([settled], [1e-2], marker, ms=7, mfc="none", mew=1.3, color=line.get_color())
        runs.append(line)
        windows += _windows(ax, r, line.get_color())
    if lowest:  # one range for every run; no curve runs off the bottom
        bottom = _log_limits(ax, np.concatenate([line.get_ydata() for line in lowest]), 1.0, 1e-3)
        for line in lowest:
            y = np.asarray(line.get_ydata(), dtype=float)
            line.set_ydata(np.where(y < bottom, np.nan, y))
    clipped = any(np.isnan(line.get_ydata()).any() for line in lowest)
    if norms:
        _log_ticks(ax.yaxis)
    ax.set_xlabel("time t [-]")
    ax.set_ylabel("‖η(t)‖ / ‖η(0)‖" + (f" (not drawn below {_power_text(LOG_FLOOR)})" if clipped else ""))
    ax.set_title("Closed loop: modal amplitude of every run")
    ax.grid(True, which="both", alpha=0.3)
    # the runs in their order, then the shaded windows
    ax.legend(handles=runs + windows, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)
    fig.suptitle(_shared_caption(results), fontsize="small", color="0.3")  # as the per-run figures
    return _save(fig, path, atomic, fmt, dpi)


_MARKERS = ["o", "s", "^", "D", "v", "P", "X", "<", ">"]


def _windows(ax, result, color) -> list:
    """Shade a run's timed events in its colour; the handles of those with a number."""
    handles = []
    t = result.rows["time"]
    for ev in result.settings.get("events") or []:
        end = ev["ends_at"] if ev.get("ends_at") is not None else t[-1]
        span = ax.axvspan(ev["acts_at"], end, color=color, alpha=0.12, lw=0)
        if _is_number(ev["value"]):
            span.set_label(f"{result.name}: {ev['set']} = {ev['value']:g} on [{ev['acts_at']:g}, {end:g})")
            handles.append(span)
    return handles


def _shared_caption(results: Sequence) -> str:
    """The settings every run shares (step, plant variant, algorithm), or each run's."""
    parts = []
    for key, text in (("step", "h = {}"), ("plant_variant", "plant {}"), ("algorithm", "{}")):
        values = {r.settings.get(key) for r in results}
        if len(values) == 1 and None not in values:
            parts.append(text.format(f"{next(iter(values)):g}" if key == "step" else next(iter(values))))
        else:
            parts.append(text.format("per run") if key != "algorithm" else "algorithm per run")
    return ", ".join(parts) + "; dashed: 1 % and 0.1 % of ‖η(0)‖; markers: 1 % settling times"


def _is_number(x) -> bool:
    return isinstance(x, float) and np.isfinite(x)


_STUDY_LABELS = {
    "step": "communication step h [-]",
    "stop_time": "stop time [-]",
    "algorithm": "algorithm",
    "plant_variant": "plant",
    "controller_model": "controller",
    "spectral_radius": "spectral radius ρ of the coupled step [-]",
    "disturbance": "disturbance amplitude d [-]",
    "controller.mass_scale": "mass factor s of the nominal model [-]",
    "plant.tau": "time delay τ [-]",
    "plant.x_f": "heater position x_f [-]",
    "settling_time_1pct": "settling time to 1 % [-]",
    "settling_time_0.1pct": "settling time to 0.1 % [-]",
    "peak_abs_actuator": "peak |u| [-]",
    "final_k1": "final k₁ [-]",
    "final_k2": "final k₂ [-]",
    "eta_norm_final": "final ‖η‖ [-]",
    "wall_time_s": "wall time [s]",
}
"""How a study's keys and metrics read on an axis (others as they are written)."""


def study_label(key: str) -> str:
    return _STUDY_LABELS.get(key, key)


def plot_study_map(rows: list[dict], x: str, y: str, value: str, path: Path, facet: str | None = None,
                   atomic: Callable | None = None, caption: str = "") -> Path:
    """A stability map: one marker per run at (x, y), coloured by ``value`` (e.g. the
    settling time), crossed where the run did not converge; one panel per ``facet``.
    ``caption``: what the study is (sweep.study_caption)."""
    groups = sorted({r.get(facet) for r in rows}, key=str) if facet else [None]
    fig, axes = plt.subplots(1, len(groups), figsize=(5.5 * len(groups), 4.5), constrained_layout=True,
                             squeeze=False)
    finite = [r[value] for r in rows if _is_number(r.get(value))]
    vmin, vmax = (min(finite), max(finite)) if finite else (0.0, 1.0)
    colours: dict[str, Any] = {"cmap": "viridis", "vmin": vmin, "vmax": vmax}
    if value == "spectral_radius" and vmin < 1.0 < vmax:  # stable blue, unstable red, white at rho = 1
        colours = {"cmap": "coolwarm", "norm": TwoSlopeNorm(vcenter=1.0, vmin=vmin, vmax=vmax)}
    scatter = None
    for ax, group in zip(axes[0], groups, strict=True):
        mine = [r for r in rows if facet is None or r.get(facet) == group]
        good = [r for r in mine if _is_number(r.get(value))]
        bad = [r for r in mine if not _is_number(r.get(value))]
        if good:
            scatter = ax.scatter([r[x] for r in good], [r[y] for r in good], c=[r[value] for r in good],
                                 s=60, **colours)
        if bad:
            ax.scatter([r[x] for r in bad], [r[y] for r in bad], marker="x", color="red", s=50,
                       label="not converged / failed")
        ax.set_xlabel(study_label(x))
        ax.set_ylabel(study_label(y))
        xs = [r[x] for r in mine if isinstance(r.get(x), float)]
        if xs and len(xs) == len(mine) and min(xs) > 0 and max(xs) / min(xs) > 10:
            ax.set_xscale("log")  # e.g. communication steps over decades
            _log_ticks(ax.xaxis)
        ax.set_title(f"{study_label(facet)}: {group}" if facet else study_label(value))
        ax.grid(True, alpha=0.3)
    if scatter is not None:
        fig.colorbar(scatter, ax=axes[0].tolist(), label=study_label(value))
    legend = next((a.get_legend_handles_labels() for a in axes[0] if a.get_legend_handles_labels()[0]), None)
    if legend:  # below the panels, where it covers no point
        fig.legend(*legend, loc="outside lower center", fontsize="small", frameon=False)
    _suptitle(fig, caption)
    return _save(fig, path, atomic)


def plot_study_histogram(rows: list[dict], value: str, path: Path, atomic: Callable | None = None,
                         caption: str = "") -> Path:
    """The distribution of ``value`` over the runs (e.g. Monte Carlo settling times);
    ``caption``: what the study is."""
    values = [r[value] for r in rows if _is_number(r.get(value))]
    failed = len(rows) - len(values)
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    if values:
        ax.hist(values, bins=min(30, max(5, len(values) // 5)), color="tab:blue", alpha=0.8)
    ax.set_xlabel(study_label(value))
    ax.set_ylabel("runs")
    ax.set_title(f"{len(values)} runs" + (f"; {failed} did not converge or failed" if failed else ""))
    ax.grid(True, alpha=0.3)
    _suptitle(fig, caption)
    return _save(fig, path, atomic)


COMPARISON_PANELS = (
    ("converged", None, "converged to 0.1 %\n[fraction of runs]", "linear"),
    ("settling_median", "settling_p90", "0.1 % settling\ntime [-]", "linear"),
    ("peak_median", "peak_p90", "peak |u| [-]", "log"),  # a diverging loop's peak is orders above
    ("largest_step", None, "largest converging\nstep h [-]", "linear"),
)
"""The comparison's panels: (bar, its 90th-percentile whisker or None, axis label, scale)."""


def plot_study_comparison(result: dict, path: Path, atomic: Callable | None = None, caption: str = "") -> Path:
    """One panel per figure of merit (orchestration/comparison.py's entries), the group's
    values (the controllers) side by side within each combination of the ``by`` keys:
    bars are medians where a whisker marks the 90th percentile."""
    group, by, entries = result["group"], result["by"], result["entries"]
    members = list(dict.fromkeys(e[group] for e in entries))
    clusters = list(dict.fromkeys(tuple(e[k] for k in by) for e in entries))
    panels = [p for p in COMPARISON_PANELS if any(e.get(p[0]) is not None for e in entries)]
    size = (max(7.0, 0.6 * len(clusters) * len(members) + 2), 2.2 * len(panels) + 1)
    fig, axes = plt.subplots(len(panels), 1, figsize=size, sharex=True, squeeze=False, constrained_layout=True)
    width = 0.8 / len(members)
    for ax, (bar, whisker, label, scale) in zip(axes[:, 0], panels, strict=True):
        ax.set_yscale(scale)
        for i, member in enumerate(members):
            at = {tuple(e[k] for k in by): e for e in entries if e[group] == member}
            x = np.arange(len(clusters)) + (i - (len(members) - 1) / 2) * width
            values = [at[c].get(bar) if c in at else None for c in clusters]
            heights = [np.nan if v is None else v for v in values]
            ax.bar(x, heights, width * 0.9, color=f"C{i}", label=str(member))
            if whisker is not None:
                tops = [np.nan if c not in at or at[c].get(whisker) is None else at[c][whisker] for c in clusters]
                ax.plot(x, tops, "_", color="black", markersize=12, markeredgewidth=2,
                        label="90th percentile" if i == 0 else None)
            for xi, v in zip(x, values, strict=True):
                if v is None:  # no run to measure (none settled): say so where the bar would be
                    ax.text(xi, 0.02, "none", ha="center", va="bottom", fontsize="x-small", rotation=90,
                            transform=ax.get_xaxis_transform())
        ax.set_ylabel(label, fontsize="small")
        ax.grid(True, axis="y", alpha=0.3)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if any(p[1] for p in panels):
        more = [h for ax in axes[:, 0] for h, t in zip(*ax.get_legend_handles_labels(), strict=True)
                if t == "90th percentile"][:1]
        handles, labels = handles + more, labels + ["90th percentile"] * len(more)
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), fontsize="small")
    axes[-1, 0].set_xticks(np.arange(len(clusters)),
                           [", ".join(f"h = {v:g}" if k == "step" else f"{v:g}" if isinstance(v, float) else f"{v}"
                                      for k, v in zip(by, c, strict=True)) for c in clusters], fontsize="small")
    _suptitle(fig, caption)
    return _save(fig, path, atomic)


def plot_csv(rows: np.ndarray, variables: Sequence[str], path: Path, title: str, fmt: str = "png", dpi: int = 120,
             atomic: Callable | None = None, skip_constant: bool = False) -> Path:
    """Variables of any result (fmpy's, libcosim's, fmusim's, this project's) over time,
    one panel per variable name (arrays ``x[i]`` share the panel of ``x``); with
    ``skip_constant``, variables that never change are named in the title instead.

    ``rows``: a structured array with a ``time`` field (fmpy.util.read_csv's result)."""
    from ...fmi_adapter.names import element_index

    def base(name: str) -> str:
        return name[: name.rindex("[")] if element_index(name) else name

    panels: dict[str, list[str]] = {}
    for name in variables:
        panels.setdefault(base(name), []).append(name)
    constant = {}
    if skip_constant:  # a flat line takes a panel and says one number: the title says it
        constant = {p: rows[n[0]][0] for p, n in panels.items() if all(np.all(rows[c] == rows[c][0]) for c in n)}
        panels = {p: n for p, n in panels.items() if p not in constant} or panels
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.2 + 1.8 * len(panels)), sharex=True, squeeze=False,
                             constrained_layout=True)
    for ax, (panel, names) in zip(axes[:, 0], panels.items(), strict=True):
        for name in names:
            ax.plot(rows["time"], rows[name].astype(float), lw=1.0, label=name)
        ax.set_title(panel, loc="left", fontsize="small")  # a title, not a y-label: long names fit
        ax.grid(True, alpha=0.3)
        if len(names) > 1:
            _legend(ax)
    axes[-1, 0].set_xlabel("time")
    shown = {p: v for p, v in constant.items() if p not in panels}
    note = ("\nconstant: " + ", ".join(f"{p} = {float(v):g}" for p, v in shown.items())) if shown else ""
    fig.suptitle(title + note, fontsize="small")
    return _save(fig, path, atomic, fmt, dpi)


def plot_stability(maps: Sequence, path: Path, atomic: Callable | None = None, fmt: str = "png",
                   dpi: int = 120) -> Path:
    """ρ(h), the spectral radius of the linearised step map over the communication step,
    one line per run (stability_analysis.py), with ρ = 1 and each run's largest stable
    step marked."""
    fig, ax = plt.subplots(figsize=(8, 4.8), constrained_layout=True)
    ax.axhline(1.0, color="tab:red", lw=0.8, label="ρ = 1: a perturbation neither grows nor decays")
    for m, marker in zip(maps, _MARKERS * len(maps), strict=False):
        [line] = ax.plot(m.steps, m.spectral_radius, marker=marker, mfc="none", lw=1.0, label=f"{m.run}: ρ(h)")
        limit = m.largest_stable_step
        if limit is not None:
            ax.axvline(limit, color=line.get_color(), lw=0.8, ls="--",
                       label=f"{m.run}: largest stable step {limit:.4g}")
    ax.set_xscale("log")
    _log_ticks(ax.xaxis)
    ax.set_xlabel("communication step h [-]")
    ax.set_ylabel("spectral radius ρ of the step map [-]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)
    ax.set_title("Stability of the coupled step")
    fig.suptitle(f"scenario {maps[0].scenario}, linearised about the state at t = {maps[0].linearised_at:g}"
                 if maps else "", fontsize="small", color="0.3")
    return _save(fig, path, atomic, fmt, dpi)
