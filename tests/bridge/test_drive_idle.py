"""`sofntsm drive` whose master is gone: it exits 3 once no master is heard for its idle timeout,
whether its drives have faulted yet (SYNC watchdog) or not (an idle timeout shorter than the
watchdog); its own frames echoed back (as udp_multicast delivers them) are no master. A master that
never came, or one that ended its session, is an idle end (0); SIGTERM is 130."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
import uuid

import can
import numpy as np
import pytest

from bridge.bus import BusSpec, open_bus
from bridge.cia402 import cob_ids
from bridge.cia402.master import Cia402Master
from bridge.drive_config import load_drive_config
from sofntsm.cli import EXIT_INTERRUPTED, EXIT_OK, EXIT_SAFE_STOP
from tests.bridge.conftest import SCENARIOS
from tests.bridge.test_commands import DriveThread

IDLE_S = 0.6
SYNC_TIMEOUT_MS = 300  # the drives' lockstep SYNC watchdog, shorter than the idle timeout: they fault first
DRIVES = SCENARIOS.parent / "bridge" / "drives" / "virtual_two_link.toml"


def _drive_file(tmp_path, sync_timeout_ms: int):
    text = DRIVES.read_text().replace('eds = "../', f'eds = "{DRIVES.parent.parent}/')
    text = text.replace("lockstep_sync_timeout_ms = 3000", f"lockstep_sync_timeout_ms = {sync_timeout_ms}")
    assert f"lockstep_sync_timeout_ms = {sync_timeout_ms}" in text
    path = tmp_path / "drives.toml"
    path.write_text(text)
    return path


@pytest.fixture
def drive_file(tmp_path):
    return _drive_file(tmp_path, SYNC_TIMEOUT_MS)


class Echo:
    """Sends every frame the drives send from their own ids back onto the channel, as a bus that
    delivers a sender's frames to itself does."""

    def __init__(self, channel: str, node_ids):
        own = {base + n for n in node_ids for base in (cob_ids.HEARTBEAT_BASE, cob_ids.EMCY_BASE)}
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.echoed = 0
        self._own, self._done = own, threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while not self._done.is_set():
            msg = self.bus.recv(0.02)
            if msg is not None and msg.arbitration_id in self._own:
                self.bus.send(can.Message(arbitration_id=msg.arbitration_id, data=msg.data, is_extended_id=False))
                self.echoed += 1

    def close(self):
        self._done.set()
        self.thread.join(2.0)
        self.bus.shutdown()


def _master_runs_then_dies(channel: str, config, period_s: float, periods: int, ends_session: bool = False) -> None:
    """A master that brings the drives up, commands some periods and then sends nothing more (killed),
    or (ends_session) ends its session with NMT stop as a run's end does."""
    bus = open_bus(BusSpec("virtual", channel), config.bitrate)
    try:
        master = Cia402Master(bus, config, period_s, startup_timeout_s=5.0, bus_name=f"virtual:{channel}")
        master.start(0.0)
        for _ in range(periods):
            master.read()
            master.write(np.zeros(len(config.node_ids)))
        if ends_session:
            master.close()
    finally:
        bus.shutdown()  # without close(): no stop(), no NMT stop, as a killed process leaves the bus


@pytest.mark.parametrize("echoed", [False, True], ids=["quiet-bus", "own-frames-echoed"])
@pytest.mark.parametrize("idle_timeout", [IDLE_S, None], ids=["idle-timeout", "default"])
def test_a_drive_whose_master_died_faults_and_exits_3(drive_file, paper, echoed, idle_timeout):
    config = load_drive_config(drive_file)
    channel = f"idle-{uuid.uuid4().hex}"
    options = ("--idle-timeout", str(idle_timeout)) if idle_timeout is not None else ()
    echo = Echo(channel, config.node_ids) if echoed else None
    drive = DriveThread("--bus", f"virtual:{channel}", "--drives", str(drive_file), *options,
                        str(SCENARIOS / "paper.toml"))
    try:
        _master_runs_then_dies(channel, config, paper.period_s, periods=20)
        died = time.monotonic()
        limit_s = (idle_timeout if idle_timeout is not None else 5.0) + SYNC_TIMEOUT_MS / 1e3
        drive.thread.join(limit_s + 3.0)
        ended = time.monotonic() - died
        assert not drive.thread.is_alive(), "the drive command stayed after its master died"
        assert drive.code == EXIT_SAFE_STOP
        assert ended < limit_s + 3.0
        if echo is not None:
            assert echo.echoed > 0  # its heartbeats did come back
    finally:
        drive.stop()
        if echo is not None:
            echo.close()


LONG_SYNC_TIMEOUT_MS = 3000  # the SYNC watchdog, far longer than the idle timeout: no fault before it expires


@pytest.mark.parametrize("ends_session, expected", [(False, EXIT_SAFE_STOP), (True, EXIT_OK)],
                         ids=["master-killed", "master-ended-its-session"])
def test_an_idle_timeout_shorter_than_the_sync_watchdog_still_ends_an_abandoned_session_in_3(
        tmp_path, paper, ends_session, expected):
    drive_file = _drive_file(tmp_path, LONG_SYNC_TIMEOUT_MS)
    config = load_drive_config(drive_file)
    channel = f"idle-{uuid.uuid4().hex}"
    drive = DriveThread("--bus", f"virtual:{channel}", "--drives", str(drive_file), "--idle-timeout", str(IDLE_S),
                        str(SCENARIOS / "paper.toml"))
    try:
        _master_runs_then_dies(channel, config, paper.period_s, periods=20, ends_session=ends_session)
        gone = time.monotonic()
        drive.thread.join(IDLE_S + 3.0)
        ended = time.monotonic() - gone
        assert not drive.thread.is_alive(), "the drive command stayed after its master went quiet"
        assert drive.code == expected
        assert ended < LONG_SYNC_TIMEOUT_MS / 1e3  # the idle timeout ended it, not a fault of the watchdog
    finally:
        drive.stop()


def test_a_drive_that_never_heard_a_master_ends_its_idle_timeout_with_0(tmp_path):
    drive_file = _drive_file(tmp_path, LONG_SYNC_TIMEOUT_MS)
    echo_channel = f"idle-{uuid.uuid4().hex}"
    echo = Echo(echo_channel, load_drive_config(drive_file).node_ids)  # its heartbeats come back: still no master
    drive = DriveThread("--bus", f"virtual:{echo_channel}", "--drives", str(drive_file), "--idle-timeout", str(IDLE_S),
                        str(SCENARIOS / "paper.toml"))
    try:
        drive.thread.join(IDLE_S + 5.0)
        assert not drive.thread.is_alive()
        assert drive.code == EXIT_OK
        assert echo.echoed > 0
    finally:
        drive.stop()
        echo.close()


def test_sigterm_ends_the_drive_command_with_130(tmp_path):
    drive_file = _drive_file(tmp_path, LONG_SYNC_TIMEOUT_MS)
    proc = subprocess.Popen([sys.executable, "-m", "sofntsm.cli", "drive", "--bus", f"virtual:idle-{uuid.uuid4().hex}",
                             "--drives", str(drive_file), str(SCENARIOS / "paper.toml")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().startswith("READY"), proc.stderr.read() if proc.poll() is not None else ""
        proc.send_signal(signal.SIGTERM)  # our own child, by PID
        _, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == EXIT_INTERRUPTED, err
    assert err.strip().splitlines()[-1] == "sofntsm drive: interrupted"
