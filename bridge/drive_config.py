"""Drive configuration files (TOML): what is drive-specific about one setup.

The generic part read here: which drive protocol (`protocol = "cia402"`, required: a file says
what its drives speak), a description, the bus (bitrate, the load allowed, CAN FD) and the joints'
names; or, for an arm on several buses, [[buses]] instead of [bus], each with its channel and the
joints on it (bridge.multibus runs one master per bus);
the rest of the file (the joints' other keys, further tables) is the protocol's part, read by its
plug-in (bridge.protocols) into a DriveConfig subclass of its own. Pointing a scenario at other
drives is a change of this file, not of code. Every problem is one DriveConfigError naming the
file, the key and the problem."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Annotated

from msgspec import Meta

from core.spec import InputFileError, SpecError, SpecReader, read_toml

DEFAULT_DRIVE_CONFIG = Path(__file__).parent / "drives" / "virtual_two_link.toml"
COMMON_KEYS = ("description", "protocol", "bus", "buses", "joints")
STANDARD_BITRATES = (10_000, 20_000, 50_000, 125_000, 250_000, 500_000, 800_000, 1_000_000)
# CAN FD data-phase rates transceivers offer (ISO 11898-2:2016 specifies up to 5 Mbit/s, many reach 8)
FD_DATA_BITRATES = (1_000_000, 2_000_000, 4_000_000, 5_000_000, 8_000_000)


class DriveConfigError(InputFileError):
    """A drive configuration that cannot be used: file, key and problem, on one line."""


@dataclass(frozen=True)
class DriveConfig:
    """The generic part; a protocol's config adds its fields (and its joints carry `.name`)."""

    path: Path
    description: str
    protocol: str
    bitrate: int  # bit/s
    max_bus_load_percent: float  # refuse a configuration whose worst-case load exceeds this
    fd: bool  # CAN FD frames (ISO 11898-1:2015 FDF), with bit-rate switch when data_bitrate > bitrate
    data_bitrate: int  # bit/s of the FD data phase; = bitrate for classic frames
    buses: tuple  # BusLayout per bus of a [[buses]] file, the arm's joint order within each; () for [bus]
    joints: tuple  # per joint: the protocol's joint record, with .name

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    def bus_configs(self) -> list[tuple["BusLayout", "DriveConfig"]]:
        """Per bus: its layout and this protocol's config of its joints alone (what one master and one
        set of virtual drives are made from); one bus, this config, for a [bus] file."""
        if not self.buses:
            return [(BusLayout("bus", "", tuple(range(len(self.joints))), self.bitrate, self.max_bus_load_percent,
                               self.fd, self.data_bitrate), self)]
        return [(bus, replace(self, joints=tuple(self.joints[j] for j in bus.joints), bitrate=bus.bitrate,
                              max_bus_load_percent=bus.max_load_percent, fd=bus.fd, data_bitrate=bus.data_bitrate,
                              buses=())) for bus in self.buses]

    def check_joint_count(self, n_joints: int) -> None:
        if len(self.joints) != n_joints:
            raise DriveConfigError(self.path, "joints",
                                   f"configures {len(self.joints)} drives, the plant has {n_joints} joints")


@dataclass(frozen=True)
class BusLayout:
    """One bus of a [[buses]] file, as read: which joints (indices in the arm's order) are on it."""

    name: str
    channel: str  # "INTERFACE:CHANNEL" (bridge.bus.BusSpec), "" where the file gives none
    joints: tuple[int, ...]
    bitrate: int  # bit/s
    max_load_percent: float
    fd: bool
    data_bitrate: int  # bit/s


class NodeIdsPerBus:
    """A protocol's node ids (or CAN ids) checked as its [[joints]] are read: unique per bus, as a real
    arm reuses ids 1-3 on each of its buses (over the whole file for a [bus] file). common: the
    generic part _common read (its "buses")."""

    def __init__(self, common: dict, what: str = "node id"):
        self.what = what
        self._bus_of = {j: layout.name for layout in common["buses"] for j in layout.joints}
        self._seen: dict[tuple[str, int], str] = {}  # (bus name, id) -> joint name

    def add(self, key: str, joint: int, name: str, node_id: int) -> None:
        """joint: its index in the file's [[joints]]; SpecError on key naming the other joint and the bus."""
        bus = self._bus_of.get(joint, "")
        other = self._seen.setdefault((bus, node_id), name)
        if other != name:  # joint names are distinct
            on = f" on bus {bus!r}" if bus else ""
            raise SpecError(key, f"{self.what} {node_id} is already joint {other!r}{on}")


_BITRATE = Annotated[int, Meta(description="CAN bit rate (FD: of the arbitration phase), one of "
                               + ", ".join(map(str, STANDARD_BITRATES)), extra={"unit": "bit/s"})]
_MAX_LOAD = Annotated[float, Meta(ge=1, le=100, description="refuse a configuration whose worst-case bus load "
                                  "exceeds this", extra={"unit": "%"})]
_FD = Annotated[bool, Meta(description="CAN FD frames (ISO 11898-1:2015): python-can fd=True; the protocol's "
                           "frames go as FD frames, with bit-rate switch at data_bitrate")]
_DATA_BITRATE = Annotated[int, Meta(description="FD only: bit rate of the data phase, one of "
                                    + ", ".join(map(str, FD_DATA_BITRATES)) + "; default: bitrate (no switch)",
                                    extra={"unit": "bit/s"})]


@dataclass(frozen=True)
class BusTable:
    """The [bus] table of a drive file."""

    bitrate: _BITRATE
    max_load_percent: _MAX_LOAD = 100.0
    fd: _FD = False
    data_bitrate: _DATA_BITRATE | None = None


@dataclass(frozen=True)
class BusesEntry:
    """One [[buses]] entry of a drive file (instead of [bus]): a bus and the joints on it."""

    joints: Annotated[tuple[str, ...], Meta(min_length=1, description="names of the [[joints]] on this bus; every joint "
                                      "is on exactly one bus")]
    bitrate: _BITRATE
    channel: Annotated[str, Meta(description="INTERFACE:CHANNEL of this bus (socketcan:can1, ...), unique in the "
                                 "file; default: none (in-process runs give each bus a channel of its own)")] = ""
    name: Annotated[str, Meta(description="the bus's name in reports and messages; default: the channel, "
                              "else bus1, bus2, ...")] = ""
    max_load_percent: _MAX_LOAD = 100.0
    fd: _FD = False
    data_bitrate: _DATA_BITRATE | None = None


def load_drive_config(path: str | Path | None = None) -> DriveConfig:
    """Read and check a drive configuration file (the shipped virtual two-link one by default)."""
    from bridge import protocols

    path = Path(path) if path is not None else DEFAULT_DRIVE_CONFIG
    data = read_toml(path, DriveConfigError)
    try:
        root = SpecReader(data, "")
        name = root.string("protocol", choices=protocols.names())
        protocol = protocols.get(name)
        root.allow_keys(*COMMON_KEYS, *protocol.config_keys)
        common, joints = _common(path, root, name, protocol.joint_keys)
        return protocol.read_config(common, root, joints)
    except SpecError as error:
        raise DriveConfigError(path, error.key, error.message) from None


def _common(path: Path, root: SpecReader, protocol: str, joint_keys) -> tuple[dict, list[tuple[str, SpecReader]]]:
    joints: list[tuple[str, SpecReader]] = []
    names: set[str] = set()
    for entry in root.tables("joints"):
        entry.allow_keys("name", *joint_keys)
        name = entry.string("name", f"joint{len(joints) + 1}")
        if name in names:
            raise SpecError(f"{entry.key}.name", f"joint name {name!r} is used twice")
        names.add(name)
        joints.append((name, entry))
    if root.has("buses"):
        if root.has("bus"):
            raise SpecError("buses", "give either [bus] (one bus) or [[buses]] (several), not both")
        buses = _buses(root, [name for name, _ in joints])
        first = buses[0]
        rates = {"bitrate": first.bitrate, "max_bus_load_percent": first.max_load_percent, "fd": first.fd,
                 "data_bitrate": first.data_bitrate}  # the first bus's: each master gets its own bus's
    else:
        bus = root.table("bus").convert(BusTable)
        buses = ()
        _check_bitrate("bus", bus.bitrate)
        rates = {"bitrate": bus.bitrate, "max_bus_load_percent": bus.max_load_percent, "fd": bus.fd,
                 "data_bitrate": _data_bitrate("bus", bus)}
    common = {"path": path, "description": root.string("description", ""), "protocol": protocol,
              **rates, "buses": buses}
    return common, joints


def _check_bitrate(key: str, bitrate: int) -> None:
    if bitrate not in STANDARD_BITRATES:
        raise SpecError(f"{key}.bitrate",
                        f"{bitrate} is not a CAN bitrate (one of {', '.join(map(str, STANDARD_BITRATES))})")


def _data_bitrate(key: str, bus: BusTable | BusesEntry) -> int:
    if bus.data_bitrate is None:
        return bus.bitrate
    if not bus.fd:
        raise SpecError(f"{key}.data_bitrate", "is for CAN FD only: set fd = true, or remove it")
    if bus.data_bitrate not in FD_DATA_BITRATES:
        raise SpecError(f"{key}.data_bitrate", f"{bus.data_bitrate} is not a CAN FD data bit rate "
                        f"(one of {', '.join(map(str, FD_DATA_BITRATES))})")
    return bus.data_bitrate


def _buses(root: SpecReader, joint_names: list[str]) -> tuple[BusLayout, ...]:
    """The [[buses]] entries: every joint on exactly one bus, channels and names unique."""
    index = {name: j for j, name in enumerate(joint_names)}
    on_bus: dict[str, str] = {}  # joint name -> key of the bus it is on
    channels: dict[str, str] = {}
    bus_names: dict[str, str] = {}
    layouts = []
    for b, entry in enumerate(root.tables("buses")):
        bus = entry.convert(BusesEntry)
        _check_bitrate(entry.key, bus.bitrate)
        data_bitrate = _data_bitrate(entry.key, bus)
        if bus.channel:
            from bridge.bus import BusConfigError, BusSpec

            try:
                channel = str(BusSpec.parse(bus.channel))
            except BusConfigError as error:
                raise SpecError(f"{entry.key}.channel", str(error)) from None
            if channel in channels:
                raise SpecError(f"{entry.key}.channel", f"{channel!r} is already the channel of {channels[channel]}")
            channels[channel] = entry.key
        else:
            channel = ""
        name = bus.name or channel or f"bus{b + 1}"
        if name in bus_names:
            raise SpecError(f"{entry.key}.name", f"bus name {name!r} is already {bus_names[name]}'s")
        bus_names[name] = entry.key
        for joint in bus.joints:
            if joint not in index:
                raise SpecError(f"{entry.key}.joints", f"no [[joints]] entry is named {joint!r} "
                                f"(joints: {', '.join(joint_names)})")
            if joint in on_bus:
                where = "this bus" if on_bus[joint] == entry.key else on_bus[joint]
                raise SpecError(f"{entry.key}.joints", f"joint {joint!r} is already on {where}: a joint is on one bus")
            on_bus[joint] = entry.key
        joints = tuple(sorted(index[joint] for joint in bus.joints))  # in the arm's joint order
        layouts.append(BusLayout(name, channel, joints, bus.bitrate, bus.max_load_percent, bus.fd, data_bitrate))
    if not layouts:
        raise SpecError("buses", "lists no bus")
    missing = [name for name in joint_names if name not in on_bus]
    if missing:
        raise SpecError("buses", f"joint {missing[0]!r} is on no bus: list it in the joints of one [[buses]] entry")
    return tuple(layouts)
