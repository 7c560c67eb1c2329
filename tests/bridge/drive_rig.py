"""The virtual drives alone on a bus with a plain canopen network as the other side: what a
standard CANopen master (not the project's Cia402Master) sees of them.

Lockstep: both on a LockstepBus channel (the drives answer inside the sender's send), the drives'
watchdogs in a DriveThread. Real time: python-can `virtual`, the drives polling in their thread."""

from __future__ import annotations

import time
import uuid

import can
import canopen
from canopen.network import MessageListener

from bridge.cia402.drive import VirtualDrives
from bridge.inprocess import DriveThread
from bridge.lockstep import LockstepBus
from core.plant_setup import configure_plant
from plant_fmu.plant import PlantFmu


class _CountingLockstepBus(LockstepBus):
    """Counts the frames this side puts on the channel (in lockstep the drives see each of them)."""

    sent = 0

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent += 1
        super().send(msg, timeout)


class DriveRig:
    def __init__(self, scenario, config, mode: str = "lockstep", plant: PlantFmu | None = None):
        channel = f"rig-{uuid.uuid4().hex}"
        if mode == "lockstep":
            self.drive_bus, self.bus = LockstepBus(channel), _CountingLockstepBus(channel)
        else:
            self.drive_bus = can.Bus(interface="virtual", channel=channel)
            self.bus = can.Bus(interface="virtual", channel=channel)
        self.config = config
        self._owns_plant = plant is None
        self.plant = plant or PlantFmu()
        configure_plant(self.plant, scenario)
        self.drives = VirtualDrives(self.drive_bus, self.plant, config, scenario.measurement(), mode)
        self.frames = can.BufferedReader()  # everything the master's side receives
        self.network = canopen.Network(self.bus)
        self.notifier = can.Notifier(self.bus, [MessageListener(self.network), self.frames], timeout=0.02)
        self.thread = DriveThread(self.drives, self.drive_bus)
        self.thread.start()

    @property
    def lock(self):
        """Held while touching the drives' state from the test (the drives' thread uses it too)."""
        return self.thread.lock

    def remote(self, j: int, node_class=canopen.RemoteNode, sdo_timeout_s: float = 1.0):
        joint = self.config.joints[j]
        node = node_class(joint.node_id, canopen.import_od(str(self.config.eds_path), joint.node_id))
        self.network.add_node(node)
        node.sdo.RESPONSE_TIMEOUT = sdo_timeout_s
        return node

    def send(self, cob_id: int, data: bytes = b"") -> None:
        self.bus.send(can.Message(arbitration_id=cob_id, data=data, is_extended_id=False))

    def sync(self, n: int = 1) -> None:
        for _ in range(n):
            self.send(0x80)

    def received(self, seconds: float = 0.2) -> list[can.Message]:
        """Frames received since the last call, waiting up to `seconds` for more."""
        out, deadline = [], time.monotonic() + seconds
        while (msg := self.frames.get_message(max(0.0, deadline - time.monotonic()))) is not None:
            out.append(msg)
        return out

    def close(self) -> None:
        self.network.sync.stop()
        self.thread.stop()
        self.drives.close()
        self.notifier.stop(2.0)
        self.bus.shutdown()
        self.drive_bus.shutdown()
        if self._owns_plant:
            self.plant.close()

    def __enter__(self) -> "DriveRig":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
