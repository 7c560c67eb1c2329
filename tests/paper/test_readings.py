"""Each scenarios/paper_<what>.toml reads one sentence of the paper differently: it includes paper.toml,
quotes the sentence in its top comment, and changes exactly the one thing it names."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from core.scenario import load_scenario

SCENARIOS = Path(__file__).parents[2] / "scenarios"

# file: (what differs from paper.toml, as a function of the two scenarios), the things that may differ
READINGS = {
    "paper_static_torque.toml": {"controller_options": {"sofntsm": {"initial_torque": "static_equivalent"}}},
    "paper_no_load.toml": {"plant_parameters": {"m2_load": 1.5}},
    "paper_mobayen_scalar.toml": {"controller_options": {"mobayen": {"sliding": "scalar"}}},
    "paper_levant.toml": {"controller_options": {"sofntsm": {"acceleration_estimator": "levant"}}},
    "paper_tf10.toml": {"duration_s": 10.0},
    "paper_period_0p1ms.toml": {"period_s": 1e-4},
}
COMPARED = ("duration_s", "period_s", "controller", "plant_parameters", "model", "measurement_spec",
            "controller_options", "actuation", "torque_limit_nm")


def _fields(scenario) -> dict:
    return {name: getattr(scenario, name) for name in COMPARED}


def _apply(fields: dict, changes: dict) -> dict:
    out = dict(fields)
    for name, change in changes.items():
        if name == "controller_options":
            out[name] = {**out[name], **{controller: dataclasses.replace(out[name][controller], **options)
                                         for controller, options in change.items()}}
        elif name == "plant_parameters":
            out[name] = {**out[name], **change}
        else:
            out[name] = change
    return out


def test_every_paper_reading_file_is_listed_here():
    files = {path.name for path in SCENARIOS.glob("paper_*.toml")} - {"paper_noise.toml"}
    assert files == set(READINGS)


@pytest.mark.parametrize("file", sorted(READINGS))
def test_a_reading_changes_only_what_it_names(file):
    paper = load_scenario(SCENARIOS / "paper.toml")
    reading = load_scenario(SCENARIOS / file)
    assert _fields(reading) == _apply(_fields(paper), READINGS[file])
    assert _fields(reading) != _fields(paper)
    t = np.linspace(0.0, 5.0, 101)
    np.testing.assert_array_equal(np.array(reading.reference.sample_many(t)), np.array(paper.reference.sample_many(t)))


@pytest.mark.parametrize("file", sorted(READINGS))
def test_a_reading_includes_paper_toml_and_quotes_the_sentence_it_reads(file):
    text = (SCENARIOS / file).read_text()
    comment = text.split("\n\n", 1)[0]
    assert all(line.startswith("#") for line in comment.splitlines())
    assert comment.count('"') >= 2 and "paper.toml" in comment
    assert 'include = "paper.toml"' in text
