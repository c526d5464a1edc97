"""Parameter sweeps and Monte Carlo studies on Dask (``dask.distributed``).

A study (config/study.py reads it) names a base scenario and the runs to make of it.
Each run is one task; a process-based local cluster is the default (pythonfmu holds the
GIL, so threads would not run in parallel), an existing cluster is used with
``scheduler``. Every finished run is appended to ``<out>/<study>.csv`` at once, so an
interrupted sweep keeps what it finished and ``resume`` skips those runs. A run that
fails or diverges is a row with its status and error, never the end of the sweep.
"""
from __future__ import annotations

import csv
import logging
import math
import os
import signal
from collections.abc import Iterable
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from .config.scenario import Scenario, ScenarioError
from .config.study import Study, StudyError, apply, base_scenario
from .cosim.errors import RunError
from .rijke.summary import STUDY_METRICS as METRICS

STABILITY_METRICS = ("spectral_radius",)
"""A study with ``stability = true`` also has, per row, the spectral radius of the coupled
step at the row's step, linearised about the settled loop at the scenario's own step
(stability_analysis.py: ``rijke-cosim stability`` for one step)."""


def metrics(study: Study) -> tuple[str, ...]:
    """The columns a study's table has after its keys."""
    return (*METRICS, *STABILITY_METRICS) if study.stability else METRICS

RETRIES = 2
"""How often a run is started again when its worker dies before it finishes."""

log = logging.getLogger("rijke_cosim.sweep")


_POOL = None
"""The instances a worker keeps between its runs (cosim/pool.py), made at its first run."""


class _OnPurpose(logging.Filter):
    """Drops the warnings about values given to one component only (config/system.py)
    that a study sets on purpose: its keys and its set (``keys``), or all of them."""

    def __init__(self, keys: set[str] | None = None):
        super().__init__()
        self.keys = keys

    def filter(self, record: logging.LogRecord) -> bool:
        one_sided = getattr(record, "one_sided", None)
        return one_sided is None or (self.keys is not None and one_sided not in self.keys)


@contextmanager
def _quiet_about(keys: set[str] | None):
    config_log = logging.getLogger("rijke_cosim.config")
    on_purpose = _OnPurpose(keys)
    config_log.addFilter(on_purpose)
    try:
        yield
    finally:
        config_log.removeFilter(on_purpose)


def run_one(scenario: Scenario, run_id: str, values: dict[str, Any], fmu_dir: Path | str | None,
            stability: bool = False) -> dict[str, Any]:
    """One run of a study (a Dask task): its row, whatever happens. A worker's runs reuse
    its FMU instances (reset between runs; a reset costs far less than instantiating).
    With ``stability``, also the row's spectral radius (STABILITY_METRICS)."""
    global _POOL
    from .cosim.pool import InstancePool
    from .rijke.summary import summarize
    from .run import run_cosimulation

    _POOL = _POOL or InstancePool()
    row: dict[str, Any] = {"run_id": run_id, **values}
    try:
        with _quiet_about(None):  # said once, for the whole study, by _prepare
            result = run_cosimulation(apply(scenario, values), fmu_dir=None if fmu_dir is None else Path(fmu_dir),
                                      pool=_POOL)
        summary = summarize(result)
        row.update({k: summary.get(k) for k in METRICS})
    except Exception as exc:  # noqa: BLE001 - a failed run is a row, not the end of the sweep
        row.update({k: None for k in METRICS})
        row.update(status="error", error=f"{type(exc).__name__}: {exc}")
    if stability:
        row["spectral_radius"] = _spectral_radius(scenario, values, fmu_dir)
    return row


def _spectral_radius(scenario: Scenario, values: dict[str, Any], fmu_dir: Path | str | None) -> float | None:
    """rho at the row's step, about the loop settled at the scenario's own step; None where
    that loop cannot be linearised (its run at its own step fails or diverges)."""
    from .stability_analysis import stability

    at_own_step = apply(scenario, {k: v for k, v in values.items() if k != "step"})
    step = float(values.get("step", at_own_step.experiment.step))
    try:
        with _quiet_about(None):
            [found] = stability(at_own_step, [step], None if fmu_dir is None else Path(fmu_dir))
    except (RunError, ScenarioError, ValueError):
        return None
    return found.spectral_radius[0]


def _finished(table: Path, columns: list[str]) -> tuple[set[str], int]:
    """The run ids of the table's whole rows, and how many rows were dropped: a last row
    without its newline (torn by a crash or a full disk) or with the wrong number of
    fields. The file is cut back to its whole rows, so that the sweep appends to them."""
    if not table.exists():
        return set(), 0
    data = table.read_bytes()
    whole = data[: data.rfind(b"\n") + 1]
    lines = whole.decode("utf-8", errors="replace").splitlines(keepends=True)
    if not lines or next(csv.reader([lines[0]])) != columns:
        raise StudyError(f"{table}: its header is not this study's ({', '.join(columns)}); "
                         "move it away or run without --resume")
    kept, done = [lines[0]], set()
    for line in lines[1:]:
        row = next(csv.reader([line]), [])
        if len(row) == len(columns):
            kept.append(line)
            done.add(row[0])
    dropped = (len(lines) - len(kept)) + (len(whole) < len(data))
    if dropped:
        table.write_text("".join(kept))
    return done, dropped


def check_plots(study: Study) -> None:
    """Each of the study's [[plots]] names columns its table will have: x, y and facet
    among the study's keys, the value among its keys and metrics. StudyError if not."""
    where = study.source or study.name
    for i, plot in enumerate(study.plots, start=1):
        for axis in ("x", "y", "facet"):
            name = plot.get(axis)
            if name is not None and name not in study.keys:
                raise StudyError(f"{where}: plots[{i}].{axis} = {name!r} is not a key the study varies; "
                                 f"its keys: {', '.join(study.keys)}")
        if plot["value"] not in (*study.keys, *metrics(study)):
            raise StudyError(f"{where}: plots[{i}].value = {plot['value']!r} is no column of the table; "
                             f"the metrics: {', '.join(metrics(study))}")


def _prepare(study: Study, fmu_dir: Path) -> Scenario:
    """The base scenario with the study's fixed values; FMUs built for every size used.
    Every run's values are checked first (a value the scenario refuses, a variable no
    component has): a study that cannot run a row does not start."""
    from .run import prepare_system

    base = base_scenario(study)
    checked: dict[tuple, Scenario] = {}
    for run_id, values in study.runs:
        try:
            scenario = apply(base, values)
        except ScenarioError as exc:
            raise StudyError(f"{study.source or study.name}: run {run_id} ({_describe(values)}): {exc}") from None
        size = (*scenario.build_options.values(), *(str(c.model or c.fmu) for c in scenario.components.values()))
        if size not in checked:  # FMUs built once per size and model, here, not in every worker at once
            try:
                with _quiet_about(set(study.keys) | set(study.overrides)):  # warned once, not what it sets
                    prepare_system(scenario, fmu_dir=fmu_dir)
            except RunError as exc:
                raise StudyError(f"{study.source or study.name}: run {run_id} ({_describe(values)}): {exc}") from None
            checked[size] = scenario
    return base


def _describe(values: dict[str, Any]) -> str:
    return ", ".join(f"{k} = {v!r}" for k, v in values.items())


def run_study(
    study: Study,
    out_dir: Path,
    workers: int = 2,
    scheduler: str | None = None,
    resume: bool = False,
    fmu_dir: Path | None = None,
    progress: bool = False,
) -> Path:
    """Run every run of ``study`` on Dask; return the table's path (``<out>/<name>.csv``)."""
    from dask.distributed import as_completed
    from tqdm import tqdm

    from .build import default_fmu_dir

    if workers < 1:
        raise StudyError(f"--workers must be >= 1, got {workers}")
    check_plots(study)
    out_dir = Path(out_dir)
    table = out_dir / f"{study.name}.csv"
    columns = ["run_id", *study.keys, *metrics(study)]
    fmu_dir = Path(fmu_dir or default_fmu_dir()).resolve()
    base = _prepare(study, fmu_dir)
    # the cluster first: a scheduler that is not there leaves the folder and its table as they were
    client, cluster = _client(scheduler, workers)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        done, dropped = _finished(table, columns) if resume else (set(), 0)
        if not resume and table.exists():
            table.unlink()
        todo = [(run_id, values) for run_id, values in study.runs if run_id not in done]
        if resume:
            torn = f"; dropped {dropped} torn row{'s' if dropped != 1 else ''}, run again" if dropped else ""
            log.info("resume: %d of %d runs are in %s, %d to run%s", len(study.runs) - len(todo), len(study.runs),
                     table, len(todo), torn)
        with open(table, "a", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
            if f.tell() == 0:
                writer.writeheader()
            futures = {client.submit(run_one, base, run_id, values, str(fmu_dir), study.stability,
                                     key=f"{study.name}-{run_id}", pure=False, retries=RETRIES): (run_id, values)
                       for run_id, values in todo}
            bar = tqdm(total=len(study.runs), initial=len(study.runs) - len(todo), desc=study.name, unit="run",
                       disable=not progress)
            # this client's loop, not the default client's: a program's own client (the
            # default, or made after this one) may close while the sweep runs
            for future in as_completed(futures, loop=client.loop):
                writer.writerow({k: _tidy(v) for k, v in _row(future, *futures[future]).items()})
                f.flush()
                os.fsync(f.fileno())  # a finished run survives an interrupted sweep
                bar.update()
            bar.close()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return table


def _client(scheduler: str | None, workers: int):
    """(client, cluster): a client of the scheduler at ``scheduler``, or of a new local
    cluster of ``workers`` processes (then also returned, to be closed). Neither becomes
    the default client: a program's own client stays its default while the sweep runs."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, set_as_default=False), None
    # the workers ignore Ctrl-C (it is inherited): the sweep ends in this process, once
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        # no dashboard; the scheduler's own HTTP server (it always has one) on a free
        # loopback port, so that a busy 8787 costs no warning
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                               silence_logs=40)
    finally:
        signal.signal(signal.SIGINT, previous)
    return Client(cluster, set_as_default=False), cluster


def _tidy(value: Any) -> Any:
    """Floats with 12 significant digits: 17.9, not 17.900000000000002 (a time n h)."""
    return f"{value:.12g}" if isinstance(value, float) else value


def _row(future, run_id: str, values: dict[str, Any]) -> dict[str, Any]:
    """A finished task's row; a task that failed even after its retries (its worker died
    each time) is an error row, never the end of the sweep."""
    try:
        return future.result()
    except Exception as exc:  # noqa: BLE001 - e.g. distributed.KilledWorker
        return {"run_id": run_id, **values, **{k: None for k in (*METRICS, *STABILITY_METRICS)}, "status": "error",
                "error": f"{type(exc).__name__}: {exc} (after {RETRIES} retries)"}


def read_table(table: Path) -> list[dict[str, Any]]:
    """The study table with numbers as numbers and empty cells as None."""
    def value(text: str):
        if text == "":
            return None
        if text in ("True", "False"):
            return text == "True"
        try:
            return float(text)
        except ValueError:
            return text

    with open(table, newline="") as f:
        return [{k: value(v) for k, v in row.items()} for row in csv.DictReader(f)]


def iter_numbers(rows: Iterable[dict[str, Any]], key: str) -> list[float]:
    return [float(r[key]) for r in rows if isinstance(r.get(key), float) and math.isfinite(r[key])]


def study_caption(study: Study, rows: int) -> str:
    """What a reader needs to place a study's figure: the study, its scenario, its design
    (the keys a grid varies; a Monte Carlo sample's size and seed), what it fixes."""
    grid = [key for key in study.keys if key not in study.sampled]
    design = ", ".join(part for part in (f"a grid over {', '.join(grid)}" if grid else "",
                                         f"a Monte Carlo sample over {', '.join(study.sampled)}"
                                         if study.sampled else "") if part)
    if grid and study.sampled:
        design = design.replace(", a Monte Carlo", ", each point with the same Monte Carlo", 1)
    fixed = f"; fixed: {', '.join(f'{k} = {v}' for k, v in study.overrides.items())}" if study.overrides else ""
    return f"study {study.name}: {rows} runs of scenario {study.scenario}, {design}{fixed}"


def plot_study(study: Study, table: Path) -> list[Path]:
    """The figures the study asks for ([[plots]]), next to its table."""
    from .files import atomic_write
    from .rijke.plots import plot_study_histogram, plot_study_map

    rows = read_table(table)
    caption = study_caption(study, len(rows))
    files = []
    for i, plot in enumerate(study.plots):
        kind = plot.get("kind")
        path = table.with_name(f"{study.name}_{kind}{i + 1}.png")
        if kind == "map":
            files.append(plot_study_map(rows, plot["x"], plot["y"], plot["value"], path, plot.get("facet"),
                                        atomic_write, caption))
        elif kind == "histogram":
            files.append(plot_study_histogram(rows, plot["value"], path, atomic_write, caption))
        else:
            raise StudyError(f"plots: unknown kind {kind!r} (map, histogram)")
    return files
