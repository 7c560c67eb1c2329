"""The bus commands of the `sofntsm` CLI: the plant side and the controller side as two processes.

    sofntsm drive   --bus INTERFACE:CHANNEL [--drives FILE] [--mode M] [--once] SCENARIO
    sofntsm control --bus INTERFACE:CHANNEL [--drives FILE] [--mode M] [--controller NAME]
                    [--duration S] [--out DIR] [--can-log FILE.log] SCENARIO

`register(subcommands)` adds them to an argparse subparsers object. Exit codes as sofntsm.cli's:
0 done, 1 failure (drives not coming up, bus errors), 2 bad input (scenario, drive configuration,
bus specification, a bus load the bitrate cannot carry), 3 the run ended in its safe stop (the
trace up to that point is written all the same)."""

from __future__ import annotations

import argparse
import importlib.util
import json
import signal
import sys
import threading
import time
from pathlib import Path

from bridge.bus import BusConfigError, BusSpec, open_bus
from bridge.busload import BusLoadError
from bridge.drive_config import DEFAULT_DRIVE_CONFIG, DriveConfigError
from bridge.timing import MODES, PeriodError

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT, EXIT_SAFE_STOP = 0, 1, 2, 3  # as sofntsm.cli
BAD_INPUT = (DriveConfigError, BusConfigError, BusLoadError, PeriodError)


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", type=Path, help="scenario file (TOML)")
    parser.add_argument("--bus", required=True, type=BusSpec.parse, metavar="INTERFACE:CHANNEL",
                        help="python-can bus: socketcan:vcan0, udp_multicast (private network namespace only), "
                             "virtual:NAME (this process only)")
    parser.add_argument("--drives", type=Path, default=DEFAULT_DRIVE_CONFIG,
                        help="drive configuration (TOML; default: the virtual two-link drives)")
    parser.add_argument("--mode", choices=MODES, default="lockstep",
                        help="lockstep: simulated time, one period per SYNC; realtime: SYNC paced by the wall clock")


def register(subcommands) -> None:
    drive = subcommands.add_parser("drive", help="plant side: the virtual CiA 402 drives around the plant FMU")
    _common(drive)
    drive.add_argument("--once", action="store_true",
                       help="exit when the master ends its session (NMT stop after a run)")
    drive.add_argument("--idle-timeout", type=float, metavar="S", help="exit after S seconds without a frame")
    drive.set_defaults(handler=drive_command)

    control = subcommands.add_parser("control", help="controller side: the bus master running a controller")
    _common(control)
    control.add_argument("--controller", help="controller (default: the scenario's)")
    control.add_argument("--duration", type=float, help="simulated time (s), instead of the scenario's")
    control.add_argument("--out", type=Path, help="output folder (default: runs/SCENARIO/CONTROLLER-bus)")
    control.add_argument("--can-log", type=Path, metavar="FILE.log", help="write every frame in candump format")
    control.add_argument("--rerun", metavar="TARGET",
                         help="Rerun trace: an .rrd file, 'spawn' or a viewer URL; 'none' for no trace "
                              "(default: trace.rrd in the output folder)")
    control.add_argument("--startup-timeout", type=float, default=10.0, metavar="S",
                         help="how long to wait for the drives to answer (default 10 s)")
    control.set_defaults(handler=control_command)


def _fail(command: str, message: str, code: int) -> int:
    print(f"sofntsm {command}: {message}", file=sys.stderr)
    return code


def _scenario_and_config(args):
    from bridge.inprocess import resolve_drive_config
    from core.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if getattr(args, "duration", None) is not None:
        scenario = scenario.with_duration(args.duration)
    return scenario, resolve_drive_config(args.drives, scenario.n_joints)


# --- plant side ----------------------------------------------------------------------------------
def drive_command(args: argparse.Namespace, stop: threading.Event | None = None) -> int:
    from bridge.drive import VirtualDrives
    from bridge.timing import freeze_collector, release_collector
    from plant_fmu.plant import PlantFmu
    from sofntsm.run import configure_plant
    from core.scenario import ScenarioError

    try:
        scenario, config = _scenario_and_config(args)
        bus = open_bus(args.bus, config.bitrate)
    except (ScenarioError, *BAD_INPUT) as error:
        return _fail("drive", str(error), EXIT_BAD_INPUT)
    stop = stop or threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: stop.set())
    try:
        with PlantFmu() as plant:
            configure_plant(plant, scenario)
            drives = VirtualDrives(bus, plant, config, scenario.measurement(), args.mode)
            drives.boot()
            print(f"READY drives {', '.join(map(str, config.node_ids))} on {args.bus}", flush=True)
            if args.mode == "realtime":
                freeze_collector()
            last = time.monotonic()
            while not stop.is_set():
                if drives.poll(0.05):
                    last = time.monotonic()
                elif args.idle_timeout is not None and time.monotonic() - last > args.idle_timeout:
                    break
                if args.once and drives.all_released:
                    break
            if args.mode == "realtime":
                release_collector()
            drives.close()
    except ScenarioError as error:
        return _fail("drive", str(error), EXIT_BAD_INPUT)
    finally:
        bus.shutdown()
    report = drives.report
    print(json.dumps({"syncs": report.syncs, "tpdos_sent": report.tpdos_sent, "rpdos_taken": report.rpdos_taken,
                      "clamped": report.clamped, "ignored_frames": report.wire.as_dict(),
                      "faults": [vars(f) for f in report.faults]}), flush=True)
    return EXIT_SAFE_STOP if report.faults else EXIT_OK


# --- controller side -----------------------------------------------------------------------------
def control_command(args: argparse.Namespace) -> int:
    from controller.registry import CONTROLLERS
    from core.scenario import ScenarioError
    from sofntsm.trace_writer import trace_writer

    try:
        scenario, config = _scenario_and_config(args)
        controller = args.controller or scenario.controller
        if controller not in CONTROLLERS:
            raise ScenarioError(args.scenario, "--controller", f"{controller!r} is not one of: {', '.join(CONTROLLERS)}")
    except (ScenarioError, *BAD_INPUT) as error:
        return _fail("control", str(error), EXIT_BAD_INPUT)
    traced = args.rerun != "none" and importlib.util.find_spec("rerun") is not None
    with trace_writer(traced, args.rerun, args.mode) as background:  # forked before the bus is opened
        return _control(args, scenario, config, controller, traced, background)


def _control(args: argparse.Namespace, scenario, config, controller: str, traced: bool, background) -> int:
    from bridge.canlog import CanLogRecorder
    from bridge.master import Cia402Master, DriveSetupError, format_report
    from core.hardware import SafeStop
    from sofntsm.run import run_summary, run_with_hardware, timing_series, write_bus_json, write_run_dir
    from sofntsm.trace_writer import trace_extra_writer

    try:
        # `virtual` real time: the master needs its own periodic SYNCs as its time base
        bus = open_bus(args.bus, config.bitrate,
                       receive_own_messages=args.mode == "realtime" and args.bus.interface == "virtual")
    except BAD_INPUT as error:
        return _fail("control", str(error), EXIT_BAD_INPUT)
    recorder = None
    try:
        master = Cia402Master(bus, config, scenario.period_s, scenario.actuation, args.mode,
                              torque_limit_nm=scenario.torque_limit_nm, startup_timeout_s=args.startup_timeout,
                              bus_name=str(args.bus))
        recorder = CanLogRecorder(args.bus, args.can_log) if args.can_log else None
        try:
            run = run_with_hardware(scenario, controller, master)
        finally:
            master.close()
    except BAD_INPUT as error:
        return _fail("control", str(error), EXIT_BAD_INPUT)
    except DriveSetupError as error:
        return _fail("control", str(error), EXIT_FAILURE)
    except SafeStop as error:  # before the first period (run_loop catches it from there on)
        return _fail("control", f"safe stop: {error}", EXIT_SAFE_STOP)
    finally:
        if recorder is not None:
            recorder.close()
        bus.shutdown()
    report = master.report()
    out_dir = args.out or Path("runs") / scenario.name / f"{controller}-bus"

    if args.mode == "realtime":
        run.wall_series = timing_series(master.times)
    run.bus_report = report
    writers = (write_bus_json, trace_extra_writer(args.rerun, background)) if traced else (write_bus_json,)
    write_run_dir(run, out_dir, extra_writers=writers)
    summary = run_summary(run)
    print(f"{scenario.name}: {controller} over {args.bus}, {summary['duration_s']:g} s simulated in "
          f"{run.wall_time_s:.2f} s")
    print(format_report(report))
    print(f"written: {out_dir}")
    if run.result.safe_stop:
        return _fail("control", f"safe stop: {run.result.safe_stop}", EXIT_SAFE_STOP)
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """`python -m sofntsm.bus_commands drive|control ...`: the same commands without the rest of the CLI."""
    parser = argparse.ArgumentParser(prog="python -m sofntsm.bus_commands", description=__doc__.splitlines()[0])
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.handler(args)


if __name__ == "__main__":
    sys.exit(main())
