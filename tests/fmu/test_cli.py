"""The command line: every error is one line and a non-zero exit; runs write their files."""
import gc
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from rijke_cosim.orchestration.cli import main


@pytest.fixture(autouse=True)
def in_a_temporary_folder(tmp_path, monkeypatch):
    """Commands without --out write to results/ in the current folder: the test's own."""
    monkeypatch.chdir(tmp_path)


def assert_nothing_left(folder: Path) -> None:
    """A refused command leaves no results folder and no lock file behind."""
    assert not (folder / "results").exists() and not list(folder.rglob(".rijke-cosim.lock"))


def cli(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(err, needle):
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("rijke-cosim: ") and needle in lines[0], err
    assert "Traceback" not in err


def write_scenario(tmp_path, text, name="custom"):
    path = tmp_path / f"{name}.toml"
    path.write_text(f'name = "{name}"\n' + text)
    return str(path)


BASE = """
[shared]
modes = 2
[components.plant]
model = "RijkePlant"
parameters = { heat_release = "expanded" }
[components.controller]
model = "LearningController"
[roles]
plant = "plant"
controller = "controller"
"""


@pytest.mark.parametrize(
    "args, needle",
    [
        (["run", "no_such_case"], "unknown scenario 'no_such_case'"),
        (["run", "case1", "--step", "0"], "step must be finite and > 0"),
        (["run", "case1", "--step", "-0.01"], "step must be finite and > 0"),
        (["run", "case1", "--step", "nan"], "step must be finite and > 0"),
        (["run", "case1", "--step", "80"], "larger than the horizon"),
        (["run", "case1", "--step", "0.03"], "does not divide the horizon"),
        (["run", "case1", "--set", "reactor.x_f=0.5"], "unknown component 'reactor'"),
        (["run", "case1", "--set", "plant.no_such_parameter=1"], "plant has no variable 'no_such_parameter'"),
        (["run", "case1", "--set", "plant.eta=1"], "plant.eta[1] is an output"),
        (["run", "case1", "--set", "x_f"], "write component.variable=value"),
        (["run", "case1", "--set", "shared.x_f=3"], "plant: exitInitializationMode: x_f must lie in the open interval"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys, fmu_dir, args, needle):
    code, _, err = cli(capsys, *args, "--fmu-dir", str(fmu_dir), "--out", str(fmu_dir / "unused"))
    assert code == 2
    assert_one_line_error(err, needle)
    assert not (fmu_dir / "unused").exists()


def test_output_interval_must_be_a_multiple_of_the_step(capsys, tmp_path, fmu_dir):
    path = write_scenario(tmp_path, "[experiment]\nstep = 0.01\noutput_interval = 0.015\n" + BASE)
    code, _, err = cli(capsys, "run", path, "--fmu-dir", str(fmu_dir))
    assert code == 2
    assert_one_line_error(err, "must be a whole multiple of step")
    assert_nothing_left(tmp_path)


def test_bad_connection_and_unconnected_input(capsys, tmp_path, fmu_dir):
    bad = write_scenario(
        tmp_path, BASE + '[[connections]]\nfrom = "plant.pressure"\nto = "controller.presure"\n', "bad"
    )
    code, _, err = cli(capsys, "run", bad, "--fmu-dir", str(fmu_dir))
    assert code == 2
    assert_one_line_error(err, "controller has no variable 'presure'")
    loose = write_scenario(tmp_path, BASE + '[[connections]]\nby_name = ["plant", "controller"]\n', "loose")
    code, _, err = cli(capsys, "run", loose, "--fmu-dir", str(fmu_dir))
    assert code == 2
    assert_one_line_error(err, "unconnected input plant.disturbance[1]")
    assert_nothing_left(tmp_path)


PATH_OPTIONS = [  # (the command before its path option, the option, what the path must be)
    (["run", "case1"], "--out", "folder"), (["run", "case1"], "--fmu-dir", "folder"),
    (["sweep", "max_step_map"], "--out", "folder"), (["sweep", "max_step_map"], "--fmu-dir", "folder"),
    (["paper"], "--out", "folder"), (["paper"], "--fmu-dir", "folder"),
    (["build"], "--fmu-dir", "folder"), (["max-step", "case1"], "--fmu-dir", "folder"),
    (["export-ssp", "case1", "-o", "x.ssp"], "--fmu-dir", "folder"),
    (["export-fmu", "case1", "-o", "x.fmu"], "--fmu-dir", "folder"),
    (["export-ssp", "case1"], "-o", "file"), (["export-fmu", "case1"], "-o", "file"),
    (["plot", "r.csv"], "-o", "file"),
]


@pytest.mark.parametrize("command, option, kind", PATH_OPTIONS)
def test_every_path_is_checked_before_anything_starts(capsys, tmp_path, command, option, kind):
    """A path that cannot be what its option needs is one line naming the option, the
    path and what is wrong, exit 2, before any work: no FMU built, no folder made."""
    (tmp_path / "a_file").write_text("")
    (tmp_path / "a_folder").mkdir()
    (tmp_path / "r.csv").write_text('"time","x"\n0,1\n1,2\n')
    wrong = {"folder": [("a_file", "a_file: is a file, not a folder")],
             "file": [("a_folder", "a_folder: is a folder, not a file")]}[kind]
    wrong.append(("a_file/below", f"a_file/below: {tmp_path / 'a_file'} is a file, not a folder"))
    for path, message in wrong:
        code, _, err = cli(capsys, *command, option, path)
        assert code == 2
        assert_one_line_error(err, f"{option} {message}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file", "a_folder", "r.csv"]


@pytest.mark.slow  # builds or runs FMUs of its own
def test_a_run_leaves_only_its_results_in_the_current_folder(capsys, tmp_path, tmp_path_factory, monkeypatch):
    # the FMUs go to the user's cache folder (here one of this test's own), one per environment
    from rijke_cosim.orchestration.build import default_fmu_dir

    user_cache = tmp_path_factory.mktemp("cache")
    monkeypatch.setenv("XDG_CACHE_HOME", str(user_cache))
    code, _, err = cli(capsys, "run", "case1", "--stop-time", "0.1")
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]
    assert default_fmu_dir().is_relative_to(user_cache)
    assert sorted(p.name for p in default_fmu_dir().glob("*.fmu")) == ["LearningController.fmu", "RijkePlant.fmu"]


def test_a_run_too_large_is_refused_up_front_saying_how_large(capsys, tmp_path, user_cache):
    built = {p: p.stat().st_mtime_ns for p in user_cache.rglob("*.fmu")}  # by other tests of the session
    code, _, err = cli(capsys, "run", "case1", "--stop-time", "1e9", "--step", "1e-9")
    assert code == 2
    assert_one_line_error(err, "scenario case1: a run would record 1,000,000,000,000,000,001 rows "
                               "(1,000,000,000,000,000,000 steps of 1e-09, a row every 1 step), more than the "
                               "10,000,000 allowed")
    code, _, err = cli(capsys, "run", "case1", "--output-interval", "0.1", "--max-rows", "500")
    assert code == 2 and "would record 501 rows" in err and "a row every 10 steps" in err
    assert list(tmp_path.iterdir()) == []
    assert {p: p.stat().st_mtime_ns for p in user_cache.rglob("*.fmu")} == built  # refused before any build


@pytest.mark.slow  # builds or runs FMUs of its own
def test_the_output_interval_records_every_kth_point_in_the_csv_and_the_summary(capsys, tmp_path):
    code, _, err = cli(capsys, "run", "case1", "--stop-time", "10", "--output-interval", "0.05", "--max-rows", "201",
                       "--out", "k5")
    assert code == 0, err
    rows = read_csv(str(tmp_path / "k5" / "case1.csv"))
    np.testing.assert_allclose(rows["time"], 0.05 * np.arange(201), rtol=0, atol=1e-12)
    summary = json.loads((tmp_path / "k5" / "case1.json").read_text())
    assert summary["time_reached"] == 10.0 and summary["output_interval"] == 0.05
    assert round(summary["settling_time_1pct"] / 0.05, 9).is_integer()  # a recorded time


def test_a_result_file_to_plot_must_be_a_file(capsys, tmp_path):
    (tmp_path / "a_folder").mkdir()
    for path, message in (("nope.csv", "nope.csv: no such file"), ("a_folder", "a_folder: is a folder, not a file")):
        code, _, err = cli(capsys, "plot", path)
        assert code == 2
        assert_one_line_error(err, f"the result file {message}")


def test_a_scenario_that_extends_another_needs_a_name_and_a_base_that_is_there(capsys, tmp_path):
    (tmp_path / "nameless.toml").write_text('extends = "case1"\n')
    code, _, err = cli(capsys, "run", str(tmp_path / "nameless.toml"))
    assert code == 2
    assert_one_line_error(err, f"{tmp_path / 'nameless.toml'}: name is required: a scenario that extends case1")
    (tmp_path / "lost.toml").write_text('name = "lost"\nextends = "nope"\n')
    code, _, err = cli(capsys, "run", str(tmp_path / "lost.toml"))
    assert code == 2
    assert_one_line_error(err, f"{tmp_path / 'lost.toml'}: extends: unknown scenario 'nope'")
    assert_nothing_left(tmp_path)


@pytest.mark.slow  # builds or runs FMUs of its own
def test_an_fmu_file_replaces_an_inherited_model(capsys, tmp_path, build):
    plant = build("RijkePlant")
    path = write_scenario(tmp_path, f'extends = "case1"\n[components.plant]\nfmu = "{plant}"\n', "own_plant")
    code, out, err = cli(capsys, "run", path, "--stop-time", "0.5", "--fmu-dir", str(tmp_path / "fmus"))
    assert code == 0, err
    assert "own_plant: complete" in out
    code, out, _ = cli(capsys, "run", "case1", "--stop-time", "0.5", "--fmu-dir", str(tmp_path / "fmus"))
    own = json.loads((tmp_path / "results" / "own_plant" / "own_plant.json").read_text())
    built = json.loads((tmp_path / "results" / "case1" / "case1.json").read_text())
    assert own["final_k1"] == built["final_k1"]  # the same plant, from the file


@pytest.mark.slow  # builds or runs FMUs of its own
def test_a_run_error_names_the_scenario_file(capsys, tmp_path, fmu_dir):
    path = write_scenario(tmp_path, BASE + '[[events]]\ntime = 1.0\nset = "plant.nope"\nvalue = 1.0\n', "evented")
    code, _, err = cli(capsys, "run", path, "--fmu-dir", str(fmu_dir))
    assert code == 2
    assert_one_line_error(err, f"{path}: event plant.nope: plant has no variable 'nope'")


def test_fmu_that_does_not_load(capsys, tmp_path, fmu_dir):
    (tmp_path / "Broken.fmu").write_bytes(b"PK not really")
    path = write_scenario(tmp_path, '[components.x]\nfmu = "Broken.fmu"\n')
    code, _, err = cli(capsys, "run", path, "--fmu-dir", str(fmu_dir))
    assert code == 2
    assert_one_line_error(err, "x: cannot read")
    assert_nothing_left(tmp_path)


def test_fmu_error_mid_run_exits_1_and_writes_partial_results(capsys, tmp_path, fmu_dir):
    out = tmp_path / "out"
    code, stdout, err = cli(capsys, "run", "case1", "--set", "controller.alpha1=1e308", "--stop-time", "5",
                            "--fmu-dir", str(fmu_dir), "--out", str(out))
    summary = json.loads((out / "case1.json").read_text())
    assert code == 1 and summary["complete"] is False
    assert summary["status"] in ("failed", "diverged") and summary["error"]
    assert (out / "case1.csv").exists() and "case1: " in stdout
    assert err.strip() == f"rijke-cosim: case1: {summary['error']}"  # one line, on stderr


def test_run_writes_csv_json_and_figures(capsys, tmp_path, fmu_dir):
    out = tmp_path / "out"
    code, stdout, _ = cli(capsys, "run", "case3", "--stop-time", "10", "--plant-variant", "kings_law",
                          "--fmu-dir", str(fmu_dir), "--out", str(out))
    assert code == 0, stdout
    for run_name in ("case3_s1.25", "case3_s0.75"):
        for suffix in (".csv", ".json", "_modes.png", "_actuators.png", "_gains.png", "_d_hat.png"):
            assert (out / f"{run_name}{suffix}").stat().st_size > 0
        summary = json.loads((out / f"{run_name}.json").read_text())
        assert summary["plant_variant"] == "kings_law" and summary["complete"]
    header = (out / "case3_s1.25.csv").read_text().splitlines()[0]
    assert header.startswith('"time","plant.pressure[1]"') and '"controller.k1"' in header


def test_list_names_every_shipped_scenario(capsys):
    code, out, _ = cli(capsys, "list")
    assert code == 0
    for name in ("open_loop", "case1", "case2", "case3", "case4"):
        assert name in out


def test_console_script_error_has_no_traceback(tmp_path):
    proc = subprocess.run(
        [str(Path(sys.executable).with_name("rijke-cosim")), "run", "nope"], capture_output=True, text=True
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip() == "rijke-cosim: error: unknown scenario 'nope'; shipped: case1, case2, case3, case4, " \
                                  "open_loop (or give the path of a .toml file)"


def test_only_the_program_freezes_what_its_imports_made(capsys):
    """main() is for callers that go on (tests, scripts): it leaves the garbage collector
    alone. The console script's program() freezes the imports' objects (the process ends
    with it) and exits with main's status."""
    frozen = gc.get_freeze_count()
    assert cli(capsys, "list")[0] == 0
    assert gc.get_freeze_count() == frozen
    probe = ("import atexit, gc, sys; from rijke_cosim.orchestration import cli; "
             "atexit.register(lambda: print('frozen', gc.get_freeze_count() > 0, file=sys.stderr)); cli.program()")
    listing = subprocess.run([sys.executable, "-c", probe, "list"], capture_output=True, text=True)
    assert listing.returncode == 0 and "case1" in listing.stdout and listing.stderr.strip() == "frozen True"
    refused = subprocess.run([sys.executable, "-c", probe, "run", "nope"], capture_output=True, text=True)
    assert refused.returncode == 2 and refused.stderr.splitlines()[-1] == "frozen True"


FIGURES = ("modes", "actuators", "gains", "d_hat")


@pytest.mark.slow
def test_ctrl_c_during_a_run_keeps_its_partial_results_every_time(tmp_path):
    """SIGINT while FMUs step: the master finishes the step, writes what it has (marked
    interrupted) and exits with 130; never a crash, in five tries. The signal goes to the
    command's process group, as a terminal's Ctrl-C does (its figure worker and CSV
    writer, in sessions of their own, go on and finish the files)."""
    import json
    import os
    import signal
    import time

    exe = Path(sys.executable).with_name("rijke-cosim")
    subprocess.run([str(exe), "build", "--out", str(tmp_path / "fmus")], cwd=tmp_path, check=True,
                   capture_output=True)
    subprocess.run([str(exe), "run", "case1", "--stop-time", "10", "--out", str(tmp_path / "reference")],
                   cwd=tmp_path, check=True, capture_output=True)
    reference = read_csv(str(tmp_path / "reference" / "case1.csv"))
    settled = json.loads((tmp_path / "reference" / "case1.json").read_text())["settling_time_1pct"]
    for attempt in range(5):
        out = tmp_path / f"out{attempt}"
        proc = subprocess.Popen([str(exe), "run", "case1", "--stop-time", "5000", "--out", str(out)], cwd=tmp_path,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        # while the FMUs step: once the run has streamed rows to its (temporary) CSV
        deadline = time.monotonic() + 120
        while not any(p.stat().st_size > 100_000 for p in out.glob(".case1.csv.*")) and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.3 * attempt)
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)
        assert proc.returncode == 130, f"try {attempt}: exit {proc.returncode}\n{stderr[-2000:]}"
        assert "Traceback" not in stderr and stderr.strip().startswith("rijke-cosim: interrupted")
        assert f"partial results in {out}" in stderr  # where they are
        summary = json.loads((out / "case1.json").read_text())
        assert summary["complete"] is False and summary["status"] == "interrupted"
        assert {p.name for p in out.glob("case1_*.png")} == {f"case1_{f}.png" for f in FIGURES}  # by the workers
        rows = read_csv(str(out / "case1.csv"))
        assert len(rows) > 10 and rows["time"][-1] == pytest.approx(summary["time_reached"])
        if summary["time_reached"] > 10:  # past the undisturbed run's end: it had settled, and says so
            assert summary["settling_time_1pct"] == settled
        # row by row what an undisturbed run computes (the first 10 time units of it)
        n = min(len(rows), len(reference))
        for name in reference.dtype.names:
            np.testing.assert_array_equal(rows[name][:n].astype(float), reference[name][:n].astype(float), name)


def test_version_and_a_help_text_for_every_option(capsys):
    from importlib.metadata import version

    from rijke_cosim.orchestration.cli import make_parser

    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0 and capsys.readouterr().out.strip() == f"rijke-cosim {version('rijke-cosim')}"
    parser = make_parser()
    commands = next(a for a in parser._actions if a.dest == "command").choices
    for name, command in commands.items():
        assert command.description, f"{name} has no description"
        for action in command._actions:
            assert action.help, f"{name} {action.option_strings or action.dest} has no help text"


@pytest.mark.slow
def test_ctrl_c_while_the_fmus_load_ends_the_run_cleanly(tmp_path):
    """SIGINT before the first step (Python starting, the FMUs loading): exit 130 and one
    line, never an FMU error (a KeyboardInterrupt in an FMU's code would be one)."""
    import signal
    import time

    exe = Path(sys.executable).with_name("rijke-cosim")
    subprocess.run([str(exe), "build", "--out", str(tmp_path / "fmus")], cwd=tmp_path, check=True,
                   capture_output=True)
    for delay in (0.2, 0.5, 0.8, 1.1):
        proc = subprocess.Popen([str(exe), "run", "case1", "--stop-time", "500", "--out", str(tmp_path / "out")],
                                cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=120)
        assert proc.returncode == 130, f"after {delay} s: exit {proc.returncode}\n{stderr}"
        lines = stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("rijke-cosim: interrupted"), stderr


@pytest.mark.slow
def test_a_parameter_set_on_one_side_only_is_said_in_one_line(fmu_dir):
    # the controller has x_sensor too (its model of the sensors); shared.x_sensor sets both
    exe = str(Path(sys.executable).with_name("rijke-cosim"))
    common = ["--stop-time", "0.1", "--fmu-dir", str(fmu_dir)]
    proc = subprocess.run([exe, "run", "case1", "--set", "plant.x_sensor=[0.1,0.3,0.6,0.9]", "--out", "one", *common],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.splitlines() == [
        "rijke-cosim: WARNING: plant.x_sensor = [0.1, 0.3, 0.6, 0.9] is given to plant only; "
        "controller keeps its own x_sensor (shared.x_sensor sets both)"]
    proc = subprocess.run([exe, "run", "case1", "--set", "shared.x_sensor=[0.1,0.3,0.6,0.9]", "--out", "both", *common],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == ""


def test_a_file_that_is_not_text_is_named(capsys, tmp_path):
    (tmp_path / "binary.toml").write_bytes(b"\xff\xfe name = 1")
    for command in ("run", "sweep"):
        code, _, err = cli(capsys, command, str(tmp_path / "binary.toml"))
        assert code == 2
        assert_one_line_error(err, f"{tmp_path / 'binary.toml'}: not a UTF-8 text file")
    assert_nothing_left(tmp_path)


@pytest.mark.slow
def test_builds_of_other_sizes_sit_beside_the_default_ones_where_runs_find_them(capsys, tmp_path):
    fmus = tmp_path / "fmus"
    code, out, _ = cli(capsys, "build", "--modes", "3", "--model", "RijkePlant", "--model", "LearningController",
                       "--out", str(fmus))
    assert code == 0 and sorted(p.name for p in fmus.glob("*.fmu")) == [
        "LearningController_N3_K3_S4.fmu", "RijkePlant_N3_K3_S4.fmu"]
    built = {p: p.stat().st_mtime_ns for p in fmus.glob("*.fmu")}
    code, _, err = cli(capsys, "run", "case1", "--stop-time", "0.1", "--set", "shared.modes=3",
                       "--set", "shared.actuators=3", "--fmu-dir", str(fmus), "--out", "n3")
    assert code == 0, err
    assert {p: p.stat().st_mtime_ns for p in fmus.glob("*.fmu")} == built  # used as built, not rebuilt


@pytest.mark.parametrize("argv, needle", [
    (["run", "case1", "--controller", "PidController"], "invalid choice: 'PidController'"),
    (["run"], "the following arguments are required: scenario"),
    (["frobnicate"], "invalid choice: 'frobnicate'"),
    (["run", "case1", "--step"], "argument --step: expected one argument"),
    (["build", "--modes", "two"], "--modes"),
])
def test_what_argparse_refuses_is_one_line_too(capsys, argv, needle):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert_one_line_error(err, needle)
    assert "--help" in err


@pytest.mark.parametrize("given, expected", [(None, "1"), ("3", "3")])
def test_the_program_keeps_openblas_to_one_thread_unless_the_user_says(tmp_path, given, expected):
    """Its threads only spin beside a run's tiny matrices (docs/benchmarks.md); a user's
    own OPENBLAS_NUM_THREADS is kept."""
    script = ("import os, sys\nfrom rijke_cosim.orchestration import cli\nsys.argv = ['rijke-cosim', 'list']\n"
              "try:\n    cli.program()\nexcept SystemExit:\n    print(os.environ.get('OPENBLAS_NUM_THREADS'))\n")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if given is not None:
        env["OPENBLAS_NUM_THREADS"] = given
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, cwd=tmp_path,
                          check=True)
    assert done.stdout.splitlines()[-1] == expected
