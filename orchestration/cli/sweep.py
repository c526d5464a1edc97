"""``rijke-cosim sweep``: a grid or Monte Carlo study on Dask, its table and figures."""
from __future__ import annotations

import argparse
from pathlib import Path

from .common import add_option, folder_to_write, positive_int, progress_wanted

REQUIRES = ("..sweep", "..config.study", "..rijke.plots", "..comparison")
"""The modules its handler imports (main imports them first, see __init__.py)."""


def register(commands) -> None:
    w = commands.add_parser("sweep", help="run a parameter study (grid or Monte Carlo) on Dask",
                            description="Run a grid or seeded Monte Carlo study on a Dask cluster; append each "
                                        "run's row to the study's table as it finishes.")
    w.add_argument("study", help="a shipped study (see 'list') or a .toml file")
    w.add_argument("--workers", type=positive_int, default=2, help="local worker processes (default 2)")
    w.add_argument("--scheduler", help="address of an existing Dask scheduler, e.g. tcp://127.0.0.1:8786")
    w.add_argument("--out", help="output folder (default results/<study>)")
    w.add_argument("--resume", action="store_true", help="skip the runs already in the table")
    add_option(w, "fmu-dir")
    w.set_defaults(func=handle, requires=REQUIRES)


def outcome_counts(rows: list[dict]) -> str:
    """How the runs of a study's table ended, every run counted once."""
    complete = [r for r in rows if r.get("status") == "complete"]
    converged = sum(1 for r in complete if r.get("converged_0.1pct") is True)
    return (f"{len(rows)} runs: {converged} converged to 0.1 %, {len(complete) - converged} complete but not "
            f"settled to 0.1 % by the horizon, {len(rows) - len(complete)} failed or diverged")


def handle(args: argparse.Namespace) -> int:
    from ..config.study import load_study
    from ..sweep import plot_study, read_table, run_study

    study = load_study(args.study)
    out_dir = folder_to_write("--out", args.out or Path("results") / study.name)
    fmu_dir = None if args.fmu_dir is None else folder_to_write("--fmu-dir", args.fmu_dir)
    try:
        table = run_study(study, out_dir, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                          fmu_dir=fmu_dir, progress=progress_wanted())
    except KeyboardInterrupt:
        raise KeyboardInterrupt(f"the finished runs are in {out_dir / (study.name + '.csv')}; the same command "
                                "with --resume runs the rest") from None
    rows = read_table(table)
    print(f"{study.name}: {outcome_counts(rows)}")
    print(f"  table: {table}")
    for f in plot_study(study, table):
        print(f"  figure: {f}")
    if study.comparison is not None:
        from ..comparison import write_comparison
        from ..sweep import study_caption

        for f in write_comparison(study, rows, out_dir, fmu_dir, study_caption(study, len(rows))):
            print(f"  comparison: {f}")
    return 0
