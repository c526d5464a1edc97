"""``rijke-cosim export-ssp``: one run of a scenario as an SSP 1.0 package."""
from __future__ import annotations

import argparse
from pathlib import Path

from .common import add_export_options, add_scenario_options, scenario_of

REQUIRES = ("..ssp",)
"""The modules its handler imports (main imports them first, see __init__.py)."""


def register(commands) -> None:
    x = commands.add_parser("export-ssp", help="write a scenario as an SSP 1.0 package (.ssp) with its FMUs",
                            description="Write one run of a scenario as an SSP 1.0 package with its FMUs.")
    add_scenario_options(x, "step", "stop-time", "plant-variant", "set")
    add_export_options(x, ".ssp")
    x.set_defaults(func=handle, requires=REQUIRES)


def handle(args: argparse.Namespace) -> int:
    from ..ssp import export_ssp

    print(f"wrote {export_ssp(scenario_of(args), Path(args.output), args.run)}")
    return 0
