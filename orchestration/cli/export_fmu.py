"""``rijke-cosim export-fmu``: one run of a scenario as a single co-simulation FMU."""
from __future__ import annotations

import argparse

from .common import add_export_options, add_scenario_options, file_to_write, folder_to_write, scenario_of

REQUIRES = ("..container",)
"""The modules its handler imports (main imports them first, see __init__.py)."""


def register(commands) -> None:
    f = commands.add_parser("export-fmu", help="write a scenario's closed loop as one co-simulation FMU",
                            description="Write one run of a scenario (plant and controller, wired and "
                                        "parameterised) as a single FMI 2.0 co-simulation FMU, stepped "
                                        "Gauss-Seidel like 'run'; any FMI tool runs it with its DefaultExperiment.")
    add_scenario_options(f, "step", "stop-time", "plant-variant", "controller", "set", "fmu-dir")
    add_export_options(f, ".fmu")
    f.set_defaults(func=handle, requires=REQUIRES)


def handle(args: argparse.Namespace) -> int:
    from ..container import export_fmu

    output = file_to_write("-o", args.output)
    fmu_dir = None if args.fmu_dir is None else folder_to_write("--fmu-dir", args.fmu_dir)
    print(f"wrote {export_fmu(scenario_of(args), output, args.run, fmu_dir=fmu_dir)}")
    return 0
