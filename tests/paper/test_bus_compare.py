"""Over the virtual bus the paper's controllers are not clipped (the paper's arm has no torque limit):
`compare` gives the direct loop's ISV and marks nothing; a scenario that sets a limit gets its mark."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from sofntsm.run import PAPER_CONTROLLERS

PAPER = (Path(__file__).parents[2] / "scenarios" / "paper.toml").resolve()


def compare(out: Path, scenario: Path, bus: str, *args: str) -> subprocess.CompletedProcess:
    result = subprocess.run([sys.executable, "-m", "sofntsm.cli", "compare", str(scenario), "--bus", bus,
                             "--rerun", "none", "--out", str(out), *args], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    return result


def summaries(out: Path) -> dict[str, dict]:
    return {name: json.loads((out / name / "metrics.json").read_text()) for name in PAPER_CONTROLLERS}


def test_the_paper_over_the_virtual_bus_gives_the_direct_loops_isv_unmarked(tmp_path):
    bus = compare(tmp_path / "bus", PAPER, "virtual", "--paper")
    compare(tmp_path / "direct", PAPER, "direct")
    over_bus, direct = summaries(tmp_path / "bus"), summaries(tmp_path / "direct")
    for name in PAPER_CONTROLLERS:
        assert over_bus[name]["clamped_commands"] == 0 and over_bus[name]["isv_signal"] == "tau_applied"
        for joint in ("joint1", "joint2"):
            isv, expected = over_bus[name]["metrics"]["isv"][joint], direct[name]["metrics"]["isv"][joint]
            assert isv == pytest.approx(expected, rel=0.01), (name, joint)
    table = (tmp_path / "bus" / "table.txt").read_text()
    assert "[1]" not in table and "[1]" not in bus.stdout  # no mark, no footnote
    assert "ISV: ∫ τ² dt of the torque the actuators applied (tau_applied)" in table


def test_a_scenario_limit_over_the_virtual_bus_gets_the_mark_and_the_footnote(tmp_path):
    scenario = tmp_path / "limited.toml"
    scenario.write_text(f'include = "{PAPER}"\n[hardware]\ntorque_limit_nm = [20.0, 8.0]\n')
    out = tmp_path / "cmp"
    result = compare(out, scenario, "virtual", "--duration", "0.3", "--controllers", "mobayen", "--paper")
    clamped = json.loads((out / "mobayen" / "metrics.json").read_text())["clamped_commands"]
    assert clamped > 0, "the limit must bite in this test"
    note = f"[1] mobayen: torque clamped to the limit in {clamped} of 300 periods (ISV is of the applied torque)"
    for text in ((out / "table.txt").read_text(), (out / "paper_table.txt").read_text(), result.stdout):
        assert "mobayen [1]" in text and note in text
