"""A run's figures drawn by worker processes, so that matplotlib's import and the figure
code's happen on another core while the command line imports the rest and runs; only
the drawing (which needs the whole run) follows the run (benchmarks/end_to_end.py
measures the difference).

The command line starts the workers as soon as it has parsed a command that draws a
run's figures, before its own imports (cli/__init__.py); each imports the figure code
and waits. A run's result then goes to every worker, pickled through its stdin; each
draws its part of the run's figures (``plot_run``'s ``part``: with two workers, two
figures each) and answers through its stdout with the files it
wrote, or with the exception it raised, which the command line raises as its own.

A worker runs in a session of its own: the Ctrl-C that stops a run does not stop it, so
an interrupted run's figures are drawn like any other's. Its stdin ending (the command
line closing it, or ending) ends it.

Standard library only (and the core's errors), imported before anything else: starting
the workers must not wait for numpy.
"""
from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

from .cosim.errors import EXIT_FAILED, CosimError

_BOOT = "import sys; sys.path[:0] = {path!r}; from {package}.figure_workers import serve; serve()"


def worker_count() -> int:
    """One core for the command line, the others for workers, at most two (two figures
    of a run's four each): on 2 cores two workers' imports slow the run more than they
    speed the drawing (benchmarks/end_to_end.py)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return min(2, max(1, cores - 1))


class FigureWorkerError(CosimError, OSError):
    """A figure worker could not be started or ended without answering."""

    exit_code = EXIT_FAILED
    label = "failed"


class FigureWorkers:
    """``count`` worker processes (default :func:`worker_count`) that draw runs' figures;
    a context manager that ends them.

    The workers see the modules this process sees (its ``sys.path`` first) and its
    working folder, so relative output paths mean the same to them."""

    def __init__(self, count: int | None = None):
        count = worker_count() if count is None else count
        if count < 1:
            raise ValueError(f"count must be >= 1, got {count}")
        boot = _BOOT.format(path=list(sys.path), package=__package__)
        self._workers: list[subprocess.Popen] = []
        self._sent = False  # a run sent to the workers
        try:
            for _ in range(count):
                self._workers.append(subprocess.Popen([sys.executable, "-c", boot], stdin=subprocess.PIPE,
                                                      stdout=subprocess.PIPE, start_new_session=True))
        except OSError as exc:
            self.close()
            raise FigureWorkerError(f"could not start a figure worker: {exc}") from exc

    def plot_run(self, result: Any, out_dir: Path, fmt: str = "png", dpi: int = 120) -> list[Path]:
        """The files of ``rijke.plots.plot_run(result, out_dir, atomic_write, fmt, dpi)``,
        in its order, each worker drawing its part. Raises what a worker raised."""
        n = len(self._workers)
        for i, worker in enumerate(self._workers):
            self._send(worker, {"result": result, "out_dir": Path(out_dir), "fmt": fmt, "dpi": dpi, "part": (i, n)})
        answers = [self._receive(worker) for worker in self._workers]  # every answer read: the pipes stay in step
        for drawn, value in answers:
            if not drawn:
                raise value
        return [path for _, files in answers for path in files]

    def _send(self, worker: subprocess.Popen, job: dict) -> None:
        self._sent = True
        assert worker.stdin is not None  # started with pipes
        try:
            pickle.dump(job, worker.stdin, protocol=pickle.HIGHEST_PROTOCOL)
            worker.stdin.flush()
        except BrokenPipeError:
            raise FigureWorkerError(f"a figure worker has ended (exit code {worker.wait()})") from None

    def _receive(self, worker: subprocess.Popen) -> tuple[bool, Any]:
        assert worker.stdout is not None  # started with pipes
        try:
            return pickle.load(worker.stdout)
        except (EOFError, pickle.UnpicklingError):  # nothing, or half an answer
            raise FigureWorkerError(f"a figure worker ended without answering (exit code {worker.wait()})") from None

    def close(self) -> None:
        """End the workers: their stdin closed, they exit once their last answer is sent
        (an interrupted command's figures are written whole); workers that were never
        sent a run are stopped at once (a command that failed before drawing does not
        wait for their imports)."""
        for worker in self._workers:
            assert worker.stdin is not None and worker.stdout is not None  # started with pipes
            try:
                worker.stdin.close()
            except BrokenPipeError:
                pass
            if not self._sent:
                worker.terminate()
        for worker in self._workers:
            worker.wait()
            worker.stdout.close()  # type: ignore[union-attr]  # started with pipes (checked above)
        self._workers = []

    def __enter__(self) -> FigureWorkers:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


def serve() -> None:
    """A worker: imports the figure code, then draws its part of each run it is sent
    until its stdin ends. Every failure is an answer (an import failure the answer to
    every job); what the figure code prints goes to stderr, not into the answers."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the command line decides when a run ends
    jobs, answers = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr
    try:
        try:
            from .files import atomic_write
            from .rijke.plots import plot_run
            missing = None
        except Exception as exc:  # noqa: BLE001 - e.g. matplotlib absent: said in every answer
            missing = exc
        while (job := _next_job(jobs, answers)) is not None:
            answer: tuple[bool, Any]
            try:
                if missing is not None:
                    raise missing
                answer = (True, plot_run(atomic=atomic_write, **job))
            except Exception as exc:  # noqa: BLE001 - raised again by the command line
                answer = (False, _picklable(exc))
            if not _answer(answers, answer):
                break
    except BaseException as exc:  # noqa: BLE001 - one line, never a traceback; the command line sees the exit
        print(f"rijke-cosim: figure worker failed: {exc}", file=sys.stderr)
        sys.stderr.flush()
        os._exit(1)
    sys.stderr.flush()
    os._exit(0)  # every file is written and closed: nothing to tear down (matplotlib's is slow)


def _next_job(jobs, answers) -> dict | None:
    """The next job from ``jobs``; None when it ends, or after answering a job that could
    not be read (the stream is then out of step)."""
    try:
        return pickle.load(jobs)
    except EOFError:
        return None
    except Exception as exc:  # noqa: BLE001 - answered, then the worker ends
        _answer(answers, (False, _picklable(exc)))
        return None


def _answer(answers, answer: tuple[bool, Any]) -> bool:
    """Send ``answer``; False if the command line has gone."""
    try:
        pickle.dump(answer, answers, protocol=pickle.HIGHEST_PROTOCOL)
        answers.flush()
        return True
    except BrokenPipeError:
        return False


def _picklable(exc: Exception) -> Exception:
    """``exc`` if it survives pickling, else a RuntimeError with its type and message."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:  # noqa: BLE001 - an exception class that pickle cannot rebuild
        return RuntimeError(f"{type(exc).__name__}: {exc}")
