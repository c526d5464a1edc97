"""``rijke-cosim stability``: the spectral radius ρ(h) of the linearised step map against
what runs measure. With the expanded plant and the fixed-gain controller (α = 0) the
sampled closed loop is linear and time-invariant, so ρ(h) is the asymptotic decay of
‖η‖ per step in a long run; a step where ρ < 1 converges given time, one where ρ > 1
diverges; the finite-difference offset does not matter over a decade and more; FMI 3.0
FMUs give what FMI 2.0 ones do; bad input is refused before any run."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from rijke_cosim import load_scenario
from rijke_cosim.orchestration.cosim.errors import RunError
from rijke_cosim.orchestration.run import run_cosimulation
from rijke_cosim.orchestration.stability_analysis import check_states, stability

FIXED_GAINS = {"controller.alpha1": 0.0, "controller.alpha2": 0.0, "controller.alpha_d": 0.0}
STEPS = [0.01, 0.05, 0.1, 0.2, 0.25]


@pytest.fixture(scope="module")
def fixed_gains():
    return load_scenario("case1").with_overrides(sets=FIXED_GAINS, stop_time=100.0)


@pytest.fixture(scope="module")
def fixed_map(fixed_gains, fmu_dir):
    [found] = stability(fixed_gains, STEPS + [0.3125, 0.4], fmu_dir)
    return found


def measured_decay_per_step(scenario, h: float, fmu_dir: Path, floor: float = 1e-13) -> float:
    """exp(slope h) of log ‖η‖ over the run's asymptotic decay (‖η‖ / ‖η(0)‖ in
    [floor, 1e-5]: past the transient, above round-off), fitted by least squares."""
    result = run_cosimulation(scenario.with_overrides(step=h), fmu_dir=fmu_dir)
    assert result.complete, result.error
    norm = np.linalg.norm(result.matrix("plant.eta"), axis=1)
    window = (norm / norm[0] < 1e-5) & (norm / norm[0] > floor)
    assert window.sum() > 100
    slope = np.polyfit(result.rows["time"][window], np.log(norm[window]), 1)[0]
    return float(np.exp(slope * h))


@pytest.mark.parametrize("h", STEPS)
def test_the_spectral_radius_is_the_measured_decay_per_step_of_a_long_run(fixed_gains, fixed_map, fmu_dir, h):
    rho = fixed_map.spectral_radius[fixed_map.steps.index(h)]
    assert abs(measured_decay_per_step(fixed_gains, h, fmu_dir) - rho) <= 1e-3


def test_where_rho_crosses_one_runs_go_from_converging_to_diverging(fixed_gains, fixed_map, fmu_dir):
    """ρ(0.3125) < 1 < ρ(0.4): the predicted largest stable step lies between, and runs
    agree: at 0.3125 a run converges to 0.1 % of ‖η(0)‖ (given 200 time units: it decays
    by ρ^(1/h) = 0.87 per time unit, too slowly for max-step's 50), at 0.4 it diverges
    (ρ = 1.05 per step: past max_state_norm within 200)."""
    radius = dict(zip(fixed_map.steps, fixed_map.spectral_radius, strict=True))
    assert radius[0.3125] < 1 < radius[0.4]
    assert 0.3125 < fixed_map.largest_stable_step < 0.4
    slow = run_cosimulation(fixed_gains.with_overrides(step=0.3125, stop_time=200.0), fmu_dir=fmu_dir)
    norm = np.linalg.norm(slow.matrix("plant.eta"), axis=1)
    assert slow.complete and norm[-1] < 1e-3 * norm[0]
    fast = run_cosimulation(fixed_gains.with_overrides(step=0.4, stop_time=200.0), fmu_dir=fmu_dir)
    assert fast.status == "diverged", fast.status


def test_the_offset_of_the_finite_differences_does_not_move_rho(fixed_gains, fixed_map, fmu_dir):
    steps = [0.01, 0.1, 0.4]
    for offset in (1e-7, 1e-5):
        [other] = stability(fixed_gains, steps, fmu_dir, relative_offset=offset)
        for h, rho in zip(steps, other.spectral_radius, strict=True):
            assert abs(rho - fixed_map.spectral_radius[fixed_map.steps.index(h)]) <= 1e-6, (offset, h)


def test_fmi3_fmus_give_the_spectral_radius_of_the_fmi2_ones(fixed_gains, fixed_map, fmu_dir):
    steps = [0.05, 0.4]
    [fmi3] = stability(fixed_gains.with_overrides(fmi_version="3.0"), steps, fmu_dir)
    for h, rho in zip(steps, fmi3.spectral_radius, strict=True):
        assert rho == pytest.approx(fixed_map.spectral_radius[fixed_map.steps.index(h)], abs=1e-9)


def test_the_command_writes_its_json_and_figure_and_refuses_bad_steps(fmu_dir, tmp_path):
    exe = str(Path(sys.executable).with_name("rijke-cosim"))
    out = tmp_path / "stability"
    done = subprocess.run([exe, "stability", "case1", "--steps", "0.05", "0.4", "--fmu-dir", str(fmu_dir), "--out",
                           str(out)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    data = json.loads((out / "stability.json").read_text())
    [run] = data["runs"]
    assert run["steps"] == [0.05, 0.4] and len(run["spectral_radius"]) == 2 and run["linearised_at"] == 50.0
    assert (out / "stability.png").is_file()
    for steps, message in ((["0.03"], "does not divide the horizon"), (["nan"], "finite and > 0"),
                           (["-0.1"], "finite and > 0")):
        refused = subprocess.run([exe, "stability", "case1", "--steps", *steps, "--out", str(tmp_path / "no")],
                                 capture_output=True, text=True, timeout=300)
        assert refused.returncode == 2 and message in refused.stderr and refused.stderr.count("\n") == 1, refused.stderr
        assert not (tmp_path / "no").exists()


def test_components_that_cannot_save_their_state_are_refused_by_name():
    description = SimpleNamespace(coSimulation=SimpleNamespace(canGetAndSetFMUstate=False))
    system = SimpleNamespace(models={"plant": SimpleNamespace(model_description=description)},
                             fmus={"plant": Path("Plain.fmu")}, connections=[object()])
    with pytest.raises(RunError, match="needs canGetAndSetFMUstate, which component plant"):
        check_states(system)


def test_a_scenario_whose_components_exchange_nothing_is_refused(fmu_dir):
    with pytest.raises(RunError, match="scenario open_loop connects no components"):
        stability(load_scenario("open_loop"), [0.01], fmu_dir)


def test_the_jacobi_step_map_is_measured_alike(fixed_gains, fmu_dir):
    """Jacobi exchanges after the steps: another step map (ρ(0.1) = 0.987, against
    Gauss-Seidel's 0.966), and again the decay a long run measures."""
    jacobi = fixed_gains.with_overrides(algorithm="jacobi")
    [found] = stability(jacobi, [0.01, 0.1], fmu_dir)
    for h, rho in zip(found.steps, found.spectral_radius, strict=True):
        assert abs(measured_decay_per_step(jacobi, h, fmu_dir) - rho) <= 1e-3, h


@pytest.mark.parametrize("variant", ["linear_delay", "kings_law"])
def test_a_delayed_plant_gives_the_measured_decay_too(fmu_dir, variant):
    """A plant that carries its delay's history in its state (τ spans 11 steps of 0.01):
    the step map is realised from the responses' tail, past what one window shows, and
    again ρ(h) is the decay a long run measures (the LQR: a linear law; King's law
    linearises, at rest, to the linear_delay plant, and its heat release keeps its
    digits at the run's small amplitudes). From the first window alone ρ(0.01) came out
    1.65 for this loop. Its dominant pair turns slowly (a period of 68 steps at 0.05): the
    decay is fitted over many periods, down to 1e-60 of ‖η(0)‖."""
    scenario = load_scenario("case1").with_overrides(controller_model="LqrController", plant_variant=variant,
                                                     stop_time=120.0)
    steps = [0.01, 0.02, 0.05]
    [found] = stability(scenario.with_overrides(stop_time=30.0), steps, fmu_dir)
    for h, rho in zip(steps, found.spectral_radius, strict=True):
        assert abs(measured_decay_per_step(scenario, h, fmu_dir, floor=1e-60) - rho) <= 1e-4, (h, rho)


@pytest.mark.parametrize("mass_scale", [0.75, 1.25])
def test_a_nonlinear_loop_not_quite_at_rest_gets_no_spurious_modes(fmu_dir, mass_scale):
    """The learning controller with a wrong nominal mass on the King's-law plant: at t = 50
    the loop still decays (and learns), so it responds as an LTI map to some digits only,
    below which the realisation at the round-off tolerance fitted spurious modes
    (ρ(0.01) = 1.011 for s = 0.75, a loop that converges). The tolerance is loosened until
    two windows agree: ρ(0.01) is then the decay per step a long run measures, within
    2·10⁻⁴, and ρ at 0.05 is ρ(0.01)⁵ within 10⁻³."""
    scenario = load_scenario("case1").with_overrides(plant_variant="kings_law",
                                                     sets={"controller.mass_scale": mass_scale})
    [found] = stability(scenario, [0.01, 0.05], fmu_dir)
    rho_01, rho_05 = found.spectral_radius
    result = run_cosimulation(scenario.with_overrides(stop_time=200.0), fmu_dir=fmu_dir)
    norm, t = np.linalg.norm(result.matrix("plant.eta"), axis=1), result.rows["time"]
    late = t >= 100.0
    measured = float(np.exp(np.polyfit(t[late], np.log(norm[late]), 1)[0] * 0.01))
    assert rho_01 < 1.0 and abs(rho_01 - measured) <= 2e-4, (rho_01, measured)
    assert abs(rho_05 - rho_01**5) <= 1e-3


def test_a_study_maps_the_spectral_radius_over_its_grid(fmu_dir, tmp_path):
    """A study with ``stability = true`` (the shipped stability_map, here two steps and
    one plant) gives each row ρ at its step, the same ρ the stability analysis gives for
    the scenario with the row's values; ρ < 1 where its run converged, > 1 at a step
    where it diverged; the map figure is drawn."""
    from rijke_cosim.orchestration.config.study import load_study, parse_study
    from rijke_cosim.orchestration.sweep import plot_study, read_table, run_study

    shipped = load_study("stability_map")
    assert shipped.stability and "spectral_radius" in [p["value"] for p in shipped.plots]
    study = parse_study({"name": "small", "scenario": "case1", "stability": True,
                         "grid": {"step": [0.01, 0.4]},
                         "plots": [{"kind": "map", "x": "step", "y": "step", "value": "spectral_radius"}]})
    rows = read_table(run_study(study, tmp_path / "out", workers=1, fmu_dir=fmu_dir))
    [direct] = stability(load_scenario("case1"), [0.01, 0.4], fmu_dir)
    by_step = {row["step"]: row for row in rows}
    for h, rho in zip([0.01, 0.4], direct.spectral_radius, strict=True):
        assert by_step[h]["spectral_radius"] == pytest.approx(rho, rel=1e-9)
    assert by_step[0.01]["converged_0.1pct"] is True and by_step[0.01]["spectral_radius"] < 1.0
    assert by_step[0.4]["converged_0.1pct"] is not True and by_step[0.4]["spectral_radius"] > 1.0
    [figure] = plot_study(study, tmp_path / "out" / "small.csv")
    assert figure.stat().st_size > 10_000
