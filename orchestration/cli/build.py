"""``rijke-cosim build``: the built-in FMUs (or those named), of the sizes asked for."""
from __future__ import annotations

import argparse

from .common import add_option, folder_to_write, positive_int

REQUIRES = ("..build",)
"""The modules its handler imports (main imports them first, see __init__.py)."""


def register(commands) -> None:
    from ..config.choices import FMI_VERSIONS, MODEL_NAMES

    b = commands.add_parser("build", help="build the FMUs (into the cache folder runs use, or --fmu-dir)",
                            description="Build the built-in FMUs (the plant and the three controllers, or "
                                        "those --model names); print where they are.")
    b.add_argument("--model", action="append", choices=MODEL_NAMES, default=None,
                   help="build this model only (repeat for several; default all)")
    b.add_argument("--modes", type=positive_int, default=2, help="number of acoustic modes N (default 2)")
    b.add_argument("--actuators", type=positive_int, default=None, help="number of actuators K (default N)")
    b.add_argument("--sensors", type=positive_int, default=4, help="number of sensors S >= N (default 4)")
    b.add_argument("--fmi-version", choices=FMI_VERSIONS, default="2.0",
                   help="FMI version of the FMUs (default 2.0; 3.0 names them *_fmi3.fmu)")
    b.add_argument("--standalone", action="store_true",
                   help="FMUs that carry their Python runtime, for hosts on machines without Python "
                        "(named *_standalone.fmu; about 35 MB each)")
    add_option(b, "fmu-dir")
    b.add_argument("--out", dest="fmu_dir", help=argparse.SUPPRESS)  # its name before --fmu-dir, as every command has
    b.set_defaults(func=handle, requires=REQUIRES)


def handle(args: argparse.Namespace) -> int:
    from ..build import RECIPES, BuildOptions, build_fmu, default_fmu_dir, fmu_file_name
    from ..standalone import host_needs

    options = BuildOptions(args.modes, args.actuators or args.modes, args.sensors, fmi_version=args.fmi_version,
                           standalone=args.standalone)
    options.validate()
    out = folder_to_write("--fmu-dir", args.fmu_dir or default_fmu_dir())
    for model in dict.fromkeys(args.model or RECIPES):
        path = build_fmu(model, options, out / fmu_file_name(model, options))  # the name runs look for
        sizes = f"N={options.modes}, K={options.actuators}, S={options.sensors}"
        print(f"built {path} (FMI {options.fmi_version}, {sizes})")
        if options.standalone:
            print(f"  carries its Python runtime ({path.stat().st_size / 1e6:.0f} MB); {host_needs(path)}")
    return 0
