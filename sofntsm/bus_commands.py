"""`sofntsm drive` and `sofntsm control`: the plant side and the controller side as two processes
on python-can buses: one (--bus INTERFACE:CHANNEL), or, for a drive file with [[buses]], each bus
on its channel in the file (no --bus): `drive` serves every bus's virtual drives around one plant
(bridge.shared_plant), `control` runs one master per bus composed (bridge.multibus). `virtual` works
only within one process, as the tests run them. Exit codes and failure lines are sofntsm.cli_common's."""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import threading
import time
from pathlib import Path

from sofntsm.cli_common import (EXIT_INTERRUPTED, EXIT_OK, EXIT_SAFE_STOP, CommandError, check_outputs,
                                check_run_length, fail, load_run_scenario, report_run, shared_bus_spec, tracing)


def _drive_config(args: argparse.Namespace, n_joints: int):
    from bridge.inprocess import resolve_drive_config

    return resolve_drive_config(args.drives, n_joints)


def _bus_specs(args: argparse.Namespace, config) -> list[tuple[str, object, object]]:
    """Per bus: (its name, its BusSpec, the config of its joints). A [bus] file: the one bus --bus
    names; a [[buses]] file: each bus on its channel in the file, and no --bus."""
    from bridge.bus import BusSpec
    from bridge.drive_config import DriveConfigError

    if not config.buses:
        if args.bus is None:
            raise CommandError("--bus INTERFACE:CHANNEL: give the bus shared with the other side (socketcan:vcan0, ...)")
        spec = shared_bus_spec(args.bus)
        return [(str(spec), spec, config)]
    if args.bus is not None:
        raise DriveConfigError(config.path, "buses", f"several buses, each on its channel in the file: leave out "
                               f"--bus ({args.bus})")
    unnamed = [layout.name for layout in config.buses if not layout.channel]
    if unnamed:
        raise DriveConfigError(config.path, "buses", f"{', '.join(unnamed)}: no channel (give each bus its "
                               "channel = \"INTERFACE:CHANNEL\")")
    return [(layout.name, BusSpec.parse(layout.channel), sub) for layout, sub in config.bus_configs()]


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
    scenario = load_run_scenario(args)
    config = _drive_config(args, scenario.n_joints)
    buses = _bus_specs(args, config)
    stop = stop or threading.Event()
    received: list[int] = []
    with _signals_set(stop, received):
        if len(buses) == 1:
            report, abandoned = _serve_one(args, scenario, *buses[0][1:], stop)
            reports = [report]
            print(json.dumps(_summary(report)), flush=True)
        else:
            reports, abandoned = _serve_buses(args, scenario, config, buses, stop)
            print(json.dumps({"buses": {name: _summary(report) for (name, _, _), report in zip(buses, reports)}}),
                  flush=True)
    if received:
        return fail("drive", "interrupted", EXIT_INTERRUPTED)
    if abandoned:
        return fail("drive", abandoned, EXIT_SAFE_STOP)
    return EXIT_SAFE_STOP if any(report.faults for report in reports) else EXIT_OK


def _summary(report) -> dict:
    # a protocol's report may say what it holds (summary()); CiA 402's has the fields below
    return report.summary() if hasattr(report, "summary") else {
        "syncs": report.syncs, "tpdos_sent": report.tpdos_sent, "rpdos_taken": report.rpdos_taken,
        "clamped": report.clamped, "ignored_frames": report.wire.as_dict(), "faults": [vars(f) for f in report.faults]}


def _serve_one(args: argparse.Namespace, scenario, spec, config, stop: threading.Event):
    """One bus's drives around the plant, polled in this thread: (their report, why abandoned or None)."""
    from bridge.bus import open_bus
    from bridge.protocols import for_config
    from bridge.timing import freeze_collector, release_collector
    from sofntsm.run import configure_plant

    bus = open_bus(spec, config.bitrate, fd=config.fd, data_bitrate=config.data_bitrate)
    try:
        with scenario.plant.open() as plant:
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
                elif (idle_s := _idle_timeout_s(args, [drives])) is not None and time.monotonic() - last > idle_s:
                    abandoned = _abandoned([drives], heard, idle_s)
                    break
                if args.once and drives.all_released:
                    break
            if args.mode == "realtime":
                release_collector()
            drives.close()
    finally:
        bus.shutdown()
    return drives.report, abandoned


class _BusDrives(threading.Thread):
    """One bus's virtual drives polled in a thread of their own (a bus's drives wait in the shared
    plant's step for the other buses' drives: each bus needs its own thread); when a master's frame
    last came."""

    def __init__(self, name: str, drives, stop: threading.Event):
        super().__init__(name=f"drives {name}", daemon=True)
        self.drives, self.stop = drives, stop
        self.last, self.heard = time.monotonic(), False

    def run(self) -> None:
        while not self.stop.is_set():
            if self.drives.poll(0.05):
                self.last, self.heard = time.monotonic(), True


def _serve_buses(args: argparse.Namespace, scenario, config, buses, stop: threading.Event):
    """Every bus's drives around one plant (bridge.shared_plant), each bus polled in its thread, until
    stop, --once (every bus's master released its drives) or the idle time-out: the drives' reports
    per bus, and why abandoned or None."""
    from bridge.bus import open_bus
    from bridge.protocols import for_config
    from bridge.shared_plant import SharedPlant
    from bridge.timing import freeze_collector, release_collector
    from sofntsm.run import configure_plant

    opened, threads, all_drives = [], [], []
    served = threading.Event()  # the threads' stop: this command's stop, or its own end
    try:
        for _, spec, sub in buses:
            opened.append(open_bus(spec, sub.bitrate, fd=sub.fd, data_bitrate=sub.data_bitrate))
        with scenario.plant.open() as plant:
            configure_plant(plant, scenario)
            shared = SharedPlant(plant, scenario.measurement(), [layout.joints for layout in config.buses],
                                 [name for name, _, _ in buses])
            for b, ((name, spec, sub), bus) in enumerate(zip(buses, opened)):
                drives = for_config(sub).virtual_drives(bus, shared.view(b), sub, shared.measurement_view(b), args.mode)
                drives.boot()
                all_drives.append(drives)
                threads.append(_BusDrives(name, drives, served))
            print("READY drives " + "; ".join(f"{name}: {', '.join(map(str, sub.node_ids))} on {spec}"
                                              for name, spec, sub in buses), flush=True)
            if args.mode == "realtime":
                freeze_collector()
            for thread in threads:
                thread.start()
            abandoned = None
            while not stop.wait(0.05):
                idle_s = _idle_timeout_s(args, all_drives)
                if idle_s is not None and time.monotonic() - max(t.last for t in threads) > idle_s:
                    abandoned = _abandoned(all_drives, any(t.heard for t in threads), idle_s)
                    break
                if args.once and all(drives.all_released for drives in all_drives):
                    break
            served.set()
            shared.fail("the drive command ends")  # no bus's drives wait in the plant for another's
            for thread in threads:
                thread.join(5.0)
            if args.mode == "realtime":
                release_collector()
            for drives in all_drives:
                drives.close()
    finally:
        served.set()
        for bus in opened:
            bus.shutdown()
    return [drives.report for drives in all_drives], abandoned


FAULT_IDLE_TIMEOUT_S = 5.0  # a faulted drive without --idle-timeout waits this long for a master, then exits


def _faulted(all_drives) -> bool:
    return any(getattr(drives.report, "faults", ()) for drives in all_drives)


def _abandoned(all_drives, heard: bool, idle_s: float) -> str | None:
    """Why an idle drive command ends in its fault exit (3), None for a clean end (0). The rule: drives
    of which one has faulted, or whose master was heard and went quiet without ending its session
    (no NMT stop: the master killed), were abandoned; those that never heard a master, or whose
    master ended its session, just idled. Their own frames echoed back are never a master
    (VirtualDrives.poll). all_drives: one bus's drives, or every bus's."""
    if _faulted(all_drives):
        return f"no master heard for {idle_s:g} s after the fault"
    if heard and not all(drives.all_released for drives in all_drives):
        return f"no master heard for {idle_s:g} s during its session (the master gone without ending it)"
    return None


def _idle_timeout_s(args: argparse.Namespace, all_drives) -> float | None:
    """How long the drive command waits without a master's frame: --idle-timeout, or once a drive
    has faulted (its master killed, say) FAULT_IDLE_TIMEOUT_S; None: for ever."""
    if args.idle_timeout is not None:
        return args.idle_timeout
    return FAULT_IDLE_TIMEOUT_S if _faulted(all_drives) else None


# --- controller side -----------------------------------------------------------------------------
def control_command(args: argparse.Namespace) -> int:
    from sofntsm.run import write_bus_json, write_run_dir
    from sofntsm.trace_writer import trace_extra_writer, trace_writer

    scenario = load_run_scenario(args)
    config = _drive_config(args, scenario.n_joints)
    buses = _bus_specs(args, config)
    controller = args.controller or scenario.controller
    out_dir = args.out or Path("runs") / scenario.name / f"{controller}-bus"
    check_outputs(args, out_dir)
    check_run_length(scenario, args, out_dir=out_dir)
    traced = tracing(args)
    with trace_writer(traced, args.rerun, args.mode) as background:  # forked before the bus is opened
        run = _control(args, buses, scenario, config, controller)
        writers = (write_bus_json, trace_extra_writer(args.rerun, background)) if traced else (write_bus_json,)
        write_run_dir(run, out_dir, extra_writers=writers, force=args.force)
    return report_run("control", run, ", ".join(str(spec) for _, spec, _ in buses), out_dir)


def _control(args: argparse.Namespace, buses, scenario, config, controller: str):
    """The run with the bus master (one per bus, composed: bridge.multibus) as its hardware; the buses
    closed after, whatever happens. In real time on several buses whose periodic sends are threads
    of python-can's, those sends go in step (bridge.multibus_inprocess.in_step_sends)."""
    from bridge.bus import open_bus
    from bridge.canlog import CanLogRecorder
    from bridge.multibus import compose_masters
    from bridge.multibus_inprocess import can_log_of_bus, in_step_sends
    from bridge.protocols import for_config
    from sofntsm.run import add_bus_results, run_with_hardware

    in_step = in_step_sends(args.mode, [spec for _, spec, _ in buses])
    opened, recorders, master = [], [], None
    try:
        for name, spec, sub in buses:
            # `virtual` real time: the master needs its own periodic SYNCs as its time base
            bus = open_bus(spec, sub.bitrate, receive_own_messages=args.mode == "realtime" and spec.interface == "virtual",
                           fd=sub.fd, data_bitrate=sub.data_bitrate)
            opened.append(in_step.bus(bus) if in_step is not None else bus)
        options = dict(actuation=scenario.actuation, mode=args.mode, torque_limit_nm=scenario.torque_limit_nm,
                       startup_timeout_s=args.startup_timeout)
        if len(buses) == 1:
            master = for_config(config).master(opened[0], config, scenario.period_s, bus_name=buses[0][0], **options)
        else:
            master = compose_masters(config, opened, scenario.period_s, **options)
        if args.can_log:
            recorders = [CanLogRecorder(spec, args.can_log if len(buses) == 1 else can_log_of_bus(args.can_log, name))
                         for name, spec, _ in buses]
        try:
            run = run_with_hardware(scenario, controller, master)
        finally:
            master.close()
    finally:
        for recorder in recorders:
            recorder.close()
        for bus in opened:
            bus.shutdown()
    add_bus_results(run, master, args.mode)
    return run
