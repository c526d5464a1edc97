"""The FMUs in a host that is not a Python process, with an empty environment: the
project's small C master (native_host/fmi_host.c) co-simulates plant and controller, and
the FMUs' binary must start Python by itself, agree with `rijke-cosim run`, and let the
process exit cleanly every time."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys

import fmpy
import numpy as np
import pytest
from fmpy import extract
from helpers.c_host import EMPTY_ENVIRONMENT, host_script, rows_of, run_host

from rijke_cosim.orchestration.config.choices import CONTROLLER_MODELS, MODEL_NAMES
from rijke_cosim.orchestration.config.scenario import load_scenario
from rijke_cosim.orchestration.run import run
from rijke_cosim.plant import DuctSimulation, default_initial_eta, duct_parameters

STEPS = 1000


def case1_with(controller: str, tmp_path_factory) -> tuple:
    """case1 with the ``controller`` model: this project's run of it, the C host's script
    for the same FMUs, and the columns the script prints."""
    scenario = load_scenario("case1").with_overrides(stop_time=STEPS * 0.01, controller_model=controller)
    fmu_dir = tmp_path_factory.mktemp("fmus")
    [reference] = run(scenario, fmu_dir=fmu_dir)
    script, columns = host_script(scenario, fmu_dir, tmp_path_factory.mktemp("unzip"), STEPS)
    return reference, script, columns


@pytest.fixture(scope="module")
def case1(tmp_path_factory, pair_host):
    return case1_with("LearningController", tmp_path_factory)


@pytest.fixture(scope="module", params=CONTROLLER_MODELS)
def case1_each_controller(request, tmp_path_factory, pair_host):
    return case1_with(request.param, tmp_path_factory)


def test_c_host_co_simulates_case1_like_the_project(pair_host, case1_each_controller):
    reference, script, columns = case1_each_controller
    for attempt in range(10):
        proc = run_host(pair_host, script)
        assert proc.returncode == 0, f"run {attempt}: exit {proc.returncode}\n{proc.stderr[-2000:]}"
        rows = rows_of(proc)
        assert rows.shape == (STEPS + 1, len(columns) + 1)
        np.testing.assert_allclose(rows[:, 0], reference.rows["time"], rtol=0, atol=1e-12)
        for i, column in enumerate(columns):
            np.testing.assert_allclose(rows[:, i + 1], reference.rows[column], rtol=0, atol=1e-12, err_msg=column)


def test_two_plants_of_different_variants_in_one_c_process(pair_host, plant_fmu, tmp_path):
    md = fmpy.read_model_description(str(plant_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    lines = []
    for name, variant in (("expanded", "expanded"), ("kings", "kings_law")):
        folder = extract(str(plant_fmu), str(tmp_path / name))
        lines += [f"fmu {name} {folder} RijkePlant {md.guid}", f"string {name} {vr['heat_release']} {variant}",
                  f"output {name} {vr['eta[1]']}"]
    lines += ["step expanded kings", "run 2000 0.01"]
    proc = run_host(pair_host, "\n".join(lines) + "\n")
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = rows_of(proc)

    for column, variant in ((1, "expanded"), (2, "kings_law")):  # the library, stepped alike: bit for bit
        sim = DuctSimulation(duct_parameters(2, heat_release=variant), default_initial_eta(2))
        expected = [sim.eta[0]]
        for _ in range(2000):
            sim.step(0.01, np.zeros(2))
            expected.append(sim.eta[0])
        np.testing.assert_array_equal(rows[:, column], expected, err_msg=variant)
    assert np.max(np.abs(rows[:, 1] - rows[:, 2])) > 0.1  # two models, not one seen twice


def test_valgrind_finds_no_invalid_access_in_the_fmu_binaries(pair_host, case1, tmp_path):
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.skip("valgrind is not installed (Debian package valgrind; .ci/run installs it)")
    _, script, _ = case1
    script = script.replace(f"run {STEPS} ", "run 20 ")
    log = tmp_path / "valgrind.log"
    proc = subprocess.run(
        [valgrind, "--error-exitcode=99", f"--log-file={log}", "--errors-for-leak-kinds=none",
         "--suppressions=/dev/null", str(pair_host)],
        input=script, env={**EMPTY_ENVIRONMENT, "PYTHONMALLOC": "malloc"}, capture_output=True, text=True,
        timeout=900)
    report = log.read_text()
    assert proc.returncode in (0, 99), proc.stderr[-2000:]
    blocks = re.split(r"\n==\d+== *\n", report)
    ours = [block for block in blocks if "Invalid read" in block or "Invalid write" in block]
    in_fmu_binaries = [b for b in ours if any(f"{m}.so" in b for m in MODEL_NAMES)
                       or "pythonfmu-export.so" in b]
    assert not in_fmu_binaries, "\n".join(in_fmu_binaries)[:4000]
    summary = re.search(r"ERROR SUMMARY: .*", report)
    assert summary, report[-2000:]
    print(summary.group(0))


@pytest.mark.parametrize("model", MODEL_NAMES)
def test_eight_threads_create_and_step_instances_at_once(threaded_host, build, model, tmp_path):
    """As a parallel master uses an FMU: 8 instances created at the same moment from 8
    threads, then stepped at once, empty environment, 20 runs: every instance starts, every
    run exits 0, and every instance ends where one instance alone does."""
    fmu = build(model)
    md = fmpy.read_model_description(str(fmu))
    folder = extract(str(fmu), str(tmp_path / "unzipped"))
    outputs = [str(v.valueReference) for v in md.modelVariables if v.causality == "output" and v.type == "Real"]

    def host_run(threads: int) -> list[str]:
        proc = subprocess.run([str(threaded_host), folder, md.coSimulation.modelIdentifier, md.guid, str(threads),
                               "100", "0.01", *outputs], env=EMPTY_ENVIRONMENT, capture_output=True, text=True,
                              timeout=300)
        assert proc.returncode == 0, f"{threads} threads: exit {proc.returncode}\n{proc.stderr[-2000:]}"
        return proc.stdout.splitlines()

    [alone] = host_run(1)
    for attempt in range(20):
        lines = host_run(8)
        assert lines == [alone] * 8, f"run {attempt}"


@pytest.mark.parametrize("model", MODEL_NAMES)
def test_folders_whose_uri_needs_escaping_work_in_fmpy_and_a_c_host(threaded_host, build, model, tmp_path):
    """Unpacked under a non-ASCII name, a '%' and a space, the FMU runs from there in fmpy
    (which passes a percent-encoded file URI) and in the C host (which encodes it too):
    the same numbers as from a plain folder, never a crash."""
    fmu = build(model)
    md = fmpy.read_model_description(str(fmu))
    outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    refs = [str(v.valueReference) for v in md.modelVariables if v.name in outputs]
    code = ("import sys, fmpy; r = fmpy.simulate_fmu(sys.argv[1], stop_time=1.0, output_interval=0.01); "
            f"print(repr([float(r[n][-1]) for n in {outputs!r}]))")
    seen = {}
    for name in ("plain", "ünïcode", "pct%41", "with space"):
        folder = extract(str(fmu), str(tmp_path / name / "unzipped"))
        python = subprocess.run([sys.executable, "-c", code, folder], capture_output=True, text=True, timeout=300)
        assert python.returncode == 0, f"{name}: fmpy exit {python.returncode}\n{python.stderr[-2000:]}"
        c_host = subprocess.run([str(threaded_host), folder, md.coSimulation.modelIdentifier, md.guid, "1", "100",
                                 "0.01", *refs], env=EMPTY_ENVIRONMENT, capture_output=True, text=True, timeout=300)
        assert c_host.returncode == 0, f"{name}: C host exit {c_host.returncode}\n{c_host.stderr[-2000:]}"
        seen[name] = (python.stdout.strip(), c_host.stdout.strip())
    assert len(set(seen.values())) == 1, seen
