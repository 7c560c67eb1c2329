"""The shipped drive configuration written to a test's folder with other timings (tests that run
the CLI, or two processes, take drive configurations as files)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).parents[1]


def drive_config(tmp_path: Path, **timing) -> Path:
    text = (ROOT / "bridge" / "drives" / "virtual_two_link.toml").read_text()
    text = text.replace('eds = "../', f'eds = "{ROOT}/bridge/')
    for key, value in timing.items():
        lines = [line for line in text.splitlines() if line.startswith(f"{key} = ")]
        assert lines, key
        text = text.replace(lines[0], f"{key} = {value}")
    path = tmp_path / "drives.toml"
    path.write_text(text)
    return path
