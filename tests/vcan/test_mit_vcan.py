"""MIT-mode drives between two OS processes over SocketCAN vcan0: `sofntsm drive` (the plant side)
and `sofntsm control` (the controller side) with the MIT drive file, as tests/vcan/test_bridge_vcan.py
does for CiA 402 (the same commands; the drive file alone says which protocol).

- lockstep: the shortened paper scenario gives the direct loop's trace with the MIT codec, and the
  CAN log decodes with the setup's DBC to the torques sent;
- real time at 4 Hz: the master's own ticks are the time base (no SYNC);
- the drive process killed mid-run: the controller stops on the missing replies, "exit motor mode"
  on the bus.
"""

from __future__ import annotations

import json
import os
import signal
import time

import can
import numpy as np
import pytest

from tests.bridge.mit.conftest import mit_file
from tests.vcan.test_bridge_vcan import CHANNEL, PAPER, RUN_TIMEOUT, Process, read_trace, run_pair

pytestmark = pytest.mark.vcan

ENTER = bytes([0xFF] * 7 + [0xFC])
EXIT = bytes([0xFF] * 7 + [0xFD])


def direct_trace(config_path, duration_s: float):
    from bridge import protocols
    from bridge.drive_config import load_drive_config
    from core.hardware import DirectHardware
    from core.scenario import load_scenario
    from plant_fmu.plant import PlantFmu
    from sofntsm.run import run_with_hardware

    config = load_drive_config(config_path)
    scenario = load_scenario(PAPER).with_duration(duration_s)
    with PlantFmu() as plant:
        plant.set_parameters(scenario.plant_parameters)
        hardware = DirectHardware(plant, scenario.period_s, scenario.measurement(), None, scenario.actuation,
                                  codec=protocols.for_config(config).codec(config))
        return run_with_hardware(scenario, scenario.controller, hardware).result.trace


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("mit-lockstep")
    # Python under QEMU TCG pauses for hundreds of ms now and then: a wide reply time-out
    config = str(mit_file(tmp_path, {"reply_timeout_ms": "5000"}))
    control, drive = run_pair(CHANNEL, tmp_path, drive_args=("--drives", config),
                              control_args=("--drives", config, "--duration", "0.3",
                                            "--can-log", str(tmp_path / "can.log")))
    return tmp_path, config, control, drive


def test_lockstep_over_vcan_matches_the_direct_loop(lockstep_run):
    tmp_path, config, (code, out, err), (drive_code, drive_out, drive_err) = lockstep_run
    assert code == 0, out + err
    assert drive_code == 0, drive_out + drive_err  # --once: it ends when the master exits motor mode
    trace = read_trace(tmp_path / "run" / "trace.csv")
    expected = direct_trace(config, 0.3)
    assert len(trace["t"]) == 300
    for name in ("q", "qdot", "tau"):
        for j in (1, 2):
            assert np.array_equal(trace[f"{name}{j}"], expected[name][:, j - 1]), f"{name}{j}"
    report = json.loads((tmp_path / "run" / "bus.json").read_text())
    assert report["ignored_frames"] == {k: 0 for k in report["ignored_frames"]}
    summary = json.loads(next(line for line in drive_out.splitlines() if line.startswith('{"periods"')))
    assert summary["periods"] == 300 and summary["faults"] == []


def test_the_can_log_decodes_with_the_setups_dbc(lockstep_run):
    from bridge import protocols
    from bridge.drive_config import load_drive_config

    tmp_path, config, (code, out, err), _ = lockstep_run
    assert code == 0, out + err
    setup = load_drive_config(config)
    db = protocols.for_config(setup).database(setup)
    trace = read_trace(tmp_path / "run" / "trace.csv")
    torques: dict[int, list[float]] = {1: [], 2: []}
    replies = 0
    for msg in can.LogReader(str(tmp_path / "can.log")):
        if msg.is_error_frame:
            continue
        if msg.arbitration_id in torques and bytes(msg.data) not in (ENTER, EXIT):
            name = "shoulder" if msg.arbitration_id == 1 else "elbow"
            torques[msg.arbitration_id].append(db.decode_message(msg.arbitration_id, msg.data)[f"{name}_torque_ff"])
        elif msg.arbitration_id == 0:
            replies += db.decode_message(0, msg.data)["drive_id"] in (1, 2)
    assert replies >= 2 * 300
    # what went on the wire is the controller's torque within one step of the 12-bit field (0.122 N m)
    for j, sent in ((1, torques[1]), (2, torques[2])):
        assert len(sent) == 300
        assert np.all(np.abs(np.array(sent) - trace[f"tau{j}"]) < 500 / 4095)


def test_real_time_paced_by_the_masters_clock(tmp_path):
    # 4 Hz: with no SYNC from the kernel the period is the master's own, and under QEMU TCG one
    # period of the two processes (the drive steps the FMU and answers, the master computes) takes
    # about 100 ms: at 50 Hz the master's clock slipped every period (p50 96 ms). No controller holds
    # the arm at 4 Hz: what is shown is the timing, so no gravity and torques clamped to 0.5 N m keep
    # the arm slow (the velocity field ends at 2.5 rad/s)
    scenario = tmp_path / "paper_4hz.toml"
    scenario.write_text(f'include = "{PAPER}"\n[scenario]\nperiod_s = 0.25\nduration_s = 2.5\n'
                        '[plant]\ng = 0.0\nmax_step_s = 1e-3\n[hardware]\ntorque_limit_nm = [0.5, 0.5]\n')
    config = mit_file(tmp_path, {"period_s": "0.25", "reply_timeout_ms": "3000"})
    (code, out, err), (drive_code, drive_out, drive_err) = run_pair(
        CHANNEL, tmp_path, drive_args=("--mode", "realtime", "--drives", str(config)),
        control_args=("--mode", "realtime", "--drives", str(config)), scenario=scenario)
    assert code == 0, out + err
    report = json.loads((tmp_path / "run" / "bus.json").read_text())
    assert report["mode"] == "realtime" and report["periods"] == 10
    assert 225_000 <= report["timing"]["sync_period"]["p50_us"] <= 275_000  # the master's 250 ms ticks
    assert drive_code == 0, drive_out + drive_err


def test_drive_killed_mid_run_the_controller_stops_safely_in_time(tmp_path):
    config = mit_file(tmp_path, {"reply_timeout_ms": "1000"})
    drive = Process("drive", "--bus", f"socketcan:{CHANNEL}", "--drives", str(config), str(PAPER))
    control = None
    try:
        drive.wait_ready()
        with can.Bus(interface="socketcan", channel=CHANNEL,
                     can_filters=[{"can_id": 0x001, "can_mask": 0x7FF}]) as sniffer:
            control = Process("control", "--bus", f"socketcan:{CHANNEL}", "--drives", str(config),
                              "--out", str(tmp_path / "run"), str(PAPER))
            commands, deadline = 0, time.monotonic() + RUN_TIMEOUT
            while commands < 30 and time.monotonic() < deadline:  # the cyclic exchange is under way
                msg = sniffer.recv(1.0)
                commands += msg is not None and bytes(msg.data) not in (ENTER, EXIT)
            assert commands == 30, "the run did not start"
            os.kill(drive.proc.pid, signal.SIGKILL)  # our own child, by PID
            killed = time.monotonic()
            safe = None
            while safe is None and time.monotonic() < killed + 30:
                msg = sniffer.recv(1.0)
                if msg is not None and bytes(msg.data) == EXIT:
                    safe = time.monotonic()
        code, out, err = control.finish(120)
    finally:
        drive.kill()
        if control is not None:
            control.kill()
    assert safe is not None, out + err
    assert safe - killed < 1.0 + 2.0  # the reply time-out plus slack for TCG
    assert code == 3 and "safe stop" in err and "no reply from" in err, out + err
    trace = read_trace(tmp_path / "run" / "trace.csv")
    assert 29 <= len(trace["t"]) < 5000
