"""CAN FD frames of more than 8 data bytes reaching a classic-frame bus master (forged: an FD bus
hands its master classic frames) are counted as unsupported and ignored, like any frame it does
not take, not an exception out of its read()."""

import can

from bridge.inprocess import InProcessBus
from tests.bridge.conftest import run


def test_long_fd_frames_are_counted_as_unsupported(paper, config):
    scenario = paper.with_duration(0.1)
    with InProcessBus(scenario, config) as setup:
        injector = setup.open_peer()
        try:
            def on_step(k):
                if k == 50:  # on a TPDO id, and on one no side uses
                    for cob, length in ((0x181, 12), (0x7E0, 64)):
                        injector.send(can.Message(arbitration_id=cob, data=bytes(length), is_fd=True,
                                                  is_extended_id=False))

            result = run(scenario, setup.master, on_step=on_step)
            report = setup.master.report()
        finally:
            injector.shutdown()
    assert result.safe_stop is None and result.trace.length == scenario.n_steps
    assert report["ignored_frames"]["unsupported_frame"] == 2
    frames = report["frames_received"]
    assert sum(frames["handled"].values()) + frames["ignored"] + frames["own_echo"] + \
        sum(frames["rejected"].values()) == frames["total"]
