"""A run with an output folder streams its rows (orchestration/results.py, ResultStream):
the CSV written as they come, the summary's figures computed on the way, only the rows
the figures need kept. Checked against the same run held in memory and written by fmpy's
own CSV writer (the same header, every value read back to the same double), and against
every row for the figures' envelope."""
from __future__ import annotations

import json

import numpy as np
import pytest
from fmpy.util import write_csv
from helpers.fmu_helpers import same_csv_table

from rijke_cosim.orchestration import results
from rijke_cosim.orchestration.config.scenario import load_scenario
from rijke_cosim.orchestration.cosim.observers import STREAM_BLOCK
from rijke_cosim.orchestration.results import numeric
from rijke_cosim.orchestration.rijke.summary import summarize
from rijke_cosim.orchestration.run import run, run_cosimulation


@pytest.fixture(scope="module")
def case1(build):
    build("RijkePlant"), build("LearningController")
    return load_scenario("case1").with_overrides(stop_time=60.0)  # 6001 rows: two blocks and a part


@pytest.fixture(scope="module")
def in_memory(case1, fmu_dir):
    return run_cosimulation(case1, fmu_dir=fmu_dir)


@pytest.mark.parametrize("mode", ["cosimulation", "monolithic"])
def test_a_streamed_csv_is_what_fmpys_writer_writes_of_the_whole_run(case1, fmu_dir, tmp_path, mode):
    [streamed] = run(case1, tmp_path / "out", mode=mode, fmu_dir=fmu_dir, plots=False)
    if mode == "cosimulation":
        whole = run_cosimulation(case1, fmu_dir=fmu_dir)
    else:
        from rijke_cosim.orchestration.rijke.monolithic import run_monolithic

        whole = run_monolithic(case1)
    write_csv(str(tmp_path / "fmpy.csv"), numeric(whole.rows))
    assert same_csv_table(tmp_path / "out" / "case1.csv", tmp_path / "fmpy.csv")
    assert len(whole.rows) == 6001 > STREAM_BLOCK  # more than one block went through the stream
    assert streamed.rows.tolist() == whole.rows.tolist()  # short enough to keep every row
    assert streamed.figures is None


def test_a_long_run_keeps_its_figures_envelope_and_computes_its_summary_on_the_way(
        case1, fmu_dir, in_memory, tmp_path, monkeypatch):
    """As a run past KEEP_ALL_ROWS does (made small here): the CSV still has every row,
    the summary's figures of merit are those of every row, and the kept rows hold each
    column's smallest and largest value of every bucket, ||eta|| included."""
    monkeypatch.setattr(results, "KEEP_ALL_ROWS", 100)
    monkeypatch.setattr(results, "FIGURE_BUCKETS", 40)
    [streamed] = run(case1, tmp_path, fmu_dir=fmu_dir, plots=False)
    whole = in_memory.rows
    write_csv(str(tmp_path / "fmpy.csv"), numeric(whole))
    assert same_csv_table(tmp_path / "case1.csv", tmp_path / "fmpy.csv")

    summary = json.loads((tmp_path / "case1.json").read_text())
    expected = summarize(in_memory)
    for key in ("settling_time_1pct", "settling_time_0.1pct", "peak_abs_actuator", "final_k1", "final_k2",
                "final_d_hat", "eta_norm_initial", "eta_norm_final", "converged_0.1pct", "stability_condition_met",
                "time_reached"):
        assert summary[key] == expected[key], key

    kept = streamed.rows
    assert len(kept) < len(whole) / 2 and kept["time"][0] == 0.0 and kept["time"][-1] == whole["time"][-1]
    bucket = int(np.ceil(len(whole) / 40))
    names = [n for n in whole.dtype.names if n != "time"]
    norm = np.linalg.norm(np.column_stack([whole[f"plant.eta[{j}]"] for j in (1, 2)]), axis=1)
    kept_norm = np.linalg.norm(np.column_stack([kept[f"plant.eta[{j}]"] for j in (1, 2)]), axis=1)
    for b in range(0, len(whole), bucket):
        inside = (kept["time"] >= whole["time"][b]) & (kept["time"] <= whole["time"][min(b + bucket, len(whole)) - 1])
        for name in names:
            segment = whole[name][b:b + bucket].astype(float)
            assert kept[name][inside].astype(float).max() == segment.max(), (name, b)
            assert kept[name][inside].astype(float).min() == segment.min(), (name, b)
        assert kept_norm[inside].max() == norm[b:b + bucket].max()
    # every kept row is a row of the run, unchanged
    index = {t: i for i, t in enumerate(whole["time"].tolist())}
    assert all(kept[i].tolist() == whole[index[t]].tolist() for i, t in enumerate(kept["time"].tolist()))


def test_a_streaming_recorder_holds_one_block_whatever_the_run(case1, fmu_dir, tmp_path, monkeypatch):
    """The memory bound: the recorder's matrix is STREAM_BLOCK rows however long the run."""
    from rijke_cosim.orchestration.cosim import observers

    sizes = []
    original = observers.Recorder.flush

    def flush(self):
        sizes.append(len(self.times))
        original(self)

    monkeypatch.setattr(observers.Recorder, "flush", flush)
    run(case1, tmp_path, fmu_dir=fmu_dir, plots=False)
    assert sizes and set(sizes) == {STREAM_BLOCK}
