"""Several buses in real time (bridge.multibus, bridge.in_step_sends): every bus's start-up, then
their cyclic clocks started together; every period the loop gets one period of every bus (a bus
behind reads again, the periods it read for nobody counted), and one that cannot catch up stops
the run naming it. Real-time runs here are short, and what they assert is bounded by what a loaded
2-core machine delivers (periods skipped and deadlines missed happen; the buses stay in step)."""

from __future__ import annotations

import json
import re
import time
import uuid

import can

import numpy as np
import pytest

from bridge.drive_config import load_drive_config
from bridge.in_step_sends import InStepSends
from bridge.multibus import MultiBusMaster
from bridge.multibus_inprocess import MultiBusInProcess
from bridge.timing import CycleTimes
from core.hardware import JointSample, SafeStop
from sofntsm.cli import EXIT_OK, build_parser, dispatch
from tests.bridge.conftest import SCENARIOS, run
from tests.bridge.test_multibus import over_buses


def tolerant(path):
    """A drive file whose real-time watchdogs outlast the stalls of a loaded machine (tens of ms)."""
    text = path.read_text()
    for key in ("tpdo_missing_periods", "sync_missing_periods", "rpdo_missing_periods"):
        text = re.sub(rf"^{key} = \d+", f"{key} = 500", text, flags=re.M)
    path.write_text(text)
    return path


def _recording(master, served: list, reads: list) -> None:
    """The master's read() and write() recorded: every sample's t read, and the t of each period written."""
    read, write = master.read, master.write
    last = []

    def recorded_read():
        sample = read()
        reads.append(sample.t)
        last[:] = [sample.t]
        return sample

    def recorded_write(tau):
        served.append(last[0])
        write(tau)

    master.read, master.write = recorded_read, recorded_write


@pytest.mark.parametrize("source", ["virtual_two_link.toml", "mit_two_link.toml"])
def test_two_buses_in_real_time_serve_one_period_each_their_syncs_in_step(paper, tmp_path, source):
    scenario = paper.with_duration(0.3)
    config = load_drive_config(tolerant(over_buses(tmp_path, source)))
    served, reads = ([], []), ([], [])
    with MultiBusInProcess(scenario, config, mode="realtime") as setup:
        for b, master in enumerate(setup.masters):
            _recording(master, served[b], reads[b])
        result = run(scenario, setup.master)
        report = setup.master.report()
        syncs = [np.asarray(master.times.sync_seen) for master in setup.masters]
        epochs = [master._cyclic_start for master in setup.masters]
    assert result.safe_stop is None and result.trace.length == scenario.n_steps
    # every period the loop got, each bus served it: the same period index (t = k dt) on both buses
    assert served[0] == served[1] == result.trace["t"].tolist()
    skipped = report["in_step"]["periods_skipped"]
    assert [len(r) - len(s) for r, s in zip(reads, served)] == [skipped["a"], skipped["b"]]
    # the buses' cyclic clocks start from one epoch, and their period starts stay together: SYNCs as
    # sent (one thread sends both buses'), MIT's the instants its reads end their wait for the schedule's
    # tick (each in its bus's thread, whose wake-up under the GIL may lag by its 5 ms switch interval)
    assert epochs[0] == epochs[1]
    n = min(len(s) for s in syncs)
    assert n >= scenario.n_steps
    skew_s = np.abs(syncs[0][:n] - syncs[1][:n])
    if source == "virtual_two_link.toml":
        assert skew_s[0] < scenario.period_s, f"first SYNCs {skew_s[0] * 1e6:.0f} us apart"
    assert np.median(skew_s) < scenario.period_s / 4, f"median skew {np.median(skew_s) * 1e6:.0f} us"
    for name in ("a", "b"):
        assert report["buses"][name]["mode"] == "realtime"


def test_run_in_real_time_over_a_multi_bus_file_from_the_command_line(tmp_path, capsys):
    drives = tolerant(over_buses(tmp_path))
    args = build_parser().parse_args(["run", "--bus", "virtual", "--mode", "realtime", "--drives", str(drives),
                                      "--duration", "0.2", "--rerun", "none", "--out", str(tmp_path / "run"),
                                      str(SCENARIOS / "paper.toml")])
    assert dispatch(args) == EXIT_OK, capsys.readouterr().err
    bus = json.loads((tmp_path / "run" / "bus.json").read_text())
    assert list(bus["buses"]) == ["a", "b"] and set(bus["in_step"]["periods_skipped"]) == {"a", "b"}
    assert all(report["mode"] == "realtime" and report["periods"] >= 200 for report in bus["buses"].values())


class _RealTimeMaster:
    """A real-time master of one joint whose read() serves the periods listed, in turn."""

    mode = "realtime"
    n_joints = 1

    def __init__(self, periods):
        self.periods, self.stopped, self.epochs = list(periods), 0, []
        self.times = CycleTimes(0.001)

    def start_up(self, t0):
        pass

    def start_cyclic(self, epoch):
        self.epochs.append(epoch)

    def read(self):
        k = self.periods.pop(0)
        self.times.sync.append(k * 0.001)
        self.times.tpdos_in.append(k * 0.001)
        return JointSample(k * 0.001, np.array([float(k)]), np.zeros(1))

    def write(self, tau):
        pass

    def stop(self):
        self.stopped += 1

    def close(self):
        self.stop()

    def report(self):
        return {"periods": len(self.times.sync)}


def test_a_bus_behind_reads_again_until_it_serves_the_others_period():
    x, y = _RealTimeMaster([0, 1, 4]), _RealTimeMaster([0, 0, 1, 2, 3, 4])
    composed = MultiBusMaster([x, y], [(0,), (1,)], ["x", "y"])
    composed.start(0.0)
    assert x.epochs == y.epochs and len(x.epochs) == 1  # one epoch for every bus's clock
    assert [composed.read().t for _ in range(2)] == [0.0, 0.001]  # y served 0 again: read once more
    sample = composed.read()  # x jumped to 4: y reads 2, 3, then 4
    assert sample.t == 0.004 and sample.q.tolist() == [4.0, 4.0]
    assert composed.periods_skipped == [0, 3]
    assert composed.report()["in_step"] == {"periods_skipped": {"x": 0, "y": 3}}
    # y's times hold one entry per period served, its discarded reads counted as skipped
    assert list(y.times.sync) == [0.0, 0.001, 0.004] and y.times.skipped_cycles == 3
    composed.close()


def test_a_bus_that_cannot_catch_up_stops_every_bus_naming_it():
    x, y = _RealTimeMaster([5]), _RealTimeMaster([1, 2, 3, 4])
    reasons = []
    composed = MultiBusMaster([x, y], [(0,), (1,)], ["x", "y"], on_safe_stop=reasons.append, catch_up_reads=3)
    composed.start(0.0)
    with pytest.raises(SafeStop, match=r"^bus y at t = 0\.004000 s, the others at t = 0\.005000 s: not caught up "
                                       r"within 3 reads"):
        composed.read()
    assert [m.stopped for m in (x, y)] == [1, 1] and reasons
    composed.close()


def test_periodic_sends_of_two_buses_start_when_both_asked_and_stay_in_step():
    sends, tag = InStepSends(2), uuid.uuid4().hex
    senders = [sends.bus(can.Bus(interface="virtual", channel=f"{tag}-{b}")) for b in range(2)]
    listeners = [can.Bus(interface="virtual", channel=f"{tag}-{b}") for b in range(2)]
    frames = [can.Message(arbitration_id=0x080, data=bytes((n,)), is_extended_id=False) for n in (1, 2, 3)]
    try:
        stale = senders[1].send_periodic(frames, 0.001)  # a session's start that failed: its task stopped
        stale.stop()
        first = senders[0].send_periodic(frames, 0.001)
        time.sleep(0.02)
        assert listeners[0].recv(0.0) is None  # nothing until the other bus has asked too
        second = senders[1].send_periodic(frames, 0.001)
        time.sleep(0.1)
        first.stop(), second.stop()
        time.sleep(0.01)
        received = [[], []]
        for b, listener in enumerate(listeners):
            while (msg := listener.recv(0.0)) is not None:
                received[b].append(msg)
    finally:
        for bus in senders + listeners:
            bus.shutdown()
    n = min(len(r) for r in received)
    assert n >= 20 and abs(len(received[0]) - len(received[1])) <= 1
    for b in range(2):  # each bus its cycle of frames, from the first
        assert [msg.data[0] for msg in received[b][:n]] == [k % 3 + 1 for k in range(n)]
    skew_s = [abs(a.timestamp - b.timestamp) for a, b in zip(received[0][:n], received[1][:n])]
    assert skew_s[0] < 0.001 and sorted(skew_s)[n // 2] < 0.00025
