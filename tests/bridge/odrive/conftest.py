"""Shared set-up of the ODrive plug-in's tests: the shipped drive file, timings replaced, a manual
master loop, and a listener of what went on the wire."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from bridge.drive_config import DriveConfig, load_drive_config

ROOT = Path(__file__).resolve().parents[3]
ODRIVE_FILE = ROOT / "bridge" / "drives" / "odrive_two_link.toml"


@pytest.fixture(scope="session")
def odrive() -> DriveConfig:
    return load_drive_config(ODRIVE_FILE)


def with_timing(config: DriveConfig, **timing) -> DriveConfig:
    return dataclasses.replace(config, timing=dataclasses.replace(config.timing, **timing))


def with_joints(config: DriveConfig, **fields) -> DriveConfig:
    return dataclasses.replace(config, joints=tuple(dataclasses.replace(j, **fields) for j in config.joints))


def drain(bus) -> list:
    """Every frame queued on a listening bus."""
    frames = []
    while (msg := bus.recv(0.0)) is not None:
        frames.append(msg)
    return frames
