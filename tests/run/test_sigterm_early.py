"""SIGTERM in the first moments of `sofntsm run --mode realtime --bus virtual` (the parser's imports, the
command's own imports, the drives' start-up) ends it within a second with 130 and its line, leaving
nothing behind. The handler is installed before the parser imports anything; before that moment only
the interpreter's own start-up runs, where the kernel's default ends the process by the signal (-15),
with nothing written either: a SIGTERM the process is started with blocked is taken at that moment."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

PAPER = (Path(__file__).parents[2] / "scenarios" / "paper.toml").resolve()
EXIT_INTERRUPTED = 130
DELAYS_S = [0.0, 0.05, 0.1, 0.2, 0.3]


def _sigterm_caught(pid: int) -> bool:
    """Whether the process has a handler for SIGTERM (its SigCgt mask in /proc)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:  # already gone
        return False
    caught = int(re.search(r"^SigCgt:\s*([0-9a-fA-F]+)", status, re.MULTILINE)[1], 16)
    return bool(caught >> (signal.SIGTERM - 1) & 1)


def _start(tmp_path, **popen) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "sofntsm.cli", "run", str(PAPER), "--bus", "virtual",
                             "--mode", "realtime", "--duration", "60", "--out", str(tmp_path / "out"),
                             "--rerun", "none"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen)


def _terminate(proc: subprocess.Popen) -> tuple[str, float]:
    """SIGTERM to our own child, by PID; its stderr and how long it took to end (s)."""
    try:
        proc.send_signal(signal.SIGTERM)
        sent = time.monotonic()
        _, err = proc.communicate(timeout=20)
        return err, time.monotonic() - sent
    finally:
        proc.kill()
        proc.wait()


def _interrupted(proc: subprocess.Popen, err: str, ended_s: float, tmp_path) -> None:
    assert proc.returncode == EXIT_INTERRUPTED, err
    assert err.strip().splitlines()[-1] == "sofntsm run: interrupted", err
    assert ended_s < 1.0, f"ended {ended_s:.2f} s after SIGTERM"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("delay_s", DELAYS_S + [0.6, 1.0])
def test_sigterm_at_an_early_moment_after_the_handler_is_installed_exits_130(tmp_path, delay_s):
    proc = _start(tmp_path)
    deadline = time.monotonic() + 20
    while not _sigterm_caught(proc.pid):
        assert proc.poll() is None and time.monotonic() < deadline, "the handler was never installed"
        time.sleep(0.001)
    time.sleep(delay_s)
    err, ended_s = _terminate(proc)
    _interrupted(proc, err, ended_s, tmp_path)


@pytest.mark.parametrize("delay_s", DELAYS_S)
def test_sigterm_at_an_early_moment_after_start_exits_130_once_the_handler_is_there(tmp_path, delay_s):
    proc = _start(tmp_path)
    time.sleep(delay_s)
    handled = _sigterm_caught(proc.pid)  # read before sending: if set, the handler gets the signal
    err, ended_s = _terminate(proc)
    if handled or proc.returncode != -signal.SIGTERM:
        _interrupted(proc, err, ended_s, tmp_path)
    else:  # the interpreter had not run sofntsm's first lines yet: ended by the signal, nothing written
        assert list(tmp_path.iterdir()) == [] and err == ""


def test_a_sigterm_held_from_the_start_is_taken_by_the_handler(tmp_path):
    proc = _start(tmp_path, preexec_fn=lambda: signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM}))
    err, ended_s = _terminate(proc)  # at once: pending until sofntsm installs its handler
    _interrupted(proc, err, ended_s, tmp_path)
