"""Drive configuration files (TOML): what is drive-specific about one setup.

The generic part read here: which drive protocol (`protocol = "cia402"`, required: a file says
what its drives speak), a description, the bus (bitrate, the load allowed) and the joints' names;
the rest of the file (the joints' other keys, further tables) is the protocol's part, read by its
plug-in (bridge.protocols) into a DriveConfig subclass of its own. Pointing a scenario at other
drives is a change of this file, not of code. Every problem is one DriveConfigError naming the
file, the key and the problem."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

from msgspec import Meta

from core.spec import InputFileError, SpecError, SpecReader, read_toml

DEFAULT_DRIVE_CONFIG = Path(__file__).parent / "drives" / "virtual_two_link.toml"
COMMON_KEYS = ("description", "protocol", "bus", "joints")
STANDARD_BITRATES = (10_000, 20_000, 50_000, 125_000, 250_000, 500_000, 800_000, 1_000_000)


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
    joints: tuple  # per joint: the protocol's joint record, with .name

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    def check_joint_count(self, n_joints: int) -> None:
        if len(self.joints) != n_joints:
            raise DriveConfigError(self.path, "joints",
                                   f"configures {len(self.joints)} drives, the plant has {n_joints} joints")


@dataclass(frozen=True)
class BusTable:
    """The [bus] table of a drive file."""

    bitrate: Annotated[int, Meta(description="CAN bit rate, one of " + ", ".join(map(str, STANDARD_BITRATES)),
                                 extra={"unit": "bit/s"})]
    max_load_percent: Annotated[float, Meta(ge=1, le=100, description="refuse a configuration whose worst-case "
                                            "bus load exceeds this", extra={"unit": "%"})] = 100.0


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
    bus = root.table("bus").convert(BusTable)
    if bus.bitrate not in STANDARD_BITRATES:
        raise SpecError("bus.bitrate",
                        f"{bus.bitrate} is not a CAN bitrate (one of {', '.join(map(str, STANDARD_BITRATES))})")
    joints: list[tuple[str, SpecReader]] = []
    names: set[str] = set()
    for entry in root.tables("joints"):
        entry.allow_keys("name", *joint_keys)
        name = entry.string("name", f"joint{len(joints) + 1}")
        if name in names:
            raise SpecError(f"{entry.key}.name", f"joint name {name!r} is used twice")
        names.add(name)
        joints.append((name, entry))
    common = {"path": path, "description": root.string("description", ""), "protocol": protocol,
              "bitrate": bus.bitrate, "max_bus_load_percent": bus.max_load_percent}
    return common, joints
