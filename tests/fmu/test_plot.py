"""`rijke-cosim plot`: figures from a result CSV of any FMI tool (here fmpy's own writer
and this project's), in PNG, PDF or SVG."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import fmpy
import matplotlib.image
import numpy as np
import pytest

pytestmark = pytest.mark.slow  # the command line in subprocesses

EXE = Path(sys.executable).with_name("rijke-cosim")


def plot(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(EXE), "plot", *args], cwd=cwd, capture_output=True, text=True, timeout=120)


def test_plot_of_an_fmpy_result_in_each_format(plant_fmu, tmp_path):
    result = fmpy.simulate_fmu(str(plant_fmu), stop_time=5.0, output_interval=0.01)
    fmpy.util.write_csv(str(tmp_path / "plant.csv"), result)
    proc = plot("plant.csv", "--variables", "eta", "acoustic_energy", "--dpi", "100", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    image = matplotlib.image.imread(tmp_path / "plant.png")
    assert image.shape[0] > 300 and image.shape[1] == 800  # 8 in at 100 dpi
    assert np.ptp(image) > 0.5  # not blank
    for fmt, magic in (("pdf", b"%PDF"), ("svg", b"<?xml")):
        proc = plot("plant.csv", "--format", fmt, "-o", f"figure.{fmt}", cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        assert (tmp_path / f"figure.{fmt}").read_bytes().startswith(magic)


def test_plot_reads_fmpys_csv_of_an_fmi3_fmu_whose_arrays_share_a_cell(build, tmp_path):
    from rijke_cosim.orchestration.results import read_result_csv

    result = fmpy.simulate_fmu(str(build("RijkePlant", fmi_version="3.0")), stop_time=1.0, output_interval=0.01)
    fmpy.util.write_csv(str(tmp_path / "plant3.csv"), result)
    assert '"pressure"' in (tmp_path / "plant3.csv").read_text().splitlines()[0]  # one column, four values a cell
    rows = read_result_csv(tmp_path / "plant3.csv")
    for j in range(4):
        np.testing.assert_allclose(rows[f"pressure[{j + 1}]"], result["pressure"][:, j], rtol=1e-15)
    proc = plot("plant3.csv", "--variables", "pressure", "eta", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    (tmp_path / "torn.csv").write_text('"time","x"\n0,1 2\n1,3\n')
    proc = plot("torn.csv", cwd=tmp_path)
    assert proc.returncode == 2 and "line 3: an array has another number of values than on line 2" in proc.stderr


def test_plot_reads_the_booleans_fmpys_writer_puts_as_true_false(tmp_path):
    rows = np.array([(0.0, 1.5, True), (0.5, -2.0, False), (1.0, 0.25, True)],
                    dtype=[("time", float), ("x", float), ("held", bool)])
    fmpy.util.write_csv(str(tmp_path / "b.csv"), rows)
    assert "True" in (tmp_path / "b.csv").read_text()  # fmpy's own reader refuses this file
    proc = plot("b.csv", "--format", "svg", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    labels = re.findall(r">([^<>]+)</text>", (tmp_path / "b.svg").read_text())
    assert "x" in labels and "held" in labels  # one panel each, the Boolean as 0/1


def test_plot_names_a_missing_column_or_an_unreadable_file(tmp_path):
    (tmp_path / "r.csv").write_text('"time","x[1]","x[2]"\n0,1,2\n1,2,3\n')
    proc = plot("r.csv", "--variables", "y", cwd=tmp_path)
    assert (
        proc.returncode == 2
        and proc.stderr.strip() == "rijke-cosim: error: r.csv has no column 'y'; its columns: x[1], x[2]"
    )
    (tmp_path / "bad.csv").write_text("not a result\n")
    proc = plot("bad.csv", cwd=tmp_path)
    assert proc.returncode == 2 and "cannot read it as a result CSV" in proc.stderr and "Traceback" not in proc.stderr
    proc = plot("r.csv", cwd=tmp_path)  # every column by default
    assert proc.returncode == 0 and (tmp_path / "r.png").is_file()


def test_a_variable_is_found_without_its_component_when_only_one_has_it(tmp_path):
    many = ", ".join(f'"a.z{i}"' for i in range(20))
    (tmp_path / "r.csv").write_text(f'"time","plant.eta[1]","plant.eta[2]","a.k","b.k",{many}\n'
                                    f'0,1,2,3,4,{",".join("0" * 20)}\n1,2,3,4,5,{",".join("1" * 20)}\n')
    proc = plot("r.csv", "--variables", "eta", "-o", "eta.png", cwd=tmp_path)
    assert proc.returncode == 0 and (tmp_path / "eta.png").is_file(), proc.stderr
    proc = plot("r.csv", "--variables", "k", cwd=tmp_path)  # two components have k
    assert proc.returncode == 2 and "write one of a.k, b.k" in proc.stderr
    proc = plot("r.csv", "--variables", "nothing", cwd=tmp_path)  # every column named, none cut off
    assert proc.returncode == 2 and '"a.z19"'.strip('"') in proc.stderr and "..." not in proc.stderr


def reference_settling_by_run(scenario: str) -> dict[str, float]:
    """The 1 % settling time of each run of ``scenario`` in the monolithic reference (the
    library loop without FMI, which equals the co-simulation to rounding)."""
    from rijke_cosim.orchestration.config.scenario import load_scenario
    from rijke_cosim.orchestration.rijke.summary import summarize
    from rijke_cosim.orchestration.run import run

    return {r.name: summarize(r)["settling_time_1pct"] for r in run(load_scenario(scenario), mode="monolithic")}


def reference_settling(scenario: str) -> float:
    [settled] = reference_settling_by_run(scenario).values()
    return settled


def test_run_figures_are_captioned_and_mark_what_a_reader_needs(tmp_path, fmu_dir):
    """case2's figures say scenario, step, variant and algorithm, mark the settling times
    and show the applied disturbance against d_hat; the open loop's show the growth rate
    fitted to ||eta||, close to the eigenvalue's real part 0.2119 (tests/unit/test_growth_rates.py)."""
    exe = str(EXE)
    for scenario in ("case2", "open_loop"):
        proc = subprocess.run([exe, "run", scenario, "--format", "svg", "--out", str(tmp_path / scenario),
                               "--fmu-dir", str(fmu_dir)], capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
    modes = (tmp_path / "case2" / "case2_modes.svg").read_text()
    assert "scenario case2" in modes and "plant expanded" in modes and "gauss-seidel" in modes
    settled = reference_settling("case2")  # the monolithic reference's, not the co-simulation's own
    assert f"settled to 1 % at t = {settled:.2f}" in modes and "event on plant.disturbance" in modes
    d_hat = (tmp_path / "case2" / "case2_d_hat.svg").read_text()
    assert "(applied)" in d_hat
    growth = (tmp_path / "open_loop" / "open_loop_modes.svg").read_text()
    sigma = float(re.search(r"= (0\.\d+)", growth[growth.index("fit"):]).group(1))
    assert abs(sigma - 0.2119) < 0.01


def test_the_paper_comparison_names_each_run_its_settling_and_the_disturbance(tmp_path, fmu_dir):
    proc = subprocess.run([str(EXE), "paper", "--format", "svg", "--out", str(tmp_path), "--fmu-dir", str(fmu_dir)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    svg = (tmp_path / "comparison.svg").read_text()
    for scenario in ("case1", "case2", "case3", "case4"):  # the monolithic reference's settling times
        for run_name, settled in reference_settling_by_run(scenario).items():
            assert f"{run_name}: 1 % at t = {settled:.3g}" in svg, run_name
    assert "case2: plant.disturbance = 10 on [10, 11)" in svg
    assert "gauss-seidel" in svg and "plant expanded" in svg  # the settings the runs share
    assert (tmp_path / "case1_modes.svg").is_file() and not list(tmp_path.glob("*.png"))


def test_a_font_cache_another_process_holds_costs_no_message(tmp_path):
    """On a machine without matplotlib's font cache, processes that import it at once
    (the figure workers start together) may find its lock taken: matplotlib then says it
    could not save the cache, five lines on stderr that a refusal's one line was buried
    in. Held here on purpose, the figure is drawn and nothing is said."""
    import os

    from matplotlib.font_manager import FontManager

    cache = tmp_path / "matplotlib"  # MPLCONFIGDIR: its configuration and its cache
    cache.mkdir()
    (cache / f"fontlist-v{FontManager.__version__}.json.matplotlib-lock").touch()
    (tmp_path / "r.csv").write_text('"time","x[1]"\n0,1\n1,2\n')
    env = {**os.environ, "MPLCONFIGDIR": str(cache)}
    proc = subprocess.run([str(EXE), "plot", "r.csv"], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert (tmp_path / "r.png").is_file()
