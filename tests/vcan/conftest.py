"""SocketCAN integration tests (marker ``vcan``).

They need a usable SocketCAN interface vcan0. When this host has none, every ``vcan``-marked test of
the session is skipped with a reason that says so and how to run them:

* through the project's throw-away Linux guest (any Linux host, no SocketCAN needed):
  ``scripts/vcan_guest.sh -- .venv/bin/python -m pytest -m vcan``
* on a Linux host with SocketCAN:
  ``sudo modprobe vcan && sudo ip link add dev vcan0 type vcan && sudo ip link set up vcan0``

"Usable" is checked for real: a python-can socketcan bus is opened on vcan0 and a probe frame sent on
it must come back (as the bus's own message) within a few seconds.
"""

from __future__ import annotations

import functools
import time

import pytest

VCAN_CHANNEL = "vcan0"
# .ci/vcan looks for this text to tell "vcan0 missing" skips from other skips.
SKIP_PREFIX = "no usable SocketCAN vcan0 on this host"
HOW_TO_RUN = (
    "run them with `scripts/vcan_guest.sh -- .venv/bin/python -m pytest -m vcan` "
    "(a throw-away QEMU guest with SocketCAN), or on a Linux host with SocketCAN after "
    "`sudo modprobe vcan && sudo ip link add dev vcan0 type vcan && sudo ip link set up vcan0`"
)

# per test, instead of pyproject's 600 s: two child processes of up to READY_TIMEOUT and RUN_TIMEOUT;
# the guest run as a whole is bounded by scripts/vcan_guest.sh --timeout
VCAN_TEST_TIMEOUT_S = 1800

PROBE_ID = 0x1FFFF0CA  # extended id, used only by this probe
PROBE_DATA = b"vcanprob"


@functools.cache
def vcan_unusable_reason(channel: str = VCAN_CHANNEL) -> str | None:
    """None if ``channel`` works (open, send, receive back), else why not."""
    try:
        import can
    except ImportError as exc:  # pragma: no cover - python-can is a project dependency
        return f"python-can cannot be imported: {exc}"
    try:
        bus = can.Bus(
            interface="socketcan",
            channel=channel,
            receive_own_messages=True,
            can_filters=[{"can_id": PROBE_ID, "can_mask": 0x1FFFFFFF, "extended": True}],
        )
    except Exception as exc:  # noqa: BLE001 - any failure means "not usable"
        return f"cannot open a socketcan bus on {channel}: {type(exc).__name__}: {exc}"
    try:
        bus.send(can.Message(arbitration_id=PROBE_ID, is_extended_id=True, data=PROBE_DATA), timeout=2.0)
        deadline = time.monotonic() + 5.0
        while (left := deadline - time.monotonic()) > 0:
            msg = bus.recv(timeout=left)
            if msg is not None and msg.arbitration_id == PROBE_ID and bytes(msg.data) == PROBE_DATA:
                return None
        return f"a probe frame sent on {channel} did not come back"
    except Exception as exc:  # noqa: BLE001
        return f"cannot send on {channel}: {type(exc).__name__}: {exc}"
    finally:
        bus.shutdown()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    vcan_items = [item for item in items if item.get_closest_marker("vcan") is not None]
    if not vcan_items:
        return
    for item in vcan_items:  # a child process's READY and its run have their own bounds (test_bridge_vcan.py)
        item.add_marker(pytest.mark.timeout(VCAN_TEST_TIMEOUT_S))
    reason = vcan_unusable_reason()
    if reason is None:
        return
    skip = pytest.mark.skip(reason=f"{SKIP_PREFIX} ({reason}); {HOW_TO_RUN}")
    for item in vcan_items:
        item.add_marker(skip)


@pytest.fixture
def vcan_channel() -> str:
    return VCAN_CHANNEL



@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo):
    """A failure of a vcan test in full as it happens: a guest run cut by its time-out (scripts/vcan_guest.sh
    --timeout; a loaded machine slows QEMU TCG many times) still shows what failed before."""
    report = yield
    terminal = item.config.pluginmanager.get_plugin("terminalreporter")
    if report.failed and terminal is not None:
        terminal.write_line(f"\n--- {report.nodeid} ({report.when}) failed:\n{report.longreprtext}\n---")
    return report
