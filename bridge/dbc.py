"""The DBC of a setup's frames, from its drive file (the protocol's plug-in describes them):

    python -m bridge.dbc DRIVE_CONFIG.toml OUT.dbc

A DBC describes one bus (its frame ids are the bus's): for a [[buses]] file, whose buses may reuse
node ids, one DBC per bus, OUT_BUSNAME.dbc (the bus's name with what is not a letter, digit, - or _
as _), each of that bus's joints alone."""

from __future__ import annotations

import re
import sys
from pathlib import Path

from bridge import protocols
from bridge.drive_config import DriveConfig, DriveConfigError, load_drive_config


def dbc_paths(config: DriveConfig, out: Path) -> list[tuple[DriveConfig, Path]]:
    """(the config of one bus's joints, the DBC file it goes to) per bus: out itself for a [bus] file."""
    if not config.buses:
        return [(config, out)]
    paths = [(bus_config, out.with_name(f"{out.stem}_{re.sub(r'[^A-Za-z0-9_-]', '_', layout.name)}{out.suffix}"))
             for layout, bus_config in config.bus_configs()]
    if len({path for _, path in paths}) < len(paths):
        raise DriveConfigError(config.path, "buses", "two bus names give one DBC file name "
                               f"({', '.join(path.name for _, path in paths)}): name the buses apart")
    return paths


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m bridge.dbc DRIVE_CONFIG.toml OUT.dbc", file=sys.stderr)
        return 2
    config = load_drive_config(args[0])
    protocol = protocols.for_config(config)
    for bus_config, path in dbc_paths(config, Path(args[1])):
        path.write_text(protocol.database(bus_config).as_dbc_string())
    return 0


if __name__ == "__main__":
    sys.exit(main())
