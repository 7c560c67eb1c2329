"""The ODrive CANSimple bridge between two OS processes over SocketCAN vcan0: `sofntsm drive` (the
virtual axes around the plant) and `sofntsm control` (the master), both with the ODrive drive file.

- lockstep: the paper scenario (shortened: Python under QEMU TCG is slow) gives the direct loop's
  trace with the ODrive codec, and the CAN log decodes with the setup's DBC to the values sent;
- real time at 20 Hz: the master's requests paced by the wall clock;
- the drive process killed mid-run: the controller reaches its safe stop (zero torque, IDLE) in time.
"""

from __future__ import annotations

import json
import math
import os
import signal
import struct
import time

import can
import numpy as np
import pytest

from tests.vcan.test_bridge_vcan import CHANNEL, PAPER, RUN_TIMEOUT, ROOT, Process, read_trace, run_pair

pytestmark = pytest.mark.vcan

ODRIVE_FILE = ROOT / "bridge" / "drives" / "odrive_two_link.toml"


def odrive_file(tmp_path, **timing) -> str:
    text = ODRIVE_FILE.read_text()
    for key, value in timing.items():
        line = next(line for line in text.splitlines() if line.startswith(f"{key} = "))
        text = text.replace(line, f"{key} = {value}")
    path = tmp_path / "odrive.toml"
    path.write_text(text)
    return str(path)


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("odrive-lockstep")
    # the watchdogs run on the wall clock even in lockstep, and Python under QEMU TCG pauses for
    # hundreds of ms now and then, seconds on a loaded host (the axis watchdog expired at t = 0 with
    # 3000 ms): wide time-outs here (their own tests are in tests/bridge/odrive). Heartbeats at
    # ODrive's default 100 ms, not the file's 10 ms: with the kernel's default receive buffer the CAN
    # log held 292 of 300 requests on a loaded host (its socket now asks for a larger one, and says
    # what the kernel dropped)
    config = odrive_file(tmp_path, heartbeat_msg_rate_ms=100, heartbeat_timeout_ms=30_000, watchdog_timeout_ms=30_000,
                         reply_timeout_ms=30_000)
    control, drive = run_pair(CHANNEL, tmp_path, drive_args=("--drives", config),
                              control_args=("--drives", config, "--duration", "0.3", "--rerun", "none",
                                            "--can-log", str(tmp_path / "can.log")))
    return tmp_path, config, control, drive


def test_lockstep_over_vcan_matches_the_direct_loop(lockstep_run):
    from bridge.drive_config import load_drive_config
    from tests.bridge.conftest import run_direct
    from core.scenario import load_scenario

    tmp_path, config, (code, out, err), (drive_code, drive_out, drive_err) = lockstep_run
    assert code == 0, out + err
    assert drive_code == 0, drive_out + drive_err  # --once: it ends with the master's session
    trace = read_trace(tmp_path / "run" / "trace.csv")
    expected = run_direct(load_scenario(PAPER).with_duration(0.3), load_drive_config(config)).trace
    assert len(trace["t"]) == 300
    for name in ("q", "qdot", "tau"):
        for j in (1, 2):
            assert np.array_equal(trace[f"{name}{j}"], expected[name][:, j - 1]), f"{name}{j}"
    report = json.loads((tmp_path / "run" / "bus.json").read_text())
    assert report["ignored_frames"] == {k: 0 for k in report["ignored_frames"]}


def test_the_can_log_of_the_run_decodes_with_the_dbc(lockstep_run):
    from bridge import protocols
    from bridge.drive_config import load_drive_config

    tmp_path, config, (code, out, err), _ = lockstep_run
    assert code == 0, out + err
    trace = read_trace(tmp_path / "run" / "trace.csv")
    drives = load_drive_config(config)
    db = protocols.for_config(drives).database(drives)
    ids = {m.frame_id for m in db.messages}
    decoded: dict[str, list[dict]] = {}
    requests = 0
    for msg in can.LogReader(str(tmp_path / "can.log")):
        if msg.is_remote_frame:
            requests += msg.arbitration_id == 0x29
        elif msg.arbitration_id in ids and not msg.is_error_frame:
            message = db.get_message_by_frame_id(msg.arbitration_id)
            decoded.setdefault(message.name, []).append(message.decode(msg.data))
    assert requests == 300, err  # one remote request per period: the time base (a log missing frames says why there)
    turns_per_rad = 50 / (2 * math.pi)
    assert [f["Pos_Estimate"] for f in decoded["shoulder_Get_Encoder_Estimates"]] == \
        [f32(q * turns_per_rad) for q in trace["q1"]]
    assert [f["Pos_Estimate"] for f in decoded["elbow_Get_Encoder_Estimates"]] == \
        [f32(-q * turns_per_rad) for q in trace["q2"]]  # mirrored
    # the torque the controller computed, at the motor (1/50 of the joint's), float32; the first
    # and the last of the run's frames are the start-up's and the stop's zeros
    shoulder = [f["Input_Torque"] for f in decoded["shoulder_Set_Input_Torque"]]
    assert shoulder[1:301] == [f32(tau / 50) for tau in trace["tau1"]] and shoulder[0] == shoulder[-1] == 0.0
    states = [f["Axis_Requested_State"] for f in decoded["shoulder_Set_Axis_State"]]
    assert states == ["CLOSED_LOOP_CONTROL", "IDLE"]


def test_real_time_at_20_hz(tmp_path):
    # 20 Hz: Python under QEMU TCG cannot serve 1 kHz; at 50 Hz the master's work, the drive
    # process's answer and the plant step (one vCPU for both processes) took over the 20 ms period
    scenario = tmp_path / "paper_20hz.toml"
    scenario.write_text(f'include = "{PAPER}"\n[scenario]\nperiod_s = 0.05\nduration_s = 1.0\n')
    config = odrive_file(tmp_path, period_us=50000, heartbeat_msg_rate_ms=50, heartbeat_timeout_ms=30_000,
                         watchdog_timeout_ms=30_000, reply_timeout_ms=30_000)
    # the master's requests as the kernel stamped them on vcan0 (queued in this socket meanwhile)
    with can.Bus(interface="socketcan", channel=CHANNEL, can_filters=[{"can_id": 0x29, "can_mask": 0x7FF}]) as sniffer:
        (code, out, err), (drive_code, drive_out, drive_err) = run_pair(
            CHANNEL, tmp_path, drive_args=("--mode", "realtime", "--drives", config),
            control_args=("--mode", "realtime", "--drives", config, "--rerun", "none"), scenario=scenario)
        requests = [msg.timestamp for msg in iter(lambda: sniffer.recv(0.0), None) if msg.is_remote_frame]
    assert code == 0, out + err
    report = json.loads((tmp_path / "run" / "bus.json").read_text())
    assert report["mode"] == "realtime" and report["periods"] == 20 and len(requests) == 20
    # paced by the wall clock: period k's requests are due at the previous due + 50 ms, or, when the
    # master comes later than a whole period past that, at once, the m whole periods missed counted
    # as skipped (S in all; per such stall the due moves by (1 + m) to (2 + m) periods). Each request
    # goes out after its due, by less than a period and the drain. So the first to the last request
    # span (19 + S) to (19 + 2 S + 1) periods, +- the drain: on a quiet machine (S = 0) 19 periods of
    # 50 ms within one; on a loaded one the misses the master reports cover the
    # time. A master running ahead of its clock, one that slips by its work (15-50 ms a period here)
    # without counting it, or one with another period fails.
    skipped = report["timing"]["skipped_periods"]
    span = (requests[-1] - requests[0]) / 0.05
    assert 19 + skipped - 1.5 < span < 19 + 2 * skipped + 1.5, (span, skipped, np.diff(requests))
    assert drive_code == 0, drive_out + drive_err


def test_drive_killed_mid_run_the_controller_stops_safely_in_time(tmp_path):
    config = odrive_file(tmp_path, heartbeat_timeout_ms=500, reply_timeout_ms=1000, watchdog_timeout_ms=3000)
    drive = Process("drive", "--bus", f"socketcan:{CHANNEL}", "--drives", config, str(PAPER))
    control = None
    try:
        drive.wait_ready()
        with can.Bus(interface="socketcan", channel=CHANNEL,
                     can_filters=[{"can_id": 0x29, "can_mask": 0x7FF}, {"can_id": 0x27, "can_mask": 0x7FF},
                                  {"can_id": 0x2E, "can_mask": 0x7FF}]) as sniffer:
            control = Process("control", "--bus", f"socketcan:{CHANNEL}", "--drives", config, "--rerun", "none",
                              "--out", str(tmp_path / "run"), str(PAPER))
            replies, deadline = 0, time.monotonic() + RUN_TIMEOUT
            while replies < 30 and time.monotonic() < deadline:  # the cyclic exchange is under way
                msg = sniffer.recv(1.0)
                replies += msg is not None and msg.arbitration_id == 0x29 and not msg.is_remote_frame
            assert replies == 30, "the run did not start"
            os.kill(drive.proc.pid, signal.SIGKILL)  # our own child, by PID
            killed = time.monotonic()
            safe = zero_torque = None
            while safe is None and time.monotonic() < killed + 30:
                msg = sniffer.recv(1.0)
                if msg is None:
                    continue
                if msg.arbitration_id == 0x2E:
                    zero_torque = bytes(msg.data) == bytes(8)
                elif msg.arbitration_id == 0x27 and msg.data[0] == 1:
                    safe = time.monotonic()  # Set_Axis_State IDLE: the safe stop
        code, out, err = control.finish(120)
    finally:
        drive.kill()
        if control is not None:
            control.kill()
    assert safe is not None, out + err
    assert safe - killed < 1.0 + 2.0  # the reply time-out (the first to expire) plus slack for TCG
    assert zero_torque  # the torque frame just before IDLE
    assert code == 3 and "safe stop" in err, out + err
    trace = read_trace(tmp_path / "run" / "trace.csv")
    assert 29 <= len(trace["t"]) < 5000
