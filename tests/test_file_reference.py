"""docs/file_reference.md is what scripts/file_reference.py writes from the records the files are checked against."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_file_reference_is_current():
    check = subprocess.run([sys.executable, str(ROOT / "scripts" / "file_reference.py"), "--check"],
                           capture_output=True, text=True)
    assert check.returncode == 0, check.stderr


def test_the_reference_lists_each_bound_the_checks_use():
    from sofntsm.file_reference import generate

    text = generate()
    assert "| `node_id` | integer |  | >= 1, <= 127 |" in text
    assert "| `period_s` | number | s | finite, >= 1e-06, <= 1 | `0.001` |" in text
    assert "[controllers.sofntsm]" in text and "| `mu` | number |" in text
