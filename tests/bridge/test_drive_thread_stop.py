"""DriveThread.stop() after a start() that a signal cut short (SIGTERM lands as KeyboardInterrupt
between the thread's creation and its start): the clean-up goes on, no RuntimeError from join."""

from __future__ import annotations

import threading
from types import SimpleNamespace

import pytest

from bridge.inprocess import DriveThread


def test_stop_after_a_start_interrupted_before_the_thread_ran(monkeypatch):
    drives = SimpleNamespace(boot=lambda: None, poll=lambda tick_s: None, handle=None)
    worker = DriveThread(drives, bus=object())

    def interrupted_start(self):
        raise KeyboardInterrupt  # the signal, before the new thread ran

    monkeypatch.setattr(threading.Thread, "start", interrupted_start)
    with pytest.raises(KeyboardInterrupt):
        worker.start()
    monkeypatch.undo()
    worker.stop(timeout_s=0.1)  # raised "cannot join thread before it is started" before
    assert worker._thread is None


def test_stop_ends_a_running_thread():
    polls = threading.Event()
    drives = SimpleNamespace(boot=lambda: None, poll=lambda tick_s: polls.set() or polls.wait(tick_s), handle=None)
    worker = DriveThread(drives, bus=object(), tick_s=0.001)
    worker.start()
    assert polls.wait(2.0)
    thread = worker._thread
    worker.stop(timeout_s=2.0)
    assert not thread.is_alive()
