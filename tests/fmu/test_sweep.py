"""Studies on Dask: grids, Monte Carlo, resume, failed runs as rows, a real scheduler."""
import csv
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rijke_cosim.orchestration.config.scenario import load_scenario
from rijke_cosim.orchestration.config.study import apply, load_study, parse_study
from rijke_cosim.orchestration.rijke.summary import summarize
from rijke_cosim.orchestration.run import run
from rijke_cosim.orchestration.sweep import read_table, run_study

pytestmark = pytest.mark.slow  # Dask clusters

SMALL = {
    "name": "small",
    "scenario": "case1",
    "set": {"stop_time": 10.0},
    "grid": {"step": [0.01, 0.05], "controller.mass_scale": [1.0, 1.25]},
}


def rows_by_id(table: Path) -> dict[str, dict]:
    return {r["run_id"]: r for r in read_table(table)}


def test_grid_on_a_local_cluster_matches_single_runs(tmp_path, fmu_dir):
    study = parse_study(SMALL)
    table = run_study(study, tmp_path, workers=2, fmu_dir=fmu_dir)
    rows = rows_by_id(table)
    assert sorted(rows) == ["grid-00000", "grid-00001", "grid-00002", "grid-00003"]
    assert {(r["step"], r["controller.mass_scale"]) for r in rows.values()} == {
        (0.01, 1.0), (0.01, 1.25), (0.05, 1.0), (0.05, 1.25)}
    # each row is what a single run of the same scenario gives
    base = apply(load_scenario("case1"), {"stop_time": 10.0})
    for run_id, values in study.runs:
        direct = summarize(run(apply(base, values), fmu_dir=fmu_dir)[0])
        for key in ("settling_time_0.1pct", "final_k1", "peak_abs_actuator"):
            assert (
                rows[run_id][key] == pytest.approx(direct[key])
                if direct[key] is not None
                else rows[run_id][key] is None
            )


def test_resume_skips_finished_runs(tmp_path, fmu_dir):
    study = parse_study(SMALL)
    table = run_study(study, tmp_path, workers=1, fmu_dir=fmu_dir)
    lines = table.read_text().splitlines()
    # drop one finished run, as if the sweep had been interrupted before it
    table.write_text("\n".join(lines[:-1]) + "\n")
    missing = lines[-1].split(",")[0]
    stamp = {r["run_id"]: r["wall_time_s"] for r in read_table(table)}
    run_study(study, tmp_path, workers=1, resume=True, fmu_dir=fmu_dir)
    after = rows_by_id(table)
    assert len(after) == 4 and missing in after
    assert all(after[k]["wall_time_s"] == v for k, v in stamp.items())  # the others were not re-run


def test_a_failing_run_is_a_row_not_a_crash(tmp_path, fmu_dir):
    study = parse_study({**SMALL, "grid": {"plant.x_f": [0.7, 1.5]}})
    rows = rows_by_id(run_study(study, tmp_path, workers=1, fmu_dir=fmu_dir))
    assert rows["grid-00000"]["status"] == "complete"
    assert rows["grid-00001"]["status"] == "error" and "x_f must lie" in rows["grid-00001"]["error"]


def test_monte_carlo_is_seeded_and_within_ranges():
    spec = {"name": "mc", "scenario": "case2", "monte_carlo": {
        "samples": 50, "seed": 7,
        "parameters": {"controller.mass_scale": {"uniform": [0.75, 1.25]}, "disturbance": {"uniform": [0, 15]},
                       "plant_variant": {"choice": ["expanded", "kings_law"]}}}}
    a, b = parse_study(spec), parse_study(spec)
    assert a.runs == b.runs
    other = parse_study({**spec, "monte_carlo": {**spec["monte_carlo"], "seed": 8}})
    assert other.runs != a.runs
    values = [v for _, v in a.runs]
    assert all(0.75 <= v["controller.mass_scale"] <= 1.25 and 0 <= v["disturbance"] <= 15 for v in values)
    assert {v["plant_variant"] for v in values} == {"expanded", "kings_law"}
    scenario = apply(load_scenario("case2"), values[0])
    assert scenario.events[0].value == values[0]["disturbance"]


def test_shipped_studies():
    grid = load_study("max_step_map")
    assert len(grid.runs) == 2 * 5 * 11 and set(grid.keys) == {"plant_variant", "controller.mass_scale", "step"}
    mc = load_study("monte_carlo_uncertainty")
    assert len(mc.runs) == 200 and "disturbance" in mc.keys
    for _, values in grid.runs:  # every step divides the horizon
        apply(load_scenario("case3"), values)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def dask_cluster(tmp_path):
    """A real `dask scheduler` and one `dask worker` process on loopback."""
    dask = Path(sys.executable).with_name("dask")
    dask = str(dask) if dask.exists() else shutil.which("dask")
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    common = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path)
    scheduler = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                  "--no-dashboard"], **common)
    worker = subprocess.Popen([dask, "worker", address, "--nworkers", "1", "--nthreads", "1",
                               "--no-dashboard", "--local-directory", str(tmp_path)], **common)
    try:
        from dask.distributed import Client

        deadline = time.time() + 60
        while True:
            try:
                with Client(address, timeout=5) as client:
                    if client.scheduler_info()["workers"]:
                        break
            except OSError:
                pass
            if time.time() > deadline:
                pytest.fail("the dask scheduler and worker did not come up within 60 s")
            time.sleep(0.5)
        yield address
    finally:
        for proc in (worker, scheduler):
            proc.terminate()
        for proc in (worker, scheduler):
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()


def test_sweep_on_an_existing_dask_cluster(tmp_path, fmu_dir, dask_cluster):
    study = parse_study({**SMALL, "grid": {"controller.mass_scale": [1.0, 1.25]}})
    table = run_study(study, tmp_path / "out", scheduler=dask_cluster, fmu_dir=fmu_dir)
    rows = rows_by_id(table)
    assert sorted(rows) == ["grid-00000", "grid-00001"]
    assert all(r["status"] == "complete" for r in rows.values())
    with open(table, newline="") as f:
        assert next(csv.reader(f))[:3] == ["run_id", "controller.mass_scale", "status"]


def test_a_study_over_an_unknown_variable_or_value_does_not_start(tmp_path, fmu_dir):
    from rijke_cosim.orchestration.config.study import StudyError

    for grid, message in (({"plant.no_such_thing": [1.0]}, "plant has no variable 'no_such_thing'"),
                          ({"step": [0.01, -1.0]}, "step must be finite and > 0"),
                          ({"nobody.x_f": [0.7]}, "unknown component 'nobody'")):
        with pytest.raises(StudyError, match=message):
            run_study(parse_study({**SMALL, "grid": grid}), tmp_path, workers=1, fmu_dir=fmu_dir)
        assert not (tmp_path / "small.csv").exists()


def test_resume_drops_a_torn_last_row_and_runs_it_again(tmp_path, fmu_dir, caplog):
    study = parse_study(SMALL)
    table = run_study(study, tmp_path, workers=1, fmu_dir=fmu_dir)
    whole = table.read_text()
    last = whole.splitlines()[-1]
    table.write_text(whole[: len(whole) - len(last) // 2 - 1])  # the last row half written, no newline
    before = {k: v for k, v in rows_by_id_whole(table).items()}
    with caplog.at_level("INFO", logger="rijke_cosim.sweep"):
        run_study(study, tmp_path, workers=1, resume=True, fmu_dir=fmu_dir)
    assert "resume: 3 of 4 runs are in" in caplog.text and "1 to run; dropped 1 torn row, run again" in caplog.text
    after = rows_by_id(table)
    assert sorted(after) == [f"grid-{i:05d}" for i in range(4)]
    assert all(after[k]["wall_time_s"] == before[k]["wall_time_s"] for k in before)  # whole rows kept
    assert all(r["status"] == "complete" for r in after.values())


def rows_by_id_whole(table: Path) -> dict[str, dict]:
    """The table's whole rows only (what a resume keeps)."""
    text = table.read_text()
    path = table.with_name("whole.csv")
    path.write_text(text[: text.rfind("\n") + 1])
    return rows_by_id(path)


FOUR_RUNS = {**SMALL, "grid": {"controller.mass_scale": [1.0, 1.1, 1.2, 1.3]}}


def start_sweep(study, out_dir: Path, scheduler: str, fmu_dir: Path):
    """run_study in a thread: (the thread, the dict its table's path goes into). A daemon:
    a sweep that never ends fails its test, not the suite's exit."""
    import threading

    outcome = {}
    sweep = threading.Thread(target=lambda: outcome.update(
        table=run_study(study, out_dir, scheduler=scheduler, fmu_dir=fmu_dir)), daemon=True)
    sweep.start()
    return sweep, outcome


def wait_for_a_task(client) -> None:
    deadline = time.time() + 120
    while not any(client.processing().values()):
        assert time.time() < deadline, "no task started"
        time.sleep(0.05)


def assert_ends_with_four_complete_rows(sweep, outcome) -> None:
    sweep.join(timeout=600)
    assert not sweep.is_alive() and "table" in outcome
    rows = rows_by_id(outcome["table"])
    assert sorted(rows) == [f"grid-{i:05d}" for i in range(4)]
    assert all(r["status"] == "complete" for r in rows.values()), rows


def test_a_dead_worker_is_retried_not_the_end_of_the_sweep(tmp_path, fmu_dir, dask_cluster):
    import os
    import signal as signals

    import psutil
    from dask.distributed import Client

    study = parse_study({**FOUR_RUNS, "set": {"stop_time": 50.0}})
    sweep, outcome = start_sweep(study, tmp_path / "out", dask_cluster, fmu_dir)
    with Client(dask_cluster) as client:
        wait_for_a_task(client)
        [pid] = client.run(os.getpid).values()
    psutil.Process(pid).send_signal(signals.SIGKILL)  # the worker process dies mid-run; its nanny restarts it
    assert_ends_with_four_complete_rows(sweep, outcome)


def test_a_programs_own_client_stays_its_default_and_may_close_while_a_sweep_runs(tmp_path, fmu_dir, dask_cluster):
    """A sweep waits on its own client's loop: a program's client that closes during it
    (here its default) does not leave the sweep waiting for ever."""
    from dask.distributed import Client, default_client

    study = parse_study({**FOUR_RUNS, "set": {"stop_time": 200.0}})
    program_client = Client(dask_cluster)
    try:
        sweep, outcome = start_sweep(study, tmp_path / "out", dask_cluster, fmu_dir)
        wait_for_a_task(program_client)
        assert default_client() is program_client
    finally:
        program_client.close()
    assert sweep.is_alive(), "the sweep ended before the program's client closed: nothing was tested"
    assert_ends_with_four_complete_rows(sweep, outcome)


def test_ctrl_c_ends_a_sweep_with_one_line_and_the_table_intact(tmp_path, fmu_dir):
    import signal as signals

    study = tmp_path / "long.toml"
    # runs long enough (about a second each) that the signal lands while the sweep is going
    study.write_text('name = "long"\nscenario = "case1"\nset = { stop_time = 500.0 }\n'
                     '[grid]\n"controller.mass_scale" = [1.0, 1.05, 1.1, 1.15, 1.2, 1.25, 1.3, 1.35]\n')
    exe = Path(sys.executable).with_name("rijke-cosim")
    proc = subprocess.Popen([str(exe), "sweep", str(study), "--workers", "1", "--out", str(tmp_path / "out"),
                             "--fmu-dir", str(fmu_dir)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    table = tmp_path / "out" / "long.csv"
    deadline = time.time() + 300
    while not (table.exists() and len(table.read_text().splitlines()) >= 2):
        assert time.time() < deadline and proc.poll() is None, "no run finished"
        time.sleep(0.2)
    proc.send_signal(signals.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert stderr.strip().splitlines() == [f"rijke-cosim: interrupted: the finished runs are in {table}; the same "
                                           "command with --resume runs the rest"], stderr
    rows = read_table(table)
    assert 1 <= len(rows) < 8 and all(r["status"] == "complete" for r in rows)
    assert table.read_text().endswith("\n")


KILLED_WORKER = """
import multiprocessing, os, sys
from rijke_cosim.orchestration.config.scenario import load_scenario
from rijke_cosim.orchestration.config.study import apply
from rijke_cosim.orchestration.sweep import run_one

def work(fmu_dir):
    row = run_one(apply(load_scenario("case1"), {"stop_time": 0.5}), "grid-00000", {}, fmu_dir)
    print(row["status"], flush=True)
    os._exit(0)  # as a worker the sweep's end kills: no finaliser, no atexit

if __name__ == "__main__":
    child = multiprocessing.get_context("spawn").Process(target=work, args=(sys.argv[1],))
    child.start()
    child.join()
    sys.exit(child.exitcode)
"""


def test_a_sweep_worker_killed_at_the_end_leaves_nothing_behind(tmp_path, fmu_dir):
    # Dask's nanny kills a worker that does not stop in time (an interrupted sweep on a
    # busy machine); whatever the worker registered with the resource tracker of the
    # sweep's process (a semaphore: tqdm's lock) was then reported at exit on stderr
    script = tmp_path / "killed_worker.py"
    script.write_text(KILLED_WORKER)
    done = subprocess.run([sys.executable, str(script), str(fmu_dir)], capture_output=True, text=True,
                          timeout=120, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["complete"]
    assert done.stderr == "", done.stderr


def test_a_scheduler_that_is_not_there_leaves_the_folder_and_its_table_as_they_were(tmp_path, fmu_dir):
    import dask
    import distributed  # noqa: F401 - its configuration defaults, before one is set here

    with socket.socket() as s:  # a loopback port nothing listens on
        s.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    study = parse_study(SMALL)
    for out, before in ((tmp_path / "new", None), (tmp_path / "old", "a table of an earlier sweep\n")):
        if before is not None:
            out.mkdir()
            (out / "small.csv").write_text(before)
        with dask.config.set({"distributed.comm.timeouts.connect": "2s"}), pytest.raises(OSError, match=address):
            run_study(study, out, scheduler=address, fmu_dir=fmu_dir)
        if before is None:
            assert not out.exists()
        else:
            assert (out / "small.csv").read_text() == before


def test_a_study_warns_once_and_only_about_what_it_did_not_set(tmp_path, fmu_dir):
    """The study draws plant.tau on purpose: no warning about it, in any run. Its scenario
    gives plant.zeta to the plant only, which the study did not ask for: said once."""
    (tmp_path / "base.toml").write_text('name = "base"\nextends = "case1"\n[experiment]\nstop_time = 1.0\n'
                                        '[components.plant.parameters]\nzeta = [0.05, 0.1]\n')
    (tmp_path / "study.toml").write_text(
        'name = "drawn"\nscenario = "base.toml"\n[monte_carlo]\nsamples = 3\nseed = 1\n'
        '[monte_carlo.parameters]\n"plant.tau" = { uniform = [0.08, 0.15] }\n')
    proc = subprocess.run([str(Path(sys.executable).with_name("rijke-cosim")), "sweep", "study.toml", "--workers",
                           "1", "--fmu-dir", str(fmu_dir), "--out", "out"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    warnings = [line for line in proc.stderr.splitlines() if "is given to" in line]
    assert warnings == ["rijke-cosim: WARNING: plant.zeta = [0.05, 0.1] is given to plant only; controller keeps "
                        "its own zeta (shared.zeta sets both)"]
