"""``rijke-cosim export-ssp``: one run of a scenario as an SSP 1.0 package."""
from __future__ import annotations

import argparse

from .common import add_export_options, add_scenario_options, file_to_write, folder_to_write, scenario_of

REQUIRES = ("..ssp",)
"""The modules its handler imports (main imports them first, see __init__.py)."""


def register(commands) -> None:
    x = commands.add_parser("export-ssp", help="write a scenario as an SSP 1.0 package (.ssp) with its FMUs",
                            description="Write one run of a scenario as an SSP 1.0 package with its FMUs.")
    add_scenario_options(x, "step", "stop-time", "plant-variant", "controller", "set", "fmu-dir")
    add_export_options(x, ".ssp")
    x.add_argument("--standalone", action="store_true",
                   help="package FMUs that carry their Python runtime (for hosts on machines without Python)")
    x.set_defaults(func=handle, requires=REQUIRES)


def handle(args: argparse.Namespace) -> int:
    from ..ssp import export_ssp

    output = file_to_write("-o", args.output)
    fmu_dir = None if args.fmu_dir is None else folder_to_write("--fmu-dir", args.fmu_dir)
    print(f"wrote {export_ssp(scenario_of(args), output, args.run, fmu_dir=fmu_dir, standalone=args.standalone)}")
    return 0
