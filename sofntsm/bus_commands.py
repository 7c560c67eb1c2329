"""`sofntsm drive` and `sofntsm control`: the plant side and the controller side as two processes
on one python-can bus (--bus INTERFACE:CHANNEL; `virtual` only within one process, as the tests
run them). Exit codes and failure lines are sofntsm.cli_common's."""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import threading
import time
from pathlib import Path

from sofntsm.cli_common import (EXIT_INTERRUPTED, EXIT_OK, EXIT_SAFE_STOP, check_outputs, check_run_length, fail,
                                load_run_scenario, report_run, shared_bus_spec, tracing)


def _drive_config(args: argparse.Namespace, n_joints: int):
    from bridge.drive_config import DriveConfigError
    from bridge.inprocess import resolve_drive_config

    config = resolve_drive_config(args.drives, n_joints)
    if config.buses:  # a process per bus and side is not built: the in-process run composes the buses
        raise DriveConfigError(config.path, "buses", "several buses run in one process only (sofntsm run --bus virtual)")
    return config


@contextlib.contextmanager
def _signals_set(stop: threading.Event, received: list[int]):
    """SIGTERM and SIGINT end the drive loop (noted in `received`) rather than interrupt it, so the
    drives close and report; the handlers before are restored after. Only the main thread sets them."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def note(signum, frame) -> None:
        received.append(signum)
        stop.set()

    previous = {sig: signal.signal(sig, note) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            if handler is not None:  # None: set outside Python, not ours to restore
                signal.signal(sig, handler)


# --- plant side ----------------------------------------------------------------------------------
def drive_command(args: argparse.Namespace, stop: threading.Event | None = None) -> int:
    from bridge.bus import open_bus
    from bridge.protocols import for_config
    from bridge.timing import freeze_collector, release_collector
    from sofntsm.run import configure_plant

    spec = shared_bus_spec(args.bus)
    scenario = load_run_scenario(args)
    config = _drive_config(args, scenario.n_joints)
    bus = open_bus(spec, config.bitrate, fd=config.fd, data_bitrate=config.data_bitrate)
    stop = stop or threading.Event()
    received: list[int] = []
    try:
        with _signals_set(stop, received), scenario.plant.open() as plant:
            configure_plant(plant, scenario)
            drives = for_config(config).virtual_drives(bus, plant, config, scenario.measurement(), args.mode)
            drives.boot()
            print(f"READY drives {', '.join(map(str, config.node_ids))} on {spec}", flush=True)
            if args.mode == "realtime":
                freeze_collector()
            last, heard, abandoned = time.monotonic(), False, None
            while not stop.is_set():
                if drives.poll(0.05):
                    last, heard = time.monotonic(), True
                elif (idle_s := _idle_timeout_s(args, drives)) is not None and time.monotonic() - last > idle_s:
                    abandoned = _abandoned(drives, heard, idle_s)
                    break
                if args.once and drives.all_released:
                    break
            if args.mode == "realtime":
                release_collector()
            drives.close()
    finally:
        bus.shutdown()
    report = drives.report
    # a protocol's report may say what it holds (summary()); CiA 402's has the fields below
    summary = report.summary() if hasattr(report, "summary") else {
        "syncs": report.syncs, "tpdos_sent": report.tpdos_sent, "rpdos_taken": report.rpdos_taken,
        "clamped": report.clamped, "ignored_frames": report.wire.as_dict(), "faults": [vars(f) for f in report.faults]}
    print(json.dumps(summary), flush=True)
    if received:
        return fail("drive", "interrupted", EXIT_INTERRUPTED)
    if abandoned:
        return fail("drive", abandoned, EXIT_SAFE_STOP)
    return EXIT_SAFE_STOP if report.faults else EXIT_OK


FAULT_IDLE_TIMEOUT_S = 5.0  # a faulted drive without --idle-timeout waits this long for a master, then exits


def _faulted(drives) -> bool:
    return bool(getattr(drives.report, "faults", ()))


def _abandoned(drives, heard: bool, idle_s: float) -> str | None:
    """Why an idle drive command ends in its fault exit (3), None for a clean end (0). The rule: a
    drive that has faulted, or whose master was heard and went quiet without ending its session
    (no NMT stop: the master killed), was abandoned; one that never heard a master, or whose master
    ended its session, just idled. Its own frames echoed back are never a master (VirtualDrives.poll)."""
    if _faulted(drives):
        return f"no master heard for {idle_s:g} s after the fault"
    if heard and not drives.all_released:
        return f"no master heard for {idle_s:g} s during its session (the master gone without ending it)"
    return None


def _idle_timeout_s(args: argparse.Namespace, drives) -> float | None:
    """How long the drive command waits without a master's frame: --idle-timeout, or once a drive
    has faulted (its master killed, say) FAULT_IDLE_TIMEOUT_S; None: for ever."""
    if args.idle_timeout is not None:
        return args.idle_timeout
    return FAULT_IDLE_TIMEOUT_S if _faulted(drives) else None


# --- controller side -----------------------------------------------------------------------------
def control_command(args: argparse.Namespace) -> int:
    from sofntsm.run import write_bus_json, write_run_dir
    from sofntsm.trace_writer import trace_extra_writer, trace_writer

    spec = shared_bus_spec(args.bus)
    scenario = load_run_scenario(args)
    config = _drive_config(args, scenario.n_joints)
    controller = args.controller or scenario.controller
    out_dir = args.out or Path("runs") / scenario.name / f"{controller}-bus"
    check_outputs(args, out_dir)
    check_run_length(scenario, args, out_dir=out_dir)
    traced = tracing(args)
    with trace_writer(traced, args.rerun, args.mode) as background:  # forked before the bus is opened
        run = _control(args, spec, scenario, config, controller)
        writers = (write_bus_json, trace_extra_writer(args.rerun, background)) if traced else (write_bus_json,)
        write_run_dir(run, out_dir, extra_writers=writers, force=args.force)
    return report_run("control", run, str(spec), out_dir)


def _control(args: argparse.Namespace, spec, scenario, config, controller: str):
    """The run with the bus master as its hardware; the bus closed after, whatever happens."""
    from bridge.bus import open_bus
    from bridge.canlog import CanLogRecorder
    from bridge.protocols import for_config
    from sofntsm.run import add_bus_results, run_with_hardware

    # `virtual` real time: the master needs its own periodic SYNCs as its time base
    bus = open_bus(spec, config.bitrate, receive_own_messages=args.mode == "realtime" and spec.interface == "virtual",
                   fd=config.fd, data_bitrate=config.data_bitrate)
    recorder = None
    try:
        master = for_config(config).master(bus, config, scenario.period_s, actuation=scenario.actuation, mode=args.mode,
                              torque_limit_nm=scenario.torque_limit_nm, startup_timeout_s=args.startup_timeout,
                              bus_name=str(spec))
        recorder = CanLogRecorder(spec, args.can_log) if args.can_log else None
        try:
            run = run_with_hardware(scenario, controller, master)
        finally:
            master.close()
    finally:
        if recorder is not None:
            recorder.close()
        bus.shutdown()
    add_bus_results(run, master, args.mode)
    return run
