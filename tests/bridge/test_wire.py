"""Frames a side does not expect are counted by kind and ignored: never a crash, no numerical change."""

from __future__ import annotations

import random

import can

from bridge.bus import open_bus
from bridge.inprocess import InProcessBus
from tests.bridge.conftest import assert_traces_identical, run

# (frame, how the master counts it, how the drives count it); nodes 1 and 2 are configured. On the
# master's own ids (NMT, SYNC, RPDO, SDO request) frames it did not send are forged_own_id; these
# are ones no drive acts on (wrong length, no write), so the run goes on
GARBAGE = [
    (dict(arbitration_id=0x181, data=b"\x01\x02\x03"), "wrong_length", "forged_own_id"),  # short TPDO1 of node 1
    (dict(arbitration_id=0x7E0, data=bytes(8)), "unknown_id", "unknown_id"),  # no CANopen service
    (dict(arbitration_id=0x185, data=bytes(8)), "unexpected_node", "unexpected_node"),  # TPDO1 of node 5
    (dict(arbitration_id=0x709, data=b"\x05"), "unexpected_node", "unexpected_node"),  # heartbeat of node 9
    (dict(arbitration_id=0x081, data=b"\x10\x81"), "wrong_length", "forged_own_id"),  # 2-byte EMCY "from" node 1
    (dict(arbitration_id=0x601, data=b"\x40\x00"), "forged_own_id", "wrong_length"),  # 2-byte SDO request
    # a bad SDO command specifier: canopen's SDO server answers with an abort (0x582), which the
    # master, having asked nothing, ignores as well
    (dict(arbitration_id=0x602, data=b"\xe0" + bytes(7)), ("forged_own_id", "unknown_id"), None),
    (dict(arbitration_id=0x000, data=b"\x01"), "forged_own_id", "wrong_length"),  # 1-byte NMT
    (dict(arbitration_id=0x000, data=b"\x07\x01"), "forged_own_id", "malformed"),  # no such NMT command
    (dict(arbitration_id=0x000, data=b"\x01\x09"), "forged_own_id", None),  # NMT start of another node
    (dict(arbitration_id=0x080, data=b"\x01\x02\x03"), "forged_own_id", "wrong_length"),  # 3-byte SYNC
    (dict(arbitration_id=0x201, data=bytes(7)), "forged_own_id", "wrong_length"),  # 7-byte RPDO1 of node 1
    (dict(arbitration_id=0x205, data=bytes(4)), "unexpected_node", "unexpected_node"),  # RPDO1 of node 5
    (dict(arbitration_id=0x181, data=bytes(8), is_extended_id=True), "unsupported_frame", "unsupported_frame"),
    (dict(arbitration_id=0x182, is_remote_frame=True, dlc=8), "unsupported_frame", "unsupported_frame"),
    (dict(arbitration_id=0x0, is_error_frame=True), "unsupported_frame", "unsupported_frame"),
]


def expected_counts(column: int) -> dict[str, int]:
    counts = dict.fromkeys(("unknown_id", "unexpected_node", "wrong_length", "malformed", "unsupported_frame",
                            "own_echo", "forged_own_id"), 0)
    if column == 2:  # the drives' own kinds (bridge.cia402.drive_report)
        counts.update(not_operational=0)
    for entry in GARBAGE:
        kinds = entry[column]
        for kind in (kinds,) if isinstance(kinds, str) else kinds or ():
            counts[kind] += 1
    return counts


def message(frame: dict) -> can.Message:
    return can.Message(**{"is_extended_id": False, **frame})


def test_garbage_is_counted_and_changes_nothing(paper, config):
    scenario = paper.with_duration(0.1)
    with InProcessBus(scenario, config) as clean:
        expected = run(scenario, clean.master)
    with InProcessBus(scenario, config) as setup:
        injector = setup.open_peer()
        try:
            def on_step(k):
                if k == 5:
                    for frame, _, _ in GARBAGE:
                        injector.send(message(frame))

            actual = run(scenario, setup.master, on_step=on_step)
            master_counts, drive_counts = setup.master.wire.as_dict(), setup.drives.report.wire.as_dict()
        finally:
            injector.shutdown()
    assert_traces_identical(expected, actual)
    assert master_counts == expected_counts(1)
    assert drive_counts == expected_counts(2)


def test_random_frames_never_crash_either_side(paper, config):
    """Seeded random frames on every id (NMT and SDO included, so they may well stop the drives):
    the run ends either complete or in a safe stop, never with another exception."""
    scenario = paper.with_duration(0.3)
    rng = random.Random(402)
    with InProcessBus(scenario, config) as setup:
        injector = setup.open_peer()
        try:
            def on_step(k):
                for _ in range(3):
                    length = rng.randint(0, 8)
                    injector.send(can.Message(arbitration_id=rng.choice([rng.randrange(0x800), 0x0, 0x80, 0x601,
                                                                         0x602, 0x201, 0x202, 0x181, 0x282]),
                                              data=bytes(rng.randrange(256) for _ in range(length)),
                                              is_extended_id=False))

            result = run(scenario, setup.master, on_step=on_step)
            ignored = setup.master.wire.ignored + setup.drives.report.wire.ignored
        finally:
            injector.shutdown()
    assert result.safe_stop is None or result.safe_stop.startswith("t = ")
    assert result.trace.length > 0 and ignored > 0
