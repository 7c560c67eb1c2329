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
import warnings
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
    assert len(decoded["SYNC"]) == 300, err  # (a log whose socket dropped frames says so there)
    assert [f["shoulder_position_actual"] for f in decoded["TPDO1_shoulder"]] == \
        np.rint(trace["q1"] * 1e5).astype(int).tolist()
    assert [f["elbow_position_actual"] for f in decoded["TPDO1_elbow"]] == \
        np.rint(-trace["q2"] * 1e5).astype(int).tolist()
    # the torque the controller computed, per mille of the joint's rated torque (30 N m, 20 N m mirrored)
    assert [f["shoulder_target_torque"] for f in decoded["RPDO1_shoulder"]][:300] == \
        np.rint(trace["tau1"] * 1000 / 30).astype(int).tolist()
    assert [f["elbow_target_torque"] for f in decoded["RPDO1_elbow"]][:300] == \
        np.rint(-trace["tau2"] * 1000 / 20).astype(int).tolist()


class TimerWatch:
    """Beside a run, in a thread of the test: how late its own sleeps of SLEEP_S end (s, by the wall
    clock when they ended), i.e. how punctually the machine serves timers meanwhile (every 50 ms: the
    thread costs the guest's one vCPU little)."""

    SLEEP_S = 0.05

    def __init__(self):
        self.wakeups: list[tuple[float, float]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True)

    def _watch(self) -> None:
        while not self._stop.is_set():
            before = time.monotonic()
            time.sleep(self.SLEEP_S)
            self.wakeups.append((time.time(), time.monotonic() - before - self.SLEEP_S))

    def __enter__(self) -> "TimerWatch":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(10)

    def lateness_s(self, start: float, end: float) -> np.ndarray:
        return np.array([late for t, late in self.wakeups if start <= t <= end])


def percentiles(values_s: np.ndarray) -> dict[str, float]:
    p50, p99 = np.percentile(values_s, [50, 99])
    return {"p50_us": p50 * 1e6, "p99_us": p99 * 1e6, "max_us": values_s.max() * 1e6}


def test_real_time_with_the_kernels_periodic_sync(tmp_path):
    # 10 Hz: Python under QEMU TCG cannot serve 1 kHz, and on a loaded host (load 16 on its 2 cores)
    # not 50 Hz either: the drive process fell behind the kernel's SYNCs (it answered about one in
    # three) and its RPDO watchdog (wall clock) faulted after 500 periods of 20 ms. What is checked
    # is the kernel's SYNC as the time base, the period the master reports; the master's torques
    # do not keep the period on a loaded machine (its periods take 15-600 ms there): the drives hold
    # the last torque meanwhile, and the paper's arm under a controller tuned for 1 kHz diverges until
    # the plausibility check safe-stops the run (tested as such in tests/bridge). So the arm is kept
    # slow, as it is for MIT's 4 Hz: no gravity, torques clamped to 0.5 N m (J = 5 kg m^2: under 1 rad/s after 2 s)
    period_s, periods = 0.1, 20
    scenario = tmp_path / "paper_10hz.toml"
    scenario.write_text(f'include = "{PAPER}"\n[scenario]\nperiod_s = {period_s}\nduration_s = {period_s * periods}\n'
                        '[plant]\ng = 0.0\n[hardware]\ntorque_limit_nm = [0.5, 0.5]\n')
    # (the watchdogs, not this test's subject, at 500 periods: 50 s)
    config = drive_config(tmp_path, tpdo_missing_periods=500, sync_missing_periods=500, rpdo_missing_periods=500,
                          heartbeat_timeout_ms=30_000, sdo_timeout_ms=SDO_TIMEOUT_MS)
    # the SYNCs as the kernel stamped them on vcan0 (queued in this socket meanwhile)
    with can.Bus(interface="socketcan", channel=CHANNEL, can_filters=[{"can_id": 0x080, "can_mask": 0x7FF}]) as sniffer, \
            TimerWatch() as timers:
        (code, out, err), (drive_code, drive_out, drive_err) = run_pair(
            CHANNEL, tmp_path, drive_args=("--mode", "realtime", "--drives", str(config)),
            control_args=("--mode", "realtime", "--drives", str(config), "--rerun", "none"), scenario=scenario)
        syncs = np.array([msg.timestamp for msg in iter(lambda: sniffer.recv(0.0), None)])
    assert code == 0, out + err
    report = json.loads((tmp_path / "run" / "bus.json").read_text())
    timing = report["timing"]
    assert report["mode"] == "realtime" and report["periods"] >= periods - 1
    # the period the master reports is the kernel's: the intervals of the SYNCs it took in, as the
    # kernel stamped them, whatever the load did to them (the BCM arms each SYNC's timer when the
    # last one fired: late timers add up, seen at 28 ms for 20 ms on a loaded host)
    seen = report["frames_received"]["handled"]["sync"]
    assert report["periods"] <= seen <= len(syncs), (report["periods"], seen, len(syncs))
    intervals = np.diff(syncs[:seen])
    for name, values in (("sync_period", intervals), ("sync_jitter", np.abs(intervals - period_s))):
        assert timing[name] == pytest.approx(percentiles(values), abs=1.0), (name, timing[name], percentiles(values))
    # the SYNCs are the kernel's BCM timer, at the master's period: never early (it arms each timer when
    # the last fired; a thread catching up after a stall sends bursts)
    assert intervals.min() > 0.95 * period_s, np.diff(syncs)
    # the period's quality is the machine's: judged where this test's own sleeps during the SYNCs
    # ended on time (p50 < 1 ms late), as on a quiet host; a loaded one says what it measured
    late = timers.lateness_s(syncs[0], syncs[seen - 1])
    measured = (f"SYNC interval p50 {timing['sync_period']['p50_us']:.0f} us, jitter p50 "
                f"{timing['sync_jitter']['p50_us']:.0f} us; this test's {len(late)} sleeps of 50 ms meanwhile "
                f"ended p50 {np.median(late) * 1e3:.2f} ms late" if len(late) else "no sleep ended then")
    if len(late) >= 5 and np.median(late) < 1e-3:
        assert abs(timing["sync_period"]["p50_us"] - period_s * 1e6) <= 1_000, measured  # the BCM's period
        assert timing["sync_jitter"]["p50_us"] < 2_000, measured
    else:
        warnings.warn(f"the kernel's SYNC period not judged on a machine serving timers late: {measured}")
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
