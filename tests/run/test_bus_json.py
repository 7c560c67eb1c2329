"""bus.json holds both sides' counts: the master's report at its top level, the in-process virtual
drives' in its "drives" section; each frame one side sent is one the other counted."""

import json
from pathlib import Path

from core.scenario import load_scenario
from sofntsm.run import run_on_bus, write_bus_json

PAPER = Path(__file__).parents[2] / "scenarios" / "paper.toml"


def test_bus_json_has_a_section_per_side_and_they_agree(tmp_path):
    scenario = load_scenario(PAPER).with_duration(0.2)
    run = run_on_bus(scenario, scenario.controller)
    write_bus_json(run, tmp_path)
    bus = json.loads((tmp_path / "bus.json").read_text())
    master, drives = bus["frames_received"], bus["drives"]
    assert run.result.safe_stop is None and bus["periods"] == 200
    # every SYNC of the run answered with one TPDO per mapped PDO (2 per drive), each taken by the master
    assert drives["syncs"] == 200 and drives["tpdos_sent"] == master["handled"]["tpdo"] == 4 * 200
    assert drives["rpdos_taken"] == 2 * 200 and drives["faults"] == [] and drives["clamped"] == [0, 0]
    assert set(drives["wire"]) >= {"unknown_id", "wrong_length", "own_echo"}
    assert master["total"] == sum(master["handled"].values()) + master["ignored"] + master["own_echo"]
