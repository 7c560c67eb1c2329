"""Shared set-up of the MIT-mode tests: the shipped drive file, with other timings, as a config or a file."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from bridge.drive_config import DriveConfig, load_drive_config

ROOT = Path(__file__).resolve().parents[3]
MIT_FILE = ROOT / "bridge" / "drives" / "mit_two_link.toml"


@pytest.fixture(scope="session")
def mit() -> DriveConfig:
    return load_drive_config(MIT_FILE)


def mit_timing(config: DriveConfig, **timing) -> DriveConfig:
    return dataclasses.replace(config, timing=dataclasses.replace(config.timing, **timing))


def mit_joints(config: DriveConfig, **fields) -> DriveConfig:
    return dataclasses.replace(config, joints=tuple(dataclasses.replace(j, **fields) for j in config.joints))


def mit_file(tmp_path: Path, replace: dict[str, str] | None = None) -> Path:
    """The shipped file with lines starting `key = ` replaced by `key = value` (the first of each)."""
    text = MIT_FILE.read_text()
    for key, value in (replace or {}).items():
        line = next(line for line in text.splitlines() if line.startswith(f"{key} = "))
        text = text.replace(line, f"{key} = {value}", 1)
    path = tmp_path / "mit.toml"
    path.write_text(text)
    return path
