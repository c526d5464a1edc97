"""The shipped study controller_comparison: its design (every grid point with the same
Monte Carlo draws), and a reduced run of it through ``rijke-cosim sweep`` whose
comparison agrees with the table it summarises (recounted here with the statistics
module) and with ``rijke-cosim max-step`` on the same scenarios."""
from __future__ import annotations

import csv
import json
import statistics

import pytest

from rijke_cosim.orchestration.cli import main
from rijke_cosim.orchestration.config.scenario import load_scenario, read_toml
from rijke_cosim.orchestration.config.study import StudyError, load_study, parse_study
from rijke_cosim.orchestration.cosim.errors import CosimError
from rijke_cosim.orchestration.studies import largest_converging_step


def cli(capsys, *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def shipped() -> dict:
    return read_toml(load_study("controller_comparison").source, CosimError)


def test_every_grid_point_gets_the_same_draws():
    study = load_study("controller_comparison")
    assert len(study.runs) == 3 * 2 * 2 * 100 and study.design == "grid x monte_carlo"
    sampled = set(study.sampled)
    draws: dict[tuple, list] = {}
    for _, values in study.runs:
        point = tuple(v for k, v in values.items() if k not in sampled)
        draws.setdefault(point, []).append({k: values[k] for k in sampled})
    assert len(draws) == 12 and all(d == next(iter(draws.values())) for d in draws.values())
    assert {v["controller_model"] for _, v in study.runs} == {"LearningController", "FixedGainController",
                                                              "LqrController"}


def test_a_study_naming_an_unknown_controller_lists_the_available_ones(capsys, tmp_path, fmu_dir):
    path = tmp_path / "bad.toml"
    path.write_text('name = "bad"\nscenario = "case2"\n[grid]\ncontroller_model = ["LearningController", '
                    '"PidController"]\n')
    code, _, err = cli(capsys, "sweep", str(path), "--out", str(tmp_path / "out"), "--fmu-dir", str(fmu_dir))
    assert code == 2 and "PidController" in err and "LearningController, FixedGainController, LqrController" in err
    assert not (tmp_path / "out").exists()


def test_a_comparison_over_a_key_the_study_does_not_vary_is_refused():
    data = shipped()
    data["comparison"]["by"] = ["plant_variant", "plant.tau_typo"]
    with pytest.raises(StudyError, match="plant.tau_typo"):
        parse_study(data)


@pytest.mark.slow
def test_a_reduced_comparison_agrees_with_its_table_and_with_max_step(capsys, tmp_path, fmu_dir):
    data = shipped()
    lines = ['name = "reduced"', f'scenario = "{data["scenario"]}"', "set = { stop_time = 30.0 }", "[grid]"]
    lines += [f"{k} = {json.dumps(v)}" for k, v in data["grid"].items()]
    lines += ["[monte_carlo]", "samples = 2", "seed = 2025", "[monte_carlo.parameters]"]
    laws = data["monte_carlo"]["parameters"]
    lines += [f'"{k}" = {{ uniform = {json.dumps(v["uniform"])} }}' for k, v in laws.items()]
    lines += ["[comparison]", 'group = "controller_model"', 'by = ["plant_variant", "step"]']
    path = tmp_path / "reduced.toml"
    path.write_text("\n".join(lines) + "\n")
    code, out, err = cli(capsys, "sweep", str(path), "--out", str(tmp_path / "out"), "--fmu-dir", str(fmu_dir))
    assert code == 0, err
    result = json.loads((tmp_path / "out" / "reduced_comparison.json").read_text())
    assert (tmp_path / "out" / "reduced_comparison.png").stat().st_size > 10_000
    assert "| LqrController |" in (tmp_path / "out" / "reduced_comparison.md").read_text()
    with open(tmp_path / "out" / "reduced.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(result["entries"]) == 12 and len(rows) == 24
    limits: dict[tuple, float | None] = {}
    for entry in result["entries"]:
        mine = [r for r in rows if r["controller_model"] == entry["controller_model"]
                and r["plant_variant"] == entry["plant_variant"] and float(r["step"]) == entry["step"]]
        settled = [float(r["settling_time_0.1pct"]) for r in mine if r["converged_0.1pct"] == "True"]
        peaks = [float(r["peak_abs_actuator"]) for r in mine if r["status"] == "complete"]
        assert entry["runs"] == len(mine) == 2 and entry["converged"] == len(settled) / 2
        assert entry["settling_median"] == (pytest.approx(statistics.median(settled), rel=1e-11) if settled else None)
        assert entry["peak_median"] == (pytest.approx(statistics.median(peaks), rel=1e-11) if peaks else None)
        key = (entry["controller_model"], entry["plant_variant"])
        if key not in limits:  # max-step's search on the study's base scenario, without the draws
            scenario = load_scenario("case2").with_overrides(stop_time=30.0, controller_model=key[0],
                                                             plant_variant=key[1])
            [limit] = largest_converging_step(scenario, fmu_dir)
            limits[key] = limit.largest_step
        assert entry["largest_step"] == limits[key]
    assert any(step is not None for step in limits.values())
