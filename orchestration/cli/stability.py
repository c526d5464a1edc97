"""``rijke-cosim stability``: the spectral radius of the coupled step over communication steps."""
from __future__ import annotations

import argparse
from pathlib import Path

from .common import add_figure_options, add_scenario_options, folder_to_write, scenario_of

REQUIRES = ("..stability_analysis",)
"""The modules its handler imports (main imports them first, see __init__.py)."""


def register(commands) -> None:
    s = commands.add_parser(
        "stability", help="the spectral radius of the coupled step over the communication step",
        description="Linearise the co-simulation's step map about each run's end state at every step given; "
                    "write stability.json (spectral radius, largest stable step, dominant eigenvalues) and a figure.")
    add_scenario_options(s, "algorithm", "plant-variant", "controller", "set", "fmu-dir")
    s.add_argument("--steps", type=float, nargs="+", metavar="H",
                   help="the communication steps, each dividing the horizon (default: the horizon over 10000, "
                        "5000, 2500, 1000, 500, 400, 250, 200, 160, 125 and 100: 0.005 ... 0.5 for case1)")
    s.add_argument("--out", help="output folder (default results/<scenario>_stability)")
    add_figure_options(s)
    s.set_defaults(func=handle, requires=REQUIRES)


def handle(args: argparse.Namespace) -> int:
    from ..stability_analysis import check_steps, default_steps, stability, write_stability

    scenario = scenario_of(args)
    steps = check_steps(scenario, args.steps or default_steps(scenario))  # before any folder is made
    out_dir = folder_to_write("--out", args.out or Path("results") / f"{scenario.name}_stability")
    fmu_dir = None if args.fmu_dir is None else folder_to_write("--fmu-dir", args.fmu_dir)
    maps = stability(scenario, steps, fmu_dir)
    paths = write_stability(maps, out_dir, args.format, args.dpi)
    for m in maps:
        limit = m.largest_stable_step
        radii = ", ".join(f"{h:g}: {r:.4f}" for h, r in zip(m.steps, m.spectral_radius, strict=True))
        print(f"{m.run}: spectral radius by step {radii}")
        print(f"  largest stable step {limit:.4g}" if limit is not None
              else f"  stable at every step given (up to {max(m.steps):g})")
    print(f"  results in {paths[0]} and {paths[1].name}")
    return 0
