"""Draw the figures the documentation shows, into docs/figures/ (committed: the docs site
is built without running co-simulations):

    stability_case1.png   ``rijke-cosim stability case1``'s figure, rho(h)
    adaptive_case2.png    case2 over 12 time units with the adaptive algorithm at
                          TOL 1e-3: the modes, and the step it took against time

    python tools/docs_figures.py [--fmu-dir DIR]

Each is what the command named above draws or records, at the docs' resolution; rerun
after a change of the model, the controller or the algorithms.
"""
from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rijke_cosim import load_scenario, run  # noqa: E402
from rijke_cosim.orchestration.stability_analysis import stability, write_stability  # noqa: E402

FIGURES = Path(__file__).resolve().parents[1] / "docs" / "figures"
DPI = 100


def stability_figure(fmu_dir: Path | None) -> Path:
    with tempfile.TemporaryDirectory(prefix="rijke_docs_") as tmp:
        [figure] = [p for p in write_stability(stability(load_scenario("case1"), fmu_dir=fmu_dir), Path(tmp),
                                               dpi=DPI) if p.suffix == ".png"]
        return Path(shutil.copy(figure, FIGURES / "stability_case1.png"))


def adaptive_figure(fmu_dir: Path | None) -> Path:
    tolerance = 1e-3
    scenario = load_scenario("case2").with_overrides(stop_time=12.0, algorithm="adaptive", tolerance=tolerance)
    [result] = run(scenario, fmu_dir=fmu_dir)
    rows, taken = result.rows, result.settings["adaptive"]
    t = rows["time"]
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(7.5, 5.0), layout="constrained")
    for i in (1, 2):
        top.plot(t, rows[f"plant.eta[{i}]"], lw=0.8, label=f"η{i}")
    top.set_ylabel("η")
    bottom.step(t[1:], np.diff(t), where="pre", lw=0.8, color="k")
    bottom.set_yscale("log")
    bottom.set_ylabel("step h")
    bottom.set_xlabel("t")
    for axis in (top, bottom):
        axis.axvspan(10.0, 11.0, color="0.9", zorder=0, label="disturbance" if axis is top else None)
    top.legend(loc="center right")
    fig.suptitle(f"case2, adaptive, TOL {tolerance:g}, h ≤ {scenario.experiment.step:g}: "
                 f"{taken['accepted_steps']:,} accepted steps ({taken['rejected_steps']} rejected)", fontsize=10)
    path = FIGURES / "adaptive_case2.png"
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmu-dir", type=Path, help="where the FMUs are built (default: the cache folder)")
    args = parser.parse_args()
    FIGURES.mkdir(exist_ok=True)
    for draw in (stability_figure, adaptive_figure):
        print(draw(args.fmu_dir))


if __name__ == "__main__":
    main()
