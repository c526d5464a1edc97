"""Bad scenario files and options through the CLI, in a subprocess: exit 2, one line on
stderr that names the file and the key and says what is allowed, no traceback, and
nothing written outside the temporary folder."""
from __future__ import annotations

import json
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # the command line in subprocesses

EXE = Path(sys.executable).with_name("rijke-cosim")


def cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(EXE), *args], cwd=cwd, capture_output=True, text=True, timeout=600)


def refused(proc: subprocess.CompletedProcess, *expected: str) -> None:
    assert proc.returncode == 2, proc.stderr + proc.stdout
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for part in expected:
        assert part in lines[0], lines[0]


def files_under(folder: Path) -> set[Path]:
    return {p.relative_to(folder) for p in folder.rglob("*")}


@pytest.fixture
def sandbox(tmp_path, fmu_dir):
    """A working folder inside a folder that must stay empty: nothing may be written
    outside the working folder."""
    work = tmp_path / "work"
    work.mkdir()
    yield work
    outside = {p for p in files_under(tmp_path) if p.parts[0] != "work"}
    assert not outside, f"written outside the working folder: {sorted(outside)}"


def scenario_file(folder: Path, text: str, name: str = "bad.toml") -> Path:
    path = folder / name
    path.write_text(f'extends = "case1"\n{text}\n')
    return path


@pytest.mark.parametrize("text, expected", [
    ('name = "x"\n[experiment]\nstep = "0.01"', ["bad.toml", "experiment.step", "must be a number, got '0.01'"]),
    ('name = "x"\n[experiment]\nstop_time = "50"', ["experiment.stop_time", "must be a number"]),
    ('name = "x"\n[[events]]\ntime = 1.0\nset = "plant.disturbance"', ["events[0].value", "is required"]),
    ('name = "x"\n[[runs]]\nset = {}', ["runs[0].name", "is required"]),
    ('name = "x"\n[components]\nextra = "RijkePlant"', ["components.extra", "must be a table"]),
    ('name = "x"\n[[connections]]\nby_name = ["plant"]', ["connections[0].by_name", "at least 2"]),
    ('name = "x"\n[experiment]\nstepp = 0.01', ["experiment.stepp", "is not a known key"]),
])
def test_types_and_missing_keys_are_named(sandbox, text, expected):
    refused(cli("run", str(scenario_file(sandbox, text)), "--out", "out", cwd=sandbox), *expected)


@pytest.mark.parametrize("text, expected", [
    ('name = "x"\n[[events]]\ntime = 60.0\nset = "plant.disturbance"\nvalue = 1.0',
     ["events[0]", "time = 60.0 lies outside the run [0.0, 50.0)"]),
    ('name = "x"\n[[events]]\ntime = -5.0\nuntil = -1.0\nset = "plant.disturbance"\nvalue = 1.0',
     ["events[0]", "time = -5.0 lies outside"]),
    ('name = "x"\n[[events]]\ntime = 10.0\nuntil = 9.0\nset = "plant.disturbance"\nvalue = 1.0',
     ["events[0]", "until = 9.0 must lie after time = 10.0"]),
    ('name = "x"\n[experiment]\noutput_interval = 100.0', ["output_interval = 100.0 is longer than the horizon"]),
    ('name = "x"\n[experiment]\nstep = 0.03\nstop_time = 30.0\nevent_alignment = "exact"\n[[events]]\ntime = 10.0\n'
     'until = 11.0\nset = "plant.disturbance"\nvalue = 1.0', ["time = 10.0 is no communication point of step = 0.03"]),
])
def test_values_that_would_do_nothing_or_mislead_are_refused(sandbox, text, expected):
    refused(cli("run", str(scenario_file(sandbox, text)), "--out", "out", cwd=sandbox), *expected)


def test_an_event_between_communication_points_is_warned_and_reported(sandbox):
    proc = cli("run", "case2", "--step", "0.03", "--stop-time", "12", "--out", "out", cwd=sandbox)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("WARNING") == 1 and "asked for [10, 11) acts [10.02, 11.01)" in proc.stderr
    [event] = json.loads((sandbox / "out" / "case2.json").read_text())["events"]
    assert event["time"] == 10.0 and event["acts_at"] == pytest.approx(10.02)
    assert event["until"] == 11.0 and event["ends_at"] == pytest.approx(11.01)


@pytest.mark.parametrize("text, expected", [
    ('name = "../../x"', ["name must be a name matching", "'../../x'"]),
    ('name = "/tmp/abs"', ["name must be a name matching"]),
    ('name = "x"\n[[runs]]\nname = "../escape"', ["runs[0].name must be a name matching"]),
    ('name = "x"\n[components."../../evil"]\nmodel = "RijkePlant"', ["components key '../../evil'"]),
    ('name = ".."', ["name must be a name matching"]),
])
def test_names_are_names_not_paths(sandbox, text, expected):
    refused(cli("run", str(scenario_file(sandbox, text)), "--out", "out", cwd=sandbox), *expected)
    refused(cli("export-ssp", str(scenario_file(sandbox, text)), "-o", "x.ssp", cwd=sandbox), *expected)
    assert not (sandbox / "out").exists() and not (sandbox / "x.ssp").exists()


def test_result_files_get_the_umask_mode(sandbox):
    proc = subprocess.run(f"umask 022 && {EXE} run case1 --stop-time 1 --out out", shell=True, cwd=sandbox,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    for path in (sandbox / "out").iterdir():
        assert stat.S_IMODE(path.stat().st_mode) == 0o644, path


def test_export_ssp_refuses_what_it_cannot_write_whole(sandbox):
    refused(cli("export-ssp", "case3", "-o", "case3.ssp", cwd=sandbox), "has 2 runs (case3_s1.25, case3_s0.75)",
            "--run NAME")
    refused(cli("export-ssp", "case3", "--run", "nope", "-o", "case3.ssp", cwd=sandbox), "has no run 'nope'")
    (sandbox / "folder").mkdir()
    refused(cli("export-ssp", "case1", "-o", "folder", cwd=sandbox), "is a folder")
    refused(cli("export-ssp", "case2", "-o", "case2.ssp", cwd=sandbox), "timed events")
    assert files_under(sandbox) == {Path("folder")}  # no .partial, no temporary file left
    proc = cli("export-ssp", "case3", "--run", "case3_s0.75", "-o", "case3.ssp", cwd=sandbox)
    assert proc.returncode == 0 and stat.S_IMODE((sandbox / "case3.ssp").stat().st_mode) & 0o044


def test_a_second_run_into_the_same_out_is_refused(sandbox):
    assert cli("build", cwd=sandbox).returncode == 0  # where runs look: the first run starts stepping at once
    first = subprocess.Popen([str(EXE), "run", "case1", "--stop-time", "20000", "--out", "out"], cwd=sandbox,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 60
        while not (sandbox / "out" / ".rijke-cosim.lock").exists() and time.time() < deadline:
            time.sleep(0.1)
        time.sleep(1.0)  # past the FMU build and loading: the first run is stepping
        refused(cli("run", "case1", "--stop-time", "1", "--out", "out", cwd=sandbox), "is in use by another")
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=120)
    assert first.returncode == 130
    summary = json.loads((sandbox / "out" / "case1.json").read_text())
    assert summary["status"] == "interrupted"  # the first run's results, not the refused one's


def test_a_run_that_fails_says_so_on_stderr(sandbox):
    proc = cli("run", "case1", "--set", "controller.alpha1=1e308", "--stop-time", "5", "--out", "out", cwd=sandbox)
    assert proc.returncode == 1 and proc.stderr.startswith("rijke-cosim: case1: ")
    assert json.loads((sandbox / "out" / "case1.json").read_text())["complete"] is False


def test_extends_loops_are_named_shortly(sandbox):
    (sandbox / "a").mkdir()
    (sandbox / "b").mkdir()
    (sandbox / "a" / "one.toml").write_text('extends = "../b/two.toml"\nname = "one"\n')
    (sandbox / "b" / "two.toml").write_text('extends = "../a/one.toml"\nname = "two"\n')
    proc = cli("run", str(sandbox / "a" / "one.toml"), "--out", "out", cwd=sandbox)
    refused(proc, "'extends' loops back to one.toml")
    assert len(proc.stderr) < 400


@pytest.mark.parametrize("setting, expected", [
    ("controller.mass_scale=abc", "controller.mass_scale (Real parameter) takes a number, not 'abc'"),
    ("plant.heat_release=3", "plant.heat_release (String parameter) takes a string, not 3"),
    ("plant.noise_seed=1.5", "plant.noise_seed (Integer parameter) takes an integer, not 1.5"),
    ("controller.nope=1", "controller has no variable 'nope'"),
    ("nobody.x=1", "unknown component 'nobody'"),
])
def test_set_overrides_of_the_wrong_type_are_named(sandbox, setting, expected):
    refused(cli("run", "case1", "--stop-time", "1", "--set", setting, "--out", "out", cwd=sandbox), expected)


@pytest.mark.parametrize(
    "text, expected",
    [
        (
            'name = "s"\nscenario = "case1"\n[grid]\n"plant.nope" = [1.0]',
            ["run grid-00000", "plant has no variable 'nope'"],
        ),
        ('name = "s"\nscenario = "case1"\n[grid]\nstep = []', ["grid.step", "at least 1 item"]),
        (
            'name = "s"\nscenario = "case1"\n[monte_carlo]\nsamples = "10"\nseed = 1\n[monte_carlo.parameters]\n'
            "step = { uniform = [0.01, 0.02] }",
            ["monte_carlo.samples must be a valid integer, got '10'"],
        ),
        ('name = "../s"\nscenario = "case1"\n[grid]\nstep = [0.01]', ["name must be a name matching"]),
        ('name = "s"\nscenario = "case1"\n[grid]\nstep = [0.01, -1.0]', ["step must be finite and > 0"]),
        # checked whole before a run: a plot of a key the study does not vary, of no column
        ('name = "s"\nscenario = "case1"\n[grid]\nstep = [0.01]\n[[plots]]\nkind = "map"\nx = "step"\n'
         'y = "controller.mass_scale"\nvalue = "final_k1"',
         ["study.toml: plots[1].y = 'controller.mass_scale' is not a key the study varies; its keys: step"]),
        ('name = "s"\nscenario = "case1"\n[grid]\nstep = [0.01]\n[[plots]]\nkind = "histogram"\nvalue = "k9"',
         ["plots[1].value = 'k9' is no column of the table; the metrics: status"]),
        # a scenario of several runs: the study must give what they differ in
        ('name = "s"\nscenario = "case3"\n[grid]\nstep = [0.01]',
         ["scenario case3 has 2 runs", "which differ in controller.mass_scale", "give controller.mass_scale in"]),
    ],
)
def test_bad_studies_do_not_start(sandbox, text, expected):
    study = sandbox / "study.toml"
    study.write_text(text + "\n")
    refused(cli("sweep", str(study), "--out", "out", cwd=sandbox), *expected)
    assert not (sandbox / "out").exists()
