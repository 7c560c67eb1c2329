"""sofntsm: adaptive SOFNTSM control of robot arms against an FMU plant, over CAN or direct."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
from pathlib import Path

from sofntsm.cli_common import (EXIT_BAD_INPUT, EXIT_CODES_HELP, EXIT_FAILURE, EXIT_INTERRUPTED, EXIT_OK,  # noqa: F401
                                EXIT_SAFE_STOP, bad_input_errors, bus_argument, bus_modes, end_finished_process,
                                end_interrupted_process, fail, imports_uncollected, install_sigterm_handler,
                                is_setup_failure)

RERUN_HELP = ("Rerun trace: an .rrd file, 'spawn' (a local viewer) or a viewer URL; 'none' for no trace "
              "(default: an .rrd in the output folder)")
IN_PROCESS_BUS_HELP = ("direct: the plant FMU called in-process; virtual: the bus master and the virtual drives "
                       "of the drive file's protocol (--drives) in this process over python-can's in-process bus "
                       "(default); INTERFACE:CHANNEL: the same two over that bus. Two processes: `sofntsm drive` "
                       "and `sofntsm control`")
SHARED_BUS_HELP = ("INTERFACE:CHANNEL, the python-can bus shared with the other side: socketcan:vcan0, udp_multicast "
                   "(private network namespace only), virtual:NAME (within one process only); none with a "
                   "[[buses]] drive file (each bus on its channel in the file)")


def _report(args: argparse.Namespace) -> int:
    from sofntsm.report import RunFolderError, write_report

    if not (args.run_dir / "metrics.json").exists() and not any(args.run_dir.glob("*/metrics.json")):
        return fail("report", f"{args.run_dir}: not a run folder (no metrics.json in it or its subfolders)",
                    EXIT_BAD_INPUT)
    try:
        print(f"written: {write_report(args.run_dir, args.out)}")
    except RunFolderError as error:
        return fail("report", str(error), EXIT_BAD_INPUT)
    return EXIT_OK


def _scenario_options(parser: argparse.ArgumentParser, duration: bool = True) -> None:
    parser.add_argument("scenario", type=Path, help="scenario file (TOML)")
    if duration:
        parser.add_argument("--duration", type=float, metavar="S", help="simulated time (s), instead of the scenario's")


def _bus_options(parser: argparse.ArgumentParser, in_process: bool) -> None:
    """--bus, --mode, --drives: one meaning for every command (direct | virtual | INTERFACE:CHANNEL);
    the commands of one side of a bus need a bus (no default, direct refused)."""
    if in_process:
        parser.add_argument("--bus", type=bus_argument, default="virtual", metavar="direct|virtual|INTERFACE:CHANNEL",
                            help=IN_PROCESS_BUS_HELP)
    else:
        parser.add_argument("--bus", type=bus_argument, metavar="INTERFACE:CHANNEL",
                            help=SHARED_BUS_HELP)
    parser.add_argument("--mode", choices=bus_modes(), default="lockstep",
                        help="bus runs: lockstep (simulated time, one period per SYNC, as fast as possible) or "
                             "realtime (SYNC paced by the wall clock)")
    parser.add_argument("--drives", type=Path, metavar="FILE",
                        help="bus runs: drive configuration (TOML; default: the virtual two-link drives)")


def _output_options(parser: argparse.ArgumentParser, default_out: str) -> None:
    parser.add_argument("--out", type=Path, metavar="DIR", help=f"output folder (default: {default_out}); "
                        "an existing one is replaced only if sofntsm wrote it")
    parser.add_argument("--force", action="store_true",
                        help="replace --out even if sofntsm did not write it (never the current folder or one above)")
    parser.add_argument("--rerun", metavar="TARGET", help=RERUN_HELP)
    parser.add_argument("--can-log", type=Path, metavar="FILE.log",
                        help="bus runs: write every frame in candump format")


def build_parser() -> argparse.ArgumentParser:
    from controller.registry import CONTROLLERS
    from sofntsm import fmu_commands
    from sofntsm.bus_commands import control_command, drive_command
    from sofntsm.run_commands import compare_command, run_command, run_imports
    from sofntsm.study import cli as study_cli

    parser = argparse.ArgumentParser(prog="sofntsm", description=__doc__, epilog=EXIT_CODES_HELP)
    commands = parser.add_subparsers(dest="command", required=True)

    run = commands.add_parser("run", help="run a scenario and write its metrics and trace")
    _scenario_options(run)
    run.add_argument("--controller", choices=tuple(CONTROLLERS), help="controller (default: the scenario's)")
    _output_options(run, "runs/SCENARIO/CONTROLLER")
    _bus_options(run, in_process=True)
    run.set_defaults(handler=run_command, imports=run_imports)

    compare = commands.add_parser("compare", help="run a scenario with several controllers; print Table 4")
    _scenario_options(compare)
    compare.add_argument("--controllers", nargs="+", choices=tuple(CONTROLLERS),
                         help="controllers to compare (default: the paper's three)")
    compare.add_argument("--paper", action="store_true", help="also print the paper's Table 4 beside each value, "
                         "with the relative difference (and put it in the folder's report)")
    _output_options(compare, "runs/SCENARIO/compare")
    _bus_options(compare, in_process=True)
    compare.set_defaults(handler=compare_command, imports=run_imports)

    drive = commands.add_parser("drive", help="plant side: the virtual CiA 402 drives around the plant FMU")
    _scenario_options(drive, duration=False)
    _bus_options(drive, in_process=False)
    drive.add_argument("--once", action="store_true",
                       help="exit when the master ends its session (NMT stop after a run)")
    drive.add_argument("--idle-timeout", type=float, metavar="S",
                       help="exit after S seconds without a master's frame (default: never, but 5 s once a drive "
                            "has faulted; exit 3 after a fault)")
    drive.set_defaults(handler=drive_command)

    control = commands.add_parser("control", help="controller side: the bus master running a controller")
    _scenario_options(control)
    control.add_argument("--controller", choices=tuple(CONTROLLERS), help="controller (default: the scenario's)")
    _output_options(control, "runs/SCENARIO/CONTROLLER-bus")
    _bus_options(control, in_process=False)
    control.add_argument("--startup-timeout", type=float, default=10.0, metavar="S",
                         help="how long to wait for the drives to answer (default 10 s)")
    control.set_defaults(handler=control_command)

    study_cli.register(commands)

    report = commands.add_parser("report", help="PNG figures and a Table 4 Markdown table of a run folder")
    report.add_argument("run_dir", type=Path, help="a folder written by `sofntsm run` or `sofntsm compare`")
    report.add_argument("--out", type=Path, help="where to write (default: RUN_DIR/report)")
    report.set_defaults(handler=_report)

    fmu_commands.register(commands)
    return parser


def dispatch(args: argparse.Namespace, **handler_kwargs) -> int:
    """The command's handler, its errors turned into one line on stderr and the exit code."""
    try:
        return _handled(args, **handler_kwargs)
    except KeyboardInterrupt:  # (also while _handled imports what it needs)
        return fail(args.command, "interrupted", EXIT_INTERRUPTED)


def _handled(args: argparse.Namespace, **handler_kwargs) -> int:
    from core.hardware import SafeStop

    try:
        return args.handler(args, **handler_kwargs)
    except bad_input_errors() as error:
        return fail(args.command, str(error), EXIT_BAD_INPUT)
    except SafeStop as error:  # before the first period of a bus run (run_loop catches it from there on)
        return fail(args.command, f"safe stop: {error}", EXIT_SAFE_STOP)
    except Exception as error:
        if is_setup_failure(error):
            return fail(args.command, str(error), EXIT_FAILURE)
        raise


def main(argv: list[str] | None = None) -> int:
    own_process = argv is None  # the process of a command line, not a caller's main([...])
    code = _main(sys.argv[1:] if own_process else argv, own_process)
    if own_process:
        if code == EXIT_INTERRUPTED:
            end_interrupted_process()
        end_finished_process(code)
    return code


def _main(argv: list[str], own_process: bool = False) -> int:
    in_main_thread = threading.current_thread() is threading.main_thread()
    # first: SIGTERM while the parser imports the controllers (numpy) is an interruption too
    handler, previous = install_sigterm_handler(argv[0] if argv else "") if in_main_thread else (None, None)
    try:
        try:
            with imports_uncollected() if own_process else contextlib.nullcontext():
                args = build_parser().parse_args(argv)
                if own_process and getattr(args, "imports", None) is not None:
                    args.imports(args)  # the command's modules, with the parser's
        except KeyboardInterrupt:
            return fail(argv[0] if argv else "", "interrupted", EXIT_INTERRUPTED)
        if handler is not None:
            handler.begun = True  # from here on SIGTERM unwinds what the command started
        return dispatch(args)
    finally:
        if previous is not None:  # None: not ours to set (another thread, or a handler set outside Python)
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
