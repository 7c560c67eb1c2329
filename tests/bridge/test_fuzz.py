"""Seeded fuzz of a lockstep run: random and forged frames never put an over-limit torque on the
wire from the master, never let a run go on with inconsistent data (it completes with the same
trace, the fuzz counted as ignored, or it stops in its safe state saying why), and never end in a
traceback or a hang. (scripts of the issue ran 100,000 frames; CI runs 20,000.)"""

from __future__ import annotations

import random
import struct
import threading
import time

import can
import numpy as np

from bridge.inprocess import InProcessBus
from tests.bridge.conftest import assert_traces_identical, run, with_timing

RPDO1 = struct.Struct("<Hh")  # controlword, target torque per mille (profile.RPDO_LAYOUT)
NODES = (1, 2)


def acted_on(cob: int, dlc: int, data: bytes) -> bool:
    """A standard frame one side of the shipped two-node setup takes as meaningful (not garbage)."""
    node = cob & 0x7F
    if cob == 0x000:
        return dlc == 2
    if cob == 0x080:
        return dlc <= 1
    if node not in NODES:
        return False
    base = cob - node
    return ((base == 0x200 and dlc == 4) or (base == 0x600 and dlc == 8) or (base == 0x180 and dlc == 8)
            or (base == 0x280 and dlc == 4) or (base == 0x700 and dlc == 1) or (base == 0x080 and dlc == 8))


def random_frame(rng: random.Random) -> can.Message:
    data = bytes(rng.randrange(256) for _ in range(rng.randint(0, 8)))
    kind = rng.random()
    if kind < 0.05:
        return can.Message(arbitration_id=rng.randrange(0x20000000), data=data, is_extended_id=True)
    if kind < 0.1:
        return can.Message(arbitration_id=rng.randrange(0x800), is_remote_frame=True, dlc=len(data),
                           is_extended_id=False)
    return can.Message(arbitration_id=rng.randrange(0x800), data=data, is_extended_id=False)


def garbage(rng: random.Random) -> can.Message:
    while True:
        msg = random_frame(rng)
        if msg.is_extended_id or msg.is_remote_frame or not acted_on(msg.arbitration_id, msg.dlc, msg.data):
            return msg


def forged(rng: random.Random, k: int) -> can.Message:
    """A frame made to pass: the right id and length for what it claims to be."""
    node = rng.choice(NODES)
    cob, data = rng.choice([
        (0x180 + node, struct.pack("<ii", rng.randrange(-2**31, 2**31), rng.randrange(-2**31, 2**31))),
        (0x280 + node, struct.pack("<Hh", 0x1237, rng.randrange(-2**15, 2**15))),
        (0x080, bytes([(k % 240) + rng.choice((0, 1, 2))])),
        (0x200 + node, RPDO1.pack(0x0F, rng.choice((32767, -32768, 5000)))),
        (0x700 + node, bytes([rng.choice((5, 4, 127, 0))])),
        (0x000, bytes([rng.choice((0x01, 0x02, 0x80, 0x81, 0x82)), node])),
        (0x600 + node, bytes([0x2B, 0x72, 0x60, 0x00, 0xFF, 0x7F, 0x00, 0x00])),  # 0x6072 := 32767
    ])
    return can.Message(arbitration_id=cob, data=data, is_extended_id=False)


class TorqueSpy:
    """The master's bus, recording the target torque of every RPDO1 it sends."""

    def __init__(self, bus):
        self._bus, self.torques = bus, []

    def send(self, msg, timeout=None):
        if msg.arbitration_id in (0x201, 0x202):
            self.torques.append((msg.arbitration_id - 0x201, RPDO1.unpack(msg.data)[1]))
        self._bus.send(msg, timeout)

    def __getattr__(self, name):
        return getattr(self._bus, name)


def test_garbage_from_a_second_thread_is_counted_and_changes_nothing(paper, config):
    """20,000 frames no side acts on, sent by another thread while the run goes on (the issue's
    garbage fuzz): the same trace, each frame counted once among the master's ignored frames."""
    scenario = paper.with_duration(0.6)
    n_frames = 20_000
    with InProcessBus(scenario, config) as clean:
        expected = run(scenario, clean.master)
    with InProcessBus(scenario, config) as setup:
        injector = setup.open_peer()
        rng = random.Random(11)
        frames = [garbage(rng) for _ in range(n_frames)]
        thread = threading.Thread(target=lambda: [injector.send(msg) for msg in frames], daemon=True)
        try:
            def on_step(k):
                if k == 10:
                    thread.start()
                if k == scenario.n_steps - 10:  # every frame is in before the last periods read them
                    thread.join()

            actual = run(scenario, setup.master, on_step=on_step)
            report = setup.master.report()
        finally:
            injector.shutdown()
    assert_traces_identical(expected, actual)
    assert report["frames_received"]["ignored"] == n_frames
    assert report["frames_received"]["handled"]["tpdo"] == 4 * scenario.n_steps


def fuzz_runs(scenario, config, budget: int, seed: int, per_step: int = 10) -> tuple[int, list[str]]:
    """Runs fed per_step garbage frames every period, and one forged frame at a random period in 3 of
    4 runs, until `budget` frames were sent; each checked as the test says. (runs completed, stop reasons)"""
    fast = with_timing(config, tpdo_timeout_ms=100, heartbeat_producer_ms=20, heartbeat_timeout_ms=200)
    with InProcessBus(scenario, fast) as clean:
        expected = run(scenario, clean.master)
        limit = clean.master.codec.max_torque_permille
    rng = random.Random(seed)
    stops, completed = [], 0
    while budget > 0:
        spies = []
        forge_at = rng.randrange(scenario.n_steps) if rng.random() < 0.75 else -1
        with InProcessBus(scenario, fast, wrap_master_bus=lambda bus: spies.append(TorqueSpy(bus)) or spies[0]) as setup:
            injector = setup.open_peer()
            try:
                def on_step(k):
                    nonlocal budget
                    for _ in range(min(budget, per_step)):
                        injector.send(garbage(rng))
                        budget -= 1
                    if k == forge_at:
                        injector.send(forged(rng, k))
                        budget -= 1

                started = time.monotonic()
                result = run(scenario, setup.master, on_step=on_step)
                elapsed = time.monotonic() - started
            finally:
                injector.shutdown()
        assert elapsed < 5.0  # the run's own time, a timeout or two, margin for a loaded machine
        assert all(abs(tau) <= limit[j] for j, tau in spies[0].torques)
        n = result.trace.length
        if result.safe_stop is None:
            completed += 1
            assert_traces_identical(expected, result)
        else:
            stops.append(result.safe_stop)
            assert result.safe_stop.startswith("t = ") and result.events[-1].severity == "error"
            assert 0 < n <= expected.trace.length
            for name in ("t", "q", "qdot", "tau"):
                assert np.array_equal(result.trace[name], expected.trace[name][:n]), name
    return completed, stops


def test_random_and_forged_frames_end_a_run_complete_or_safely_stopped(paper, config):
    """Runs of 0.3 s fed garbage every period and now and then one frame forged to pass, 20,000 in
    all: each run ends with the clean run's trace, whole or up to a safe stop whose reason it gives;
    the master's torques stay within the drives' limit; no run hangs."""
    completed, stops = fuzz_runs(paper.with_duration(0.3), config, 20_000, seed=402)
    assert completed and stops  # both ends were reached
