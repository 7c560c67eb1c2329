"""What the virtual drives count: every frame they receive exactly once (taken by a service, or
ignored by why) and the faults they raised."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from bridge.wire import WireCounters


@dataclass
class DriveFault:
    sync_index: int  # of the SYNC handled (or last handled), 0 = the first after NMT start
    joint: int
    code: int  # EMCY error code
    text: str


@dataclass
class DriveWireCounters(WireCounters):
    """The generic ignored kinds (forged_own_id: on an id these drives transmit on, not a copy of
    what they sent) and the drives' own: not_operational (SYNC with no simulation running: no node
    OPERATIONAL, or the plant reset at NMT start failed; a node's RPDO outside OPERATIONAL: CiA 301
    processes no PDO there). Both are in the ignored total; own_echo is not."""

    not_operational: int = 0

    @property
    def ignored(self) -> int:
        return super().ignored + self.not_operational


@dataclass
class DriveReport:
    """frames: every frame handle() was given. Taken: syncs (served: the plant sampled, TPDOs sent),
    rpdos_taken, nmt (well-formed NMT commands, for these nodes or others), sdo_requests (to
    canopen's SDO servers, which answer garbage with an abort). The rest is in wire, once each."""

    syncs: int = 0
    tpdos_sent: int = 0
    rpdos_taken: int = 0
    nmt: int = 0
    sdo_requests: int = 0
    frames: int = 0
    clamped: list[int] = field(default_factory=list)  # per joint: target torques clamped to max torque
    faults: list[DriveFault] = field(default_factory=list)
    fault_resets: int = 0  # faults left by a fault reset (each with its error-reset EMCY 0x0000)
    internal_errors: int = 0  # exceptions caught while handling a frame or a watchdog (drives faulted)
    wire: DriveWireCounters = field(default_factory=DriveWireCounters)

    @property
    def taken(self) -> int:
        return self.syncs + self.rpdos_taken + self.nmt + self.sdo_requests

    @property
    def counted(self) -> int:
        """Frames in some category: equals frames (each frame is counted once)."""
        return self.taken + self.wire.ignored + self.wire.own_echo

    def as_dict(self) -> dict:
        """The counts for a report (bus.json): frames by category, faults as dicts."""
        out = asdict(self)
        out["taken"], out["ignored"] = self.taken, self.wire.ignored
        return out
