"""`sofntsm fmu build`: the two-link arm FMU from its C sources, or (--urdf) the FMU of the serial arm
a URDF describes; either rebuilt only when what goes into it changed. Prints the FMU's path."""

from __future__ import annotations

import argparse
from pathlib import Path

from sofntsm.cli_common import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_OK, fail


def register(commands) -> None:
    fmu = commands.add_parser("fmu", help="the plant FMU").add_subparsers(dest="fmu_command", required=True)
    build = fmu.add_parser("build", help="build the plant FMU: the two-link arm's, or a URDF arm's (--urdf)")
    build.add_argument("--urdf", type=Path, metavar="FILE",
                       help="a serial arm of revolute and prismatic joints (up to 12): build its FMU instead of "
                            "the two-link arm's")
    build.add_argument("--fmi", type=int, choices=(3, 2), default=3, help="FMI version (default 3)")
    build.add_argument("-o", "--output", type=Path, help="FMU file to write (default: the user cache)")
    build.add_argument("--force", action="store_true", help="rebuild even if the FMU is up to date")
    build.set_defaults(handler=fmu_build_command)


def fmu_build_command(args: argparse.Namespace) -> int:
    from plant_fmu.build import FmuBuildError, build_fmu

    try:
        if args.urdf is None:
            path = build_fmu(args.fmi, args.output, force=args.force)
        else:
            from plant_fmu.urdf.build import build_urdf_fmu
            from plant_fmu.urdf.urdf_reader import UrdfError

            try:
                path = build_urdf_fmu(args.urdf, args.fmi, args.output, force=args.force)
            except UrdfError as error:
                return fail("fmu build", str(error), EXIT_BAD_INPUT)
    except FmuBuildError as error:
        return fail("fmu build", str(error), EXIT_FAILURE)
    print(path)
    return EXIT_OK
