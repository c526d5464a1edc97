"""``rijke-cosim list``: the shipped scenarios and studies."""
from __future__ import annotations

import argparse

REQUIRES = ("..config.scenario", "..config.study")
"""The modules its handler imports (main imports them first, see __init__.py)."""


def register(commands) -> None:
    ls = commands.add_parser("list", help="list the shipped scenarios and studies",
                             description="List the shipped scenarios and studies with their descriptions.")
    ls.set_defaults(func=handle, requires=REQUIRES)


def handle(args: argparse.Namespace) -> int:
    from ..config.scenario import available_scenarios, load_scenario
    from ..config.study import available_studies, load_study

    print("scenarios (rijke-cosim run NAME):")
    for name in available_scenarios():
        s = load_scenario(name)
        runs = f" (runs: {', '.join(r.name for r in s.runs)})" if s.runs else ""
        print(f"  {name:<24} {s.description}{runs}")
    print("studies (rijke-cosim sweep NAME):")
    for name in available_studies():
        study = load_study(name)
        print(f"  {name:<24} {len(study.runs)} runs of {study.scenario}: {study.description}")
    return 0
