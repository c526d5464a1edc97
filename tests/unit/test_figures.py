"""What the figures show, read from the matplotlib objects before they are saved: the
applied disturbance against d_hat, a growth rate only for a growing run, a log axis that
ends at round-off, the legends beside or below the data, constant columns named."""
import matplotlib.colors
import numpy as np
import pytest
from helpers.results import closed_loop

from rijke_cosim.orchestration.cosim.result import RunResult
from rijke_cosim.orchestration.rijke import plots


@pytest.fixture
def figures(monkeypatch, tmp_path):
    """The figures the plot functions would save, kept open to be read, closed after."""
    kept = []
    monkeypatch.setattr(plots, "_save", lambda fig, path, *args, **kwargs: kept.append(fig) or path)
    yield kept
    for fig in kept:
        plots.plt.close(fig)


def lines_by_label(fig):
    return {line.get_label(): line for ax in fig.axes for line in ax.get_lines()}


def test_the_applied_disturbance_is_drawn_for_every_mode_or_each(figures, tmp_path):
    t = np.arange(0, 20, 0.1)
    pulse = {"set": "plant.disturbance[2]", "value": 10.0, "acts_at": 10.0, "ends_at": 11.0}
    plots.plot_run(closed_loop(t, np.exp(-t), [pulse]), tmp_path)
    d_hat = figures[-1]
    drawn = lines_by_label(d_hat)
    assert "d₂ (applied)" in drawn and "d₁ (applied)" in drawn
    applied = drawn["d₂ (applied)"].get_ydata()
    assert applied[(t >= 10) & (t < 11)].tolist() == [10.0] * 10 and applied[t >= 11].max() == 0.0
    figures.clear()
    plots.plot_run(closed_loop(t, np.exp(-t)), tmp_path)  # no event: d = 0 is what was applied
    assert "dⱼ = 0 (applied)" in lines_by_label(figures[-1])
    figures.clear()
    every = {"set": "plant.disturbance", "value": 3, "acts_at": 10.0, "ends_at": 11.0}
    plots.plot_run(closed_loop(t, np.exp(-t), [every]), tmp_path)
    assert "dⱼ (applied, every mode)" in lines_by_label(figures[-1])


def test_a_growth_rate_is_fitted_to_growth_only(figures, tmp_path):
    t = np.arange(0, 50, 0.01)
    growing = RunResult("g", "open", closed_loop(t, np.exp(0.2 * t) * (1.5 + np.cos(3 * t))).rows,
                        roles={"plant": "plant"}, settings={"step": 0.01})
    plots.plot_run(growing, tmp_path)
    [fit] = [label for label in lines_by_label(figures[-1]) if "σ" in label]
    assert float(fit.rsplit("=", 1)[1]) == pytest.approx(0.2, abs=0.01)
    cycle = RunResult("c", "open", closed_loop(t, 4 * np.sin(3 * t) + np.cos(7 * t)).rows,
                      roles={"plant": "plant"}, settings={"step": 0.01})
    plots.plot_run(cycle, tmp_path)
    labels = list(lines_by_label(figures[-1]))
    assert not any("σ" in label for label in labels) and any(label.startswith("bounded") for label in labels)


def test_a_norm_that_underflows_keeps_a_readable_log_axis(figures, tmp_path):
    t = np.arange(0, 2000, 0.5)
    plots.plot_run(closed_loop(t, np.exp(-2 * t)), tmp_path)  # exactly 0 from t ~ 370 on
    norm_axis = figures[0].axes[1]
    low, high = norm_axis.get_ylim()
    assert low == pytest.approx(1e-6 * 1.118, rel=0.01) and high == pytest.approx(2 * 1.118, rel=0.01)


def norm_axis_of_last_run(figures):
    return [ax for fig in figures for ax in fig.axes if ax.get_ylabel() == "‖η‖ [-]"][-1]


def drawn_below(ax) -> list[str]:
    """The lines of ``ax`` with a drawn (finite) point below its bottom limit (lines whose
    heights are in data units: not the vertical markers, which span the axes)."""
    low = ax.get_ylim()[0]
    return [line.get_label() for line in ax.get_lines()
            if line.get_transform().contains_branch_seperately(ax.transData)[1]
            and np.any(np.asarray(line.get_ydata(), dtype=float) < low)]


def test_log_panels_span_the_meaningful_range_and_no_curve_leaves_them(figures, tmp_path):
    """A settled run's ‖η‖ decays to round-off: the panel ends six decades below ‖η(0)‖
    (three below the 0.1 % criterion), the curve is not drawn below it and says so; a run
    that stays above is drawn whole, the panel reaching below the criteria."""
    t = np.arange(0, 50, 0.01)
    settled = closed_loop(t, np.exp(-0.8 * t))  # 1e-17 of its start at the end
    plots.plot_run(settled, tmp_path)
    ax = norm_axis_of_last_run(figures)
    norm0 = np.hypot(1.0, 0.5)
    assert ax.get_ylim()[0] == pytest.approx(1e-6 * norm0)
    assert drawn_below(ax) == []
    [label] = [line.get_label() for line in ax.get_lines() if line.get_label().startswith("‖η‖")]
    assert label == "‖η‖ (not drawn below 10⁻⁶ ‖η(0)‖)"
    slow = closed_loop(t, np.exp(-0.05 * t))  # 0.08 of its start at the end
    plots.plot_run(slow, tmp_path)
    ax = norm_axis_of_last_run(figures)
    assert ax.get_ylim()[0] == pytest.approx(norm0 * 1e-3 / 2)  # the 0.1 % line shows
    assert "‖η‖" in [line.get_label() for line in ax.get_lines()] and drawn_below(ax) == []
    plots.plot_comparison([settled, slow], tmp_path / "comparison.png")
    ax = figures[-1].axes[0]
    assert ax.get_ylim()[0] == pytest.approx(1e-6) and drawn_below(ax) == []
    assert "not drawn below 10⁻⁶" in ax.get_ylabel()


SUPERSCRIPT = dict(zip("⁻⁰¹²³⁴⁵⁶⁷⁸⁹", "-0123456789", strict=True))


def test_log_ticks_and_symbols_are_plain_text_that_reads_as_the_values(figures, tmp_path):
    # no mathtext anywhere (its parser was a third of the figures' time): each labelled
    # tick of the log axis reads back as its own value, written 10⁻ⁿ or m×10⁻ⁿ
    t = np.arange(0, 60, 0.1)
    plots.plot_run(closed_loop(t, np.exp(-t)), tmp_path)
    norm_axis = figures[0].axes[1]
    figures[0].canvas.draw()
    labelled = [(tick.get_loc(), tick.label1.get_text()) for tick in norm_axis.yaxis.get_major_ticks()
                if tick.label1.get_text()]
    assert len(labelled) >= 5
    for value, text in labelled:
        mantissa, _, power = text.partition("10")
        exponent = int("".join(SUPERSCRIPT[c] for c in power))
        assert float(mantissa.rstrip("×") or 1) * 10.0 ** exponent == pytest.approx(value, rel=1e-9), text
    texts = [text.get_text() for fig in figures for text in fig.findobj(plots.matplotlib.text.Text)]
    assert not any("$" in text for text in texts)
    labels = {label for fig in figures for label in lines_by_label(fig)}
    assert {"η₁", "η₂", "k₁", "k₂", "u₁", "d\u0302₁"} <= labels and any(label.startswith("‖η‖") for label in labels)


def test_the_comparison_lists_runs_first_and_marks_each_with_its_own_marker(figures, tmp_path):
    t = np.arange(0, 20, 0.1)
    pulse = {"set": "plant.disturbance", "value": 10.0, "acts_at": 10.0, "ends_at": 11.0}
    runs = [closed_loop(t, np.exp(-t)), closed_loop(t, np.exp(-0.95 * t), [pulse]), closed_loop(t, np.exp(-0.9 * t))]
    for i, r in enumerate(runs):
        r.name = f"run{i}"
    plots.plot_comparison(runs, tmp_path / "c.png")
    [ax] = figures[-1].axes
    labels = [text.get_text() for text in ax.get_legend().get_texts()]
    assert [label.split(":")[0] for label in labels] == ["run0", "run1", "run2", "run1"]  # the window last
    markers = [line.get_marker() for line in ax.get_lines() if line.get_label().startswith("run")]
    assert len(set(markers)) == 3


def test_a_study_map_keeps_its_legend_off_the_points_and_names_its_axes(figures, tmp_path):
    rows = [{"step": h, "controller.mass_scale": s, "settling_time_0.1pct": 10.0 if h < 0.1 else None}
            for h in (0.01, 0.05, 0.2) for s in (0.75, 1.25)]
    plots.plot_study_map(rows, "step", "controller.mass_scale", "settling_time_0.1pct", tmp_path / "m.png")
    fig = figures[-1]
    ax = fig.axes[0]
    assert ax.get_legend() is None and fig.legends  # the legend is the figure's, outside the panel
    assert ax.get_xlabel() == "communication step h [-]"
    assert ax.get_ylabel() == "mass factor s of the nominal model [-]"
    fig.canvas.draw()  # steps over decades: a log axis, labelled 10⁻² and 10⁻¹ in plain text
    labels = [tick.label1.get_text() for tick in ax.xaxis.get_major_ticks() if tick.label1.get_text()]
    assert ax.get_xscale() == "log" and {"10⁻²", "10⁻¹"} <= set(labels), labels


def test_the_default_plot_names_constant_columns_instead_of_drawing_them(figures, tmp_path):
    t = np.arange(0, 5, 0.5)
    rows = np.zeros(len(t), dtype=[("time", float), ("a.x", float), ("a.flag", float)])
    rows["time"], rows["a.x"], rows["a.flag"] = t, np.sin(t), 1.0
    plots.plot_csv(rows, ["a.x", "a.flag"], tmp_path / "p.png", "r.csv", skip_constant=True)
    fig = figures[-1]
    assert len(fig.axes) == 1 and fig.axes[0].get_title(loc="left") == "a.x"
    assert "constant: a.flag = 1" in fig._suptitle.get_text()
    plots.plot_csv(rows, ["a.x", "a.flag"], tmp_path / "p.png", "r.csv")  # asked for: drawn
    assert len(figures[-1].axes) == 2


def figure_named(figures, title: str):
    [fig] = [f for f in figures if any(ax.get_title() == title for ax in f.axes)]
    return fig


def test_a_sampled_controllers_outputs_are_drawn_as_held_over_each_step(figures, tmp_path):
    t = np.arange(0, 5, 0.1)
    plots.plot_run(closed_loop(t, np.exp(-t)), tmp_path)
    for title in ("actuator commands (held over each step)", "learnt gains", "disturbance estimates"):
        estimates = [line for ax in figure_named(figures, title).axes for line in ax.get_lines()
                     if "applied" not in line.get_label()]
        assert estimates and all(line.get_drawstyle() == "steps-pre" for line in estimates), title
    modes = figure_named(figures, "modes")
    assert all(line.get_drawstyle() == "default" for line in modes.axes[0].get_lines())  # a continuous state


def test_the_norm_panel_names_its_thresholds_marks_settling_apart_from_the_modes_and_shades_events(figures,
                                                                                                   tmp_path):
    t = np.arange(0, 20, 0.1)
    pulse = {"set": "plant.disturbance", "value": 10.0, "acts_at": 10.0, "ends_at": 11.0}
    plots.plot_run(closed_loop(t, np.exp(-t), [pulse]), tmp_path)
    top, bottom = figure_named(figures, "modes").axes
    labels = bottom.get_legend_handles_labels()[1]
    assert "1 % of ‖η(0)‖" in labels and "0.1 % of ‖η(0)‖" in labels
    colour = matplotlib.colors.to_hex
    mode_colours = {colour(line.get_color()) for line in top.get_lines()}
    marks = [line for line in bottom.get_lines() if line.get_label().startswith("settled to")]
    assert len(marks) == 2 and not {colour(m.get_color()) for m in marks} & mode_colours
    for ax in (top, bottom):  # the event's window shaded in both panels, in the legend once
        assert [p for p in ax.patches if p.get_x() == 10.0 and p.get_width() == pytest.approx(1.0)]
    assert sum("event on" in label for ax in (top, bottom) for label in ax.get_legend_handles_labels()[1]) == 1


def test_a_diverged_run_draws_its_limit_and_no_offset_on_its_axes(figures, tmp_path):
    t = np.arange(0, 10, 0.1)
    result = closed_loop(t, 1e6 + np.exp(2 * t))
    result.status, result.settings["max_state_norm"] = "diverged", 1e6
    plots.plot_run(result, tmp_path)
    bottom = figure_named(figures, "modes").axes[1]
    [limit] = [line for line in bottom.get_lines() if "max_state_norm" in line.get_label()]
    assert limit.get_ydata()[0] == 1e6
    for fig in figures:
        for ax in fig.axes:
            if ax.get_yscale() == "linear":
                assert ax.yaxis.get_major_formatter().get_useOffset() is False


def inside_the_canvas(fig, artist) -> bool:
    fig.canvas.draw()
    box = artist.get_window_extent()
    return box.x0 >= 0 and box.x1 <= fig.bbox.x1 and box.y1 <= fig.bbox.y1


def test_a_runs_captions_say_the_controllers_settings_its_start_and_its_disturbance(figures, tmp_path):
    t = np.arange(0, 20, 0.1)
    pulse = {"set": "plant.disturbance", "value": 10.0, "acts_at": 10.0, "ends_at": 11.0}
    result = closed_loop(t, np.exp(-t), [pulse])
    result.settings["parameters"] = {"controller": {"alpha1": 2.3, "mass_scale": 1.25, "u_max": 40.0}}
    result.settings["shared"] = {"k2d": 1.9}
    plots.plot_run(result, tmp_path)
    assert len(figures) == 4
    for fig in figures:
        caption = fig._suptitle.get_text()
        for part in ("k1d = 1.1", "k2d = 1.9", "α₁ = 2.3", "α₂ = 1.2", "α_d = 1.5", "s = 1.25", "k(0) = (1, 1)",
                     "|u| ≤ 40", "η(0) = (1, 0.5)", "disturbance = 10.0 on [10, 11)"):
            assert part in caption.replace("\n", " "), (part, caption)
        assert inside_the_canvas(fig, fig._suptitle)


def test_a_long_caption_is_wrapped_inside_the_canvas(figures, tmp_path):
    t = np.arange(0, 5, 0.1)
    events = [{"set": f"plant.disturbance[{j}]", "value": 1.0 * j, "acts_at": 1.0 + j, "ends_at": 1.5 + j}
              for j in (1, 2)] * 4
    plots.plot_run(closed_loop(t, np.exp(-t), events), tmp_path)
    for fig in figures:
        assert "\n" in fig._suptitle.get_text() and inside_the_canvas(fig, fig._suptitle)


def test_a_studys_figures_say_what_the_study_is(tmp_path, figures):
    rows = [{"step": 0.01, "controller.mass_scale": s, "settling_time_0.1pct": 9.0 + s} for s in (0.8, 1.0, 1.2)]
    caption = "study small: 3 runs of scenario case1, a grid over step, controller.mass_scale"
    plots.plot_study_map(rows, "step", "controller.mass_scale", "settling_time_0.1pct", tmp_path / "m.png",
                         caption=caption)
    plots.plot_study_histogram(rows, "settling_time_0.1pct", tmp_path / "h.png", caption=caption)
    for fig in figures:
        assert fig._suptitle.get_text().replace("\n", " ") == caption and inside_the_canvas(fig, fig._suptitle)


@pytest.mark.parametrize("peak", [1.0, 4e4, 9.9e5])  # up to the width matplotlib's formatter writes in full
def test_every_label_of_a_runs_figures_is_inside_the_canvas_and_their_axes_line_up(figures, tmp_path, peak):
    t = np.arange(0, 50, 0.1)
    result = closed_loop(t, -peak * np.exp(0.2 * (t - 50)) * np.cos(3 * t))
    plots.plot_run(result, tmp_path)
    lefts, rights = set(), set()
    for fig in figures:
        for ax in fig.axes:
            assert inside_the_canvas(fig, ax.yaxis.label), ax.get_ylabel()
            for label in ax.get_yticklabels():
                assert label.get_window_extent().x0 >= 0, label.get_text()
            lefts.add(round(ax.get_position().x0, 9))
            rights.add(round(ax.get_position().x1, 9))
    assert len(lefts) == len(rights) == 1  # every figure's time axis spans the same width
