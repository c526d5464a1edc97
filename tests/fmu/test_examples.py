"""The example scripts run end to end (their quick forms) and write what they say."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import paths

from rijke_cosim.orchestration.config.scenario import load_scenario
from rijke_cosim.orchestration.rijke.summary import summarize
from rijke_cosim.orchestration.run import run

pytestmark = pytest.mark.slow  # the examples end to end

EXAMPLES = paths.ROOT / "examples"


def run_example(script: str, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, str(EXAMPLES / script), *args], cwd=cwd, capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def test_paper_figures(tmp_path):
    run_example("paper_figures.py", "--out", "paper", "--stop-time", "12", cwd=tmp_path)
    out = tmp_path / "paper"
    for name in ("open_loop", "open_loop_kings_law", "case1", "case2", "case3_s1.25", "case3_s0.75", "case4"):
        assert (out / f"{name}.csv").is_file() and (out / f"{name}_modes.png").is_file(), name
    assert (out / "comparison.png").is_file()
    summary = json.loads((out / "paper_summary.json").read_text())
    assert [s["name"] for s in summary][:2] == ["open_loop", "open_loop_kings_law"] and len(summary) == 7
    # what it reports is what the monolithic reference (no FMI) computes for the same runs
    by_name = {s["name"]: s for s in summary}
    for scenario in ("case1", "case3", "case4"):
        for result in run(load_scenario(scenario).with_overrides(stop_time=12.0), mode="monolithic"):
            reference = summarize(result)
            for key in ("settling_time_1pct", "final_k1", "peak_abs_actuator"):
                got, expected = by_name[result.name][key], reference[key]
                assert got == expected if expected is None else got == pytest.approx(expected, rel=1e-9), \
                    (result.name, key, got, expected)


def test_step_limit_study(tmp_path):
    proc = run_example("step_limit_study.py", "--quick", "--workers", "1", "--out", "study", cwd=tmp_path)
    assert "case1, expanded: converges for every step tried up to h =" in proc.stdout
    assert "case1, kings_law:" in proc.stdout and "6 runs" in proc.stdout
    assert (tmp_path / "study" / "step_limit.csv").is_file() and (tmp_path / "study" / "step_limit_map1.png").is_file()
