"""The mutation classes of the files `sofntsm run` reads, over generated files: every number and
string of the paper's scenario and of the default drive file replaced in turn by an absurd value
(huge, tiny, an integer past 64 bits' half, not finite, text, a boolean, a table; a string empty,
with a control character, a number, an array). Each ends in exit 2 with one line naming the
file, the mutated key and the problem, or in a run (0) or a safe stop with its trace kept (3); never
a traceback."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest
import tomli_w

from bridge.drive_config import DEFAULT_DRIVE_CONFIG
from sofntsm.cli import EXIT_BAD_INPUT, EXIT_OK, EXIT_SAFE_STOP, main

PAPER = (Path(__file__).parents[2] / "scenarios" / "paper.toml").resolve()
NUMBER_MUTATIONS = {"1e308": 1e308, "-1e308": -1e308, "1e-300": 1e-300, "2**63": 2**63, "nan": math.nan,
                    "-inf": -math.inf, "text": "ten", "true": True, "table": {"x": 1}}
TEXT_MUTATIONS = {"1e308": 1e308, "empty": "", "control character": "a\x01b", "array": ["a"]}


def _leaves(value, key: str = ""):
    """(dotted key, path, mutations) of every number and string in parsed TOML: path is the keys and
    indices down to it."""
    if isinstance(value, dict):
        for name, item in value.items():
            yield from ((k, (name,) + p, m) for k, p, m in _leaves(item, f"{key}.{name}" if key else name))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from ((k, (i,) + p, m) for k, p, m in _leaves(item, f"{key}[{i}]"))
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        yield key, (), NUMBER_MUTATIONS
    elif isinstance(value, str):
        yield key, (), TEXT_MUTATIONS


def _mutated(tables: dict, path: tuple, value) -> dict:
    copy = tomllib.loads(tomli_w.dumps(tables))
    parent = copy
    for step in path[:-1]:
        parent = parent[step]
    parent[path[-1]] = value
    return copy


def _cases(tables: dict):
    for key, path, mutations in _leaves(tables):
        for what, value in mutations.items():
            yield pytest.param(path, value, key, id=f"{key} = {what}")


def _check(code: int, err: str, path: Path, key: str, out: Path) -> None:
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert code in (EXIT_OK, EXIT_BAD_INPUT, EXIT_SAFE_STOP), err
    if code == EXIT_BAD_INPUT:
        assert len(lines) == 1, lines
        assert lines[0].startswith(f"sofntsm run: {path}: {key}: "), lines[0]
    elif code == EXIT_SAFE_STOP:
        assert (out / "trace.csv").exists() and (out / "metrics.json").exists()


PAPER_TABLES = tomllib.loads(PAPER.read_text())


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # a mutated run may overflow on its way to its safe stop
@pytest.mark.parametrize("path, value, key", list(_cases(PAPER_TABLES)))
def test_a_mutated_scenario_is_refused_on_its_key_or_runs(capsys, tmp_path, path, value, key):
    scenario = tmp_path / "mutated.toml"
    scenario.write_text(tomli_w.dumps(_mutated(PAPER_TABLES, path, value)))
    out = tmp_path / "out"
    code = main(["run", str(scenario), "--bus", "direct", "--duration", "0.01", "--rerun", "none", "--out", str(out)])
    _check(code, capsys.readouterr().err, scenario, key, out)


DRIVE_TABLES = tomllib.loads(DEFAULT_DRIVE_CONFIG.read_text())
DRIVE_TABLES["eds"] = str(DEFAULT_DRIVE_CONFIG.parent / DRIVE_TABLES["eds"])


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("path, value, key", list(_cases(DRIVE_TABLES)))
def test_a_mutated_drive_file_is_refused_on_its_key_or_runs(capsys, tmp_path, path, value, key):
    drives = tmp_path / "drives.toml"
    drives.write_text(tomli_w.dumps(_mutated(DRIVE_TABLES, path, value)))
    out = tmp_path / "out"
    code = main(["run", str(PAPER), "--bus", "virtual", "--drives", str(drives), "--duration", "0.01",
                 "--rerun", "none", "--out", str(out)])
    _check(code, capsys.readouterr().err, drives, key, out)
