"""Does the canopen library's PDO path keep up with a 1 kHz CiA 402 cycle? One bus cycle of the
two-joint arm (SYNC, 2 x TPDO1 + TPDO2 from the drives, 2 x RPDO1 from the master) over python-can's
`virtual` bus, master and drives in two threads of one process, measured two ways in the same run:

  canopen: canopen's own PDO objects end to end: Network with its Notifier thread on each side, the
           drives' TPDOs filled through PdoVariable.raw and sent with PdoMap.transmit() from a SYNC
           subscription, the master waiting on TPDO callbacks, decoding with .raw and sending its
           RPDOs with .raw + transmit().
  struct:  the same frames, laid out from the same canopen PdoMaps (bridge.cia402.pdo.PdoLayout), packed
           with struct, each side's thread reading its bus directly (no Notifier thread in between);
           and once more with the drives' side run in the master's thread after each send (what
           bridge.lockstep gives in-process lockstep), which leaves out the thread hand-overs.

    python benchmarks/bench_canopen_pdo.py [--cycles N] [--repeats R]

Prints the median time per cycle (medians, not means: shared, noisy cores). The budget a bus cycle
has: 1000 us at 1 kHz in real time; for lockstep 5x faster than real time, 200 us per period for
everything, of which the controller and the FMU take about 110 us on this machine (the direct loop)."""

from __future__ import annotations

import argparse
import statistics
import threading
import time
import uuid

import can
import canopen

from bridge.cia402.profile import EDS_PATH
from bridge.cia402.pdo import PdoLayout

NODES = (1, 2)
SYNC_ID = 0x80


def _configure(master: canopen.Network, drives: canopen.Network):
    """PDO maps from the EDS defaults, written to the drives over SDO by canopen (as at start-up)."""
    remotes, locals_ = {}, {}
    for node_id in NODES:
        local = drives.create_node(node_id, str(EDS_PATH))
        remote = master.add_node(node_id, str(EDS_PATH))
        for pdo in (remote.tpdo, remote.rpdo):
            pdo.read(from_od=True)
            pdo.save()
        local.tpdo.read()
        local.rpdo.read()
        remotes[node_id], locals_[node_id] = remote, local
    return remotes, locals_


def bench_canopen(cycles: int, repeats: int) -> float:
    channel = f"bench-{uuid.uuid4().hex}"
    master = canopen.Network().connect(interface="virtual", channel=channel)
    drives = canopen.Network().connect(interface="virtual", channel=channel)
    try:
        remotes, locals_ = _configure(master, drives)
        received = {"count": 0}
        all_in = threading.Event()
        expected = 2 * len(NODES)

        def on_tpdo(pdo_map):
            received["count"] += 1
            if received["count"] == expected:
                all_in.set()

        for remote in remotes.values():
            remote.tpdo[1].add_callback(on_tpdo)
            remote.tpdo[2].add_callback(on_tpdo)

        def on_sync(can_id, data, timestamp):
            for node_id, local in locals_.items():
                t1, t2 = local.tpdo[1], local.tpdo[2]
                t1["Position actual value"].raw = 123456 + node_id
                t1["Velocity actual value"].raw = -4321
                t2["Statusword"].raw = 0x0237
                t2["Torque actual value"].raw = local.rpdo[1]["Target torque"].raw
                t1.transmit()
                t2.transmit()

        drives.subscribe(SYNC_ID, on_sync)

        def cycle():
            received["count"] = 0
            all_in.clear()
            master.sync.transmit()
            if not all_in.wait(2.0):
                raise RuntimeError("TPDOs did not arrive")
            for node_id, remote in remotes.items():
                q = remote.tpdo[1]["Position actual value"].raw
                remote.tpdo[1]["Velocity actual value"].raw
                remote.tpdo[2]["Statusword"].raw
                remote.tpdo[2]["Torque actual value"].raw
                rpdo = remote.rpdo[1]
                rpdo["Controlword"].raw = 0x0F
                rpdo["Target torque"].raw = (q % 1000) - 500
                rpdo.transmit()

        return _per_cycle_us(cycle, cycles, repeats)
    finally:
        master.disconnect()
        drives.disconnect()


def bench_struct(cycles: int, repeats: int, inline: bool = False) -> float:
    channel = f"bench-{uuid.uuid4().hex}"
    master_net, drive_net = canopen.Network(), canopen.Network()
    for net in (master_net, drive_net):
        net.NOTIFIER_CYCLE = 0.05  # its Notifier must be gone (joined) before this thread reads the bus
        net.connect(interface="virtual", channel=channel)
    remotes, locals_ = _configure(master_net, drive_net)
    # layouts from canopen's maps; then the notifiers go and each side reads its own bus
    tpdo_layouts = {n: (PdoLayout(locals_[n].tpdo[1]), PdoLayout(locals_[n].tpdo[2])) for n in NODES}
    rpdo_layouts = {n: PdoLayout(remotes[n].rpdo[1]) for n in NODES}
    rx_layouts = {PdoLayout(remotes[n].tpdo[k]).cob_id: PdoLayout(remotes[n].tpdo[k]) for n in NODES for k in (1, 2)}
    rpdo_in = {PdoLayout(locals_[n].rpdo[1]).cob_id: PdoLayout(locals_[n].rpdo[1]) for n in NODES}
    for net in (master_net, drive_net):
        net.notifier.stop(5.0)  # joins its thread (0.05 s receive timeout)
    master_bus, drive_bus = master_net.bus, drive_net.bus
    stop = threading.Event()

    target = {n: 0 for n in NODES}

    def drive():
        while not stop.is_set():
            msg = drive_bus.recv(0.05)
            if msg is not None:
                handle(msg)

    def handle(msg):
        if msg.arbitration_id == SYNC_ID:
            for n in NODES:
                l1, l2 = tpdo_layouts[n]
                drive_bus.send(can.Message(arbitration_id=l1.cob_id, data=l1.pack(123456 + n, -4321),
                                           is_extended_id=False))
                drive_bus.send(can.Message(arbitration_id=l2.cob_id, data=l2.pack(0x0237, target[n]),
                                           is_extended_id=False))
        elif (layout := rpdo_in.get(msg.arbitration_id)) is not None:
            target[msg.arbitration_id - 0x200] = layout.unpack(msg.data)[1]

    if inline:  # the drive's side runs in this thread, between the master's sends and receives
        def drive_pump():
            while (msg := drive_bus.recv(0.0)) is not None:
                handle(msg)
    else:
        thread = threading.Thread(target=drive, daemon=True)
        thread.start()
    sync = can.Message(arbitration_id=SYNC_ID, data=b"", is_extended_id=False)
    expected = 2 * len(NODES)

    def cycle():
        master_bus.send(sync)
        if inline:
            drive_pump()
        values = {}
        while len(values) < expected:
            msg = master_bus.recv(2.0)
            if msg is None:
                raise RuntimeError("TPDOs did not arrive")
            layout = rx_layouts.get(msg.arbitration_id)
            if layout is not None:
                values[msg.arbitration_id] = layout.unpack(msg.data)
        for n in NODES:
            q = values[0x180 + n][0]
            layout = rpdo_layouts[n]
            master_bus.send(can.Message(arbitration_id=layout.cob_id, data=layout.pack(0x0F, (q % 1000) - 500),
                                        is_extended_id=False))

    try:
        return _per_cycle_us(cycle, cycles, repeats)
    finally:
        stop.set()
        if not inline:
            thread.join(2.0)
        master_bus.shutdown()
        drive_bus.shutdown()


def _per_cycle_us(cycle, cycles: int, repeats: int) -> float:
    for _ in range(min(cycles, 200)):
        cycle()  # warm-up
    samples = []
    for _ in range(repeats):
        start = time.perf_counter_ns()
        for _ in range(cycles):
            cycle()
        samples.append((time.perf_counter_ns() - start) / cycles / 1e3)
    return statistics.median(samples)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=9)
    args = parser.parse_args()
    canopen_us = bench_canopen(args.cycles, args.repeats)
    struct_us = bench_struct(args.cycles, args.repeats)
    inline_us = bench_struct(args.cycles, args.repeats, inline=True)
    print(f"one 2-joint CiA 402 bus cycle (SYNC + 4 TPDO + 2 RPDO) over `virtual`, median of {args.repeats} x "
          f"{args.cycles} cycles:")
    print(f"  canopen PDO objects + Notifier threads: {canopen_us:8.1f} us/cycle")
    print(f"  struct from canopen's maps, direct recv: {struct_us:8.1f} us/cycle  ({canopen_us / struct_us:.1f}x faster)")
    print(f"  the same, both sides in one thread:      {inline_us:8.1f} us/cycle  ({canopen_us / inline_us:.1f}x faster)")
    print("  budget: 1000 us/cycle at 1 kHz real time; about 90 us/cycle for lockstep 5x faster than real time")


if __name__ == "__main__":
    main()
