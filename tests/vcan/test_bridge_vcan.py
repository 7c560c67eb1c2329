"""The CAN bridge between two OS processes over SocketCAN vcan0: `drive` (the plant side) and
`control` (the controller side), as `python -m sofntsm.cli drive|control` (the `sofntsm drive/control` commands).

- lockstep: the paper scenario (shortened: Python under QEMU TCG is slow) gives the direct loop's
  trace, and the CAN log captured during the run decodes with the project's DBC to the values sent;
- real time: SYNC from the kernel's BCM (python-can's send_periodic on socketcan), its period seen
  by the master;
- the drive process killed mid-run: the controller reaches its safe stop within the timeouts.
"""

from __future__ import annotations

import csv
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import can
import cantools
import numpy as np
import pytest

from tests.drive_files import drive_config

pytestmark = pytest.mark.vcan

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "scenarios" / "paper.toml"
# bounds that only turn a hang into a failure: importing numpy, fmpy, canopen and loading the FMU
# under TCG takes ~1 min, and a loaded machine slows the guest several times (with the host's cores
# shared by 8 busy processes, 180 s for READY and 400 s for a run were not enough)
READY_TIMEOUT = 600.0
RUN_TIMEOUT = 900.0
# the start-up's SDO exchange with a drive process that a loaded host slows several times (the drive
# file's 1000 ms is for a quiet machine); the SDO time-out's own tests are in tests/bridge
SDO_TIMEOUT_MS = 10_000
CHANNEL = "vcan0"  # tests/vcan/conftest.py skips these tests when it is not usable


class Process:
    """A child process; killed (own child, by PID) if it outlives its test."""

    def __init__(self, *argv: str):
        self.proc = subprocess.Popen([sys.executable, "-m", "sofntsm.cli", *argv], cwd=ROOT,
                                     stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True)
        self.lines: queue.Queue[str | None] = queue.Queue()
        self.out: list[str] = []
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        for line in self.proc.stdout:
            self.out.append(line.rstrip("\n"))
            self.lines.put(line.rstrip("\n"))
        self.lines.put(None)

    def wait_ready(self) -> None:
        deadline = time.monotonic() + READY_TIMEOUT
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=max(0.1, deadline - time.monotonic()))
            except queue.Empty:
                break
            if line is None:
                pytest.fail(f"drive process ended before READY: {self.finish(10)}")
            if line.startswith("READY"):
                return
        pytest.fail(f"drive process not READY within {READY_TIMEOUT} s")

    def finish(self, timeout: float) -> tuple[int, str, str]:
        self.proc.wait(timeout=timeout)
        time.sleep(0.1)  # the pump thread takes the last lines
        return self.proc.returncode, "\n".join(self.out), self.proc.stderr.read()

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def read_trace(path: Path) -> dict[str, np.ndarray]:
    with open(path) as file:
        rows = list(csv.reader(file))
    data = np.array(rows[1:], dtype=float)
    return {name: data[:, i] for i, name in enumerate(rows[0])}


def run_pair(channel: str, tmp_path: Path, drive_args=(), control_args=(), scenario=PAPER):
    drive = Process("drive", "--bus", f"socketcan:{channel}", "--once", *drive_args, str(scenario))
    try:
        drive.wait_ready()
        control = Process("control", "--bus", f"socketcan:{channel}", "--out", str(tmp_path / "run"),
                          "--startup-timeout", "120", *control_args, str(scenario))
        try:
            control_result = control.finish(RUN_TIMEOUT)
        finally:
            control.kill()
        try:
            drive_result = drive.finish(60)
        except subprocess.TimeoutExpired:  # --once: it waits for a session; the control's result says why
            drive.kill()
            drive_result = (None, "\n".join(drive.out), "the drive did not end within 60 s of the control")
    finally:
        drive.kill()
    return control_result, drive_result


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory):
    """One lockstep run of the two processes, for the trace and the CAN log tests."""
    tmp_path = tmp_path_factory.mktemp("lockstep")
    # the heartbeat, the TPDOs and the drive's SYNC are watched on the wall clock even in lockstep,
    # and Python under QEMU TCG pauses for hundreds of ms now and then (seconds on a loaded host):
    # wide time-outs here (their own tests are in tests/bridge)
    config = str(drive_config(tmp_path, heartbeat_timeout_ms=30_000, tpdo_timeout_ms=5000,
                              lockstep_sync_timeout_ms=10_000, sdo_timeout_ms=SDO_TIMEOUT_MS))
    control, drive = run_pair(CHANNEL, tmp_path, drive_args=("--drives", config),
                              control_args=("--drives", config, "--duration", "0.3",
                                            "--can-log", str(tmp_path / "can.log")))
    return tmp_path, control, drive


def direct_trace(duration_s: float):
    from bridge.cia402.codec import Cia402Codec
    from bridge.drive_config import load_drive_config
    from plant_fmu.plant import PlantFmu
    from core.hardware import DirectHardware
    from sofntsm.run import run_with_hardware
    from core.scenario import load_scenario

    scenario = load_scenario(PAPER).with_duration(duration_s)
    with PlantFmu() as plant:
        plant.set_parameters(scenario.plant_parameters)
        hardware = DirectHardware(plant, scenario.period_s, scenario.measurement(), None, scenario.actuation,
                                  codec=Cia402Codec(load_drive_config().joints))
        return run_with_hardware(scenario, scenario.controller, hardware).result.trace


def test_lockstep_over_vcan_matches_the_direct_loop(lockstep_run):
    tmp_path, (code, out, err), (drive_code, drive_out, drive_err) = lockstep_run
    assert code == 0, out + err
    assert drive_code == 0, drive_out + drive_err  # --once: it ends with the master's session
    trace = read_trace(tmp_path / "run" / "trace.csv")
    expected = direct_trace(0.3)
    assert len(trace["t"]) == 300
    for name in ("q", "qdot", "tau"):
        for j in (1, 2):
            assert np.array_equal(trace[f"{name}{j}"], expected[name][:, j - 1]), f"{name}{j}"
    report = json.loads((tmp_path / "run" / "bus.json").read_text())
    assert report["ignored_frames"] == {k: 0 for k in report["ignored_frames"]}


def test_the_can_log_of_the_run_decodes_with_the_dbc(lockstep_run):
    tmp_path, (code, out, err), _ = lockstep_run
    assert code == 0, out + err
    trace = read_trace(tmp_path / "run" / "trace.csv")
    db = cantools.database.load_file(ROOT / "bridge" / "cia402" / "data" / "virtual_two_link_cst.dbc")
    ids = {m.frame_id for m in db.messages}
    decoded: dict[str, list[dict]] = {}
    for msg in can.LogReader(str(tmp_path / "can.log")):
        if msg.arbitration_id in ids and not msg.is_error_frame:
            message = db.get_message_by_frame_id(msg.arbitration_id)
            decoded.setdefault(message.name, []).append(message.decode(msg.data, scaling=False))
    assert len(decoded["SYNC"]) == 300
    assert [f["shoulder_position_actual"] for f in decoded["TPDO1_shoulder"]] == \
        np.rint(trace["q1"] * 1e5).astype(int).tolist()
    assert [f["elbow_position_actual"] for f in decoded["TPDO1_elbow"]] == \
        np.rint(-trace["q2"] * 1e5).astype(int).tolist()
    # the torque the controller computed, per mille of the joint's rated torque (30 N m, 20 N m mirrored)
    assert [f["shoulder_target_torque"] for f in decoded["RPDO1_shoulder"]][:300] == \
        np.rint(trace["tau1"] * 1000 / 30).astype(int).tolist()
    assert [f["elbow_target_torque"] for f in decoded["RPDO1_elbow"]][:300] == \
        np.rint(-trace["tau2"] * 1000 / 20).astype(int).tolist()


def test_real_time_with_the_kernels_periodic_sync(tmp_path):
    # 50 Hz: Python under QEMU TCG cannot serve 1 kHz, nor 100 Hz every time (a master period costs
    # 15-50 ms there); the watchdogs are widened alike. What is checked is the kernel's SYNC period,
    # which the BCM keeps whatever the load; the master's torques do not keep it on a loaded machine
    # (27-133 ms late with both host cores busy): the drives hold the last torque meanwhile, and
    # the paper's arm under a controller tuned for 1 kHz diverged until the plausibility check
    # safe-stopped the run (tested as such in tests/bridge). So the arm is kept slow, as it is for
    # MIT's 4 Hz: no gravity, torques clamped to 0.5 N m (J = 5 kg m^2: under 1 rad/s after 1 s)
    scenario = tmp_path / "paper_50hz.toml"
    scenario.write_text(f'include = "{PAPER}"\n[scenario]\nperiod_s = 0.02\nduration_s = 1.0\n'
                        '[plant]\ng = 0.0\n[hardware]\ntorque_limit_nm = [0.5, 0.5]\n')
    # (a master stalled for 1 s by a loaded host misses 50 SYNCs: 500 periods allowed)
    config = drive_config(tmp_path, tpdo_missing_periods=500, sync_missing_periods=500, rpdo_missing_periods=500,
                          heartbeat_timeout_ms=30_000, sdo_timeout_ms=SDO_TIMEOUT_MS)
    (code, out, err), (drive_code, drive_out, drive_err) = run_pair(
        CHANNEL, tmp_path, drive_args=("--mode", "realtime", "--drives", str(config)),
        control_args=("--mode", "realtime", "--drives", str(config)), scenario=scenario)
    assert code == 0, out + err
    report = json.loads((tmp_path / "run" / "bus.json").read_text())
    timing = report["timing"]
    assert report["mode"] == "realtime" and report["periods"] >= 49
    assert 19_000 <= timing["sync_period"]["p50_us"] <= 21_000  # the BCM's 20 ms
    assert timing["sync_jitter"]["p50_us"] < 2_000
    assert drive_code == 0, drive_out + drive_err


def test_drive_killed_mid_run_the_controller_stops_safely_in_time(tmp_path):
    config = drive_config(tmp_path, heartbeat_timeout_ms=500, tpdo_timeout_ms=1000, sdo_timeout_ms=SDO_TIMEOUT_MS)
    drive = Process("drive", "--bus", f"socketcan:{CHANNEL}", "--drives", str(config), str(PAPER))
    control = None
    try:
        drive.wait_ready()
        with can.Bus(interface="socketcan", channel=CHANNEL,
                     can_filters=[{"can_id": 0x080, "can_mask": 0x7FF}, {"can_id": 0x201, "can_mask": 0x7FF}]) as sniffer:
            control = Process("control", "--bus", f"socketcan:{CHANNEL}", "--drives", str(config),
                              "--out", str(tmp_path / "run"), str(PAPER))
            syncs, deadline = 0, time.monotonic() + RUN_TIMEOUT
            while syncs < 30 and time.monotonic() < deadline:  # the cyclic exchange is under way
                msg = sniffer.recv(1.0)
                syncs += msg is not None and msg.arbitration_id == 0x080
            assert syncs == 30, "the run did not start"
            os.kill(drive.proc.pid, signal.SIGKILL)  # our own child, by PID
            killed = time.monotonic()
            safe = safe_frame = None
            while safe is None and time.monotonic() < killed + 30:
                msg = sniffer.recv(1.0)
                if msg is not None and msg.arbitration_id == 0x201 and msg.data[0] == 0x07:
                    safe, safe_frame = time.monotonic(), msg  # "disable operation": the safe stop
        code, out, err = control.finish(120)
    finally:
        drive.kill()
        if control is not None:
            control.kill()
    assert safe is not None, out + err
    assert safe - killed < 0.5 + 2.0  # the heartbeat timeout (the first to expire) plus slack for TCG
    assert code == 3 and "safe stop" in err, out + err
    assert bytes(safe_frame.data[2:4]) == b"\x00\x00"  # zero torque
    trace = read_trace(tmp_path / "run" / "trace.csv")
    assert 29 <= len(trace["t"]) < 5000  # the periods served before the drive was gone
