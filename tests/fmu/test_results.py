"""Result files: the CSV that fmpy's own reader reads back, value for value."""
from __future__ import annotations

import numpy as np
from fmpy.util import read_csv

from rijke_cosim.orchestration.config.scenario import load_scenario
from rijke_cosim.orchestration.results import RunResult, write_results
from rijke_cosim.orchestration.run import run


def test_fmpy_reads_a_closed_loop_result_back(tmp_path, fmu_dir):
    [result] = run(load_scenario("case1").with_overrides(stop_time=0.5), out_dir=tmp_path, fmu_dir=fmu_dir)
    rows = read_csv(str(tmp_path / "case1.csv"))
    assert rows.dtype.names == result.rows.dtype.names
    for name in result.rows.dtype.names:
        expected = result.rows[name].astype(float)
        np.testing.assert_array_equal(rows[name].astype(float), expected, err_msg=name)
    assert set(rows["controller.stability_condition_met"].tolist()) == {1.0}
    assert rows["controller.held_commands"].tolist() == [0.0] * len(rows)


def test_booleans_and_integers_are_written_as_numbers(tmp_path):
    rows = np.zeros(2, dtype=[("time", float), ("a.flag", np.bool_), ("a.count", np.int32), ("a.x", float)])
    rows["time"], rows["a.flag"], rows["a.count"], rows["a.x"] = [0, 1], [True, False], [3, -2], [0.1, 1e300]
    write_results(RunResult("r", "s", rows), tmp_path, plots=False)
    lines = (tmp_path / "r.csv").read_text().splitlines()
    assert lines == ['"time","a.flag","a.count","a.x"', "0.0,1,3,0.1", "1.0,0,-2,1e+300"]
    back = read_csv(str(tmp_path / "r.csv"))
    assert back["a.flag"].tolist() == [1.0, 0.0] and back["a.count"].tolist() == [3.0, -2.0]
