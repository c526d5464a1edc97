"""Figures drawn by worker processes (orchestration/figure_workers.py): the same files,
pixel for pixel, as drawn in this process; what a worker raised raised here; a worker
that died named; the command line's own process never importing matplotlib."""
import logging
import subprocess
import sys

import numpy as np
import pytest
from helpers.results import closed_loop
from matplotlib.image import imread

from rijke_cosim.orchestration.figure_workers import FigureWorkerError, FigureWorkers, worker_count
from rijke_cosim.orchestration.files import atomic_write
from rijke_cosim.orchestration.rijke import plots

pytestmark = pytest.mark.slow  # worker processes and the command line


@pytest.fixture
def result():
    t = np.arange(0.0, 20.0, 0.1)
    pulse = {"set": "plant.disturbance[2]", "value": 10.0, "acts_at": 10.0, "ends_at": 11.0}
    return closed_loop(t, np.exp(-0.3 * t) * np.cos(3 * t), [pulse])


@pytest.mark.parametrize("count", [1, 2, 3, 5])
def test_workers_draw_what_this_process_draws(result, tmp_path, count):
    here = plots.plot_run(result, tmp_path / "here", atomic_write)
    with FigureWorkers(count) as workers:
        there = workers.plot_run(result, tmp_path / "there")
    assert [p.name for p in there] == [p.name for p in here] == ["r_modes.png", "r_actuators.png", "r_gains.png",
                                                                  "r_d_hat.png"]
    for a, b in zip(here, there, strict=True):
        assert np.array_equal(imread(a), imread(b)), a.name


def test_a_worker_draws_run_after_run(result, tmp_path):
    with FigureWorkers(1) as workers:
        for name in ("one", "two"):
            assert [p.parent.name for p in workers.plot_run(result, tmp_path / name, "svg")] == [name] * 4
    assert all(p.suffix == ".svg" for p in (tmp_path / "two").iterdir())


def test_the_parts_of_a_run_are_its_figures_once_each_in_order(result, tmp_path, monkeypatch):
    monkeypatch.setattr(plots, "_save", lambda fig, path, *args: plots.plt.close(fig) or path)
    every = [p.name for p in plots.plot_run(result, tmp_path)]
    for n in (2, 3, 4):
        parts = [plots.plot_run(result, tmp_path, part=(i, n)) for i in range(n)]
        assert [p.name for part in parts for p in part] == every
        assert max(map(len, parts)) - min(map(len, parts)) <= 1
    with pytest.raises(ValueError, match=r"part must be \(i, n\) with 0 <= i < n, got \(2, 2\)"):
        plots.plot_run(result, tmp_path, part=(2, 2))


def test_what_a_worker_raised_is_raised_here(result, tmp_path):
    (tmp_path / "a_file").write_text("not a folder")
    with pytest.raises(OSError) as here:
        plots.plot_run(result, tmp_path / "a_file", atomic_write)
    with FigureWorkers(2) as workers:
        with pytest.raises(OSError) as there:
            workers.plot_run(result, tmp_path / "a_file")
        assert type(there.value) is type(here.value) and str(there.value) == str(here.value)
        assert len(workers.plot_run(result, tmp_path / "folder")) == 4  # and the workers go on


def test_a_worker_without_matplotlib_says_so_for_every_run(result, tmp_path, monkeypatch):
    fake = tmp_path / "path"
    fake.mkdir()
    (fake / "matplotlib.py").write_text("raise ImportError('no matplotlib here')\n")
    monkeypatch.syspath_prepend(str(fake))  # the workers' path is this process's
    with FigureWorkers(1) as workers:
        for _ in range(2):
            with pytest.raises(ImportError, match="no matplotlib here"):
                workers.plot_run(result, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_a_worker_that_died_is_named(result, tmp_path):
    workers = FigureWorkers(1)
    workers._workers[0].kill()
    with pytest.raises(FigureWorkerError, match=r"a figure worker has ended \(exit code -9\)|"
                                                r"a figure worker ended without answering \(exit code -9\)"):
        workers.plot_run(result, tmp_path)
    workers.close()


@pytest.mark.parametrize("cores, workers", [(1, 1), (2, 1), (3, 2), (64, 2)])
def test_one_core_is_left_to_the_command_line(monkeypatch, cores, workers):
    monkeypatch.setattr("os.sched_getaffinity", lambda pid: set(range(cores)), raising=False)
    assert worker_count() == workers
    with pytest.raises(ValueError, match="count must be >= 1, got 0"):
        FigureWorkers(0)


def test_the_program_draws_in_workers_and_a_script_in_itself(fmu_dir, tmp_path):
    """The console script's process imports no matplotlib (its workers draw); main(),
    called by a process that goes on, draws in that process. The same files either way."""
    probe = ("import atexit, sys; from rijke_cosim.orchestration import cli; "
             "atexit.register(lambda: print('matplotlib', 'matplotlib' in sys.modules, file=sys.stderr)); "
             "{call}")
    files = {}
    for call in ("cli.program()", "sys.exit(cli.main(sys.argv[1:]))"):
        out = tmp_path / call[4:8]
        proc = subprocess.run([sys.executable, "-c", probe.format(call=call), "run", "case1", "--stop-time", "2",
                               "--fmu-dir", str(fmu_dir), "--out", str(out)], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
        assert proc.stderr.strip() == f"matplotlib {call != 'cli.program()'}"
        files[call] = sorted(p.name for p in out.iterdir())
    assert files["cli.program()"] == files["sys.exit(cli.main(sys.argv[1:]))"]
    assert {"case1_modes.png", "case1_actuators.png", "case1_gains.png", "case1_d_hat.png"} <= set(
        files["cli.program()"]
    )


def test_workers_that_cannot_start_leave_the_drawing_to_this_process(monkeypatch, caplog):
    from rijke_cosim.orchestration import cli

    def no_process(*args, **kwargs):
        raise FileNotFoundError(2, "No such file or directory", "python")

    monkeypatch.setattr("subprocess.Popen", no_process)
    with pytest.raises(FigureWorkerError, match="could not start a figure worker: .*No such file") as refused:
        FigureWorkers(2)
    assert refused.value.exit_code == 1
    caplog.set_level("WARNING", logger="rijke_cosim")
    monkeypatch.setattr(logging.getLogger("rijke_cosim"), "propagate", True)
    assert cli._figure_workers() is None
    assert "the figures are drawn in this process" in caplog.text


def test_workers_never_sent_a_run_are_stopped_at_once():
    """A command that fails before drawing ends its workers without waiting for their
    imports (matplotlib takes 0.5 s): stopped, not ended by their stdin."""
    import signal

    workers = FigureWorkers(2)
    processes = list(workers._workers)
    workers.close()
    assert [p.returncode for p in processes] == [-signal.SIGTERM] * 2


UNBUILDABLE = """
class Unbuildable(Exception):
    def __init__(self, a, b):  # pickle rebuilds it from args = (message,): a TypeError
        super().__init__(f"{a} and {b}")

from rijke_cosim.orchestration.figure_workers import _picklable
sent = _picklable(Unbuildable("one", "two"))
print(type(sent).__name__, str(sent))
"""


def test_an_exception_pickle_cannot_rebuild_is_sent_as_its_type_and_message():
    # in a fresh interpreter, as a figure worker is: a library loaded before (Dask's tblib,
    # by a sweep run in this process) may teach pickle to rebuild any exception
    import subprocess
    import sys

    from rijke_cosim.orchestration.figure_workers import _picklable

    done = subprocess.run([sys.executable, "-c", UNBUILDABLE], capture_output=True, text=True, timeout=60)
    assert done.stdout.strip() == "RuntimeError Unbuildable: one and two", done.stderr
    kept = OSError(2, "No such file", "x.png")
    assert _picklable(kept) is kept
