"""The DBC of a setup's frames, from its drive file (the protocol's plug-in describes them):

    python -m bridge.dbc DRIVE_CONFIG.toml OUT.dbc
"""

from __future__ import annotations

import sys
from pathlib import Path

from bridge import protocols
from bridge.drive_config import load_drive_config


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m bridge.dbc DRIVE_CONFIG.toml OUT.dbc", file=sys.stderr)
        return 2
    config = load_drive_config(args[0])
    Path(args[1]).write_text(protocols.for_config(config).database(config).as_dbc_string())
    return 0


if __name__ == "__main__":
    sys.exit(main())
