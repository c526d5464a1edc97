"""``rijke-cosim max-step``: the largest communication step at which a scenario converges."""
from __future__ import annotations

import argparse

from .common import add_scenario_options, folder_to_write, scenario_of

REQUIRES = ("..studies",)
"""The modules its handler imports (main imports them first, see __init__.py)."""


def register(commands) -> None:
    m = commands.add_parser("max-step", help="find the largest communication step that still converges",
                            description="Scan the communication step h = horizon/n up from the scenario's step, "
                                        "then bisect: the largest h below which every step tried converges.")
    add_scenario_options(m, "algorithm", "plant-variant", "controller", "set", "fmu-dir")
    m.set_defaults(func=handle, requires=REQUIRES)


def handle(args: argparse.Namespace) -> int:
    from ..studies import largest_converging_step

    fmu_dir = None if args.fmu_dir is None else folder_to_write("--fmu-dir", args.fmu_dir)
    for limit in largest_converging_step(scenario_of(args), fmu_dir=fmu_dir):
        if limit.largest_step is None:
            print(f"{limit.run}: does not converge even at the scenario's step")
        else:
            failed = min((h for h, ok in limit.tried if not ok), default=float("nan"))
            print(f"{limit.run}: largest converging step {limit.largest_step:.6g} "
                  f"(next tried that failed: {failed:.6g}; {len(limit.tried)} runs)")
    return 0
