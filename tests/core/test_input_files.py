"""Input files that are not what they should be (issue 10): binary, not UTF-8, a folder, a FIFO, a
symlink loop, nested too deeply, include cycles and chains. Each ends in one line naming the file, the
key and the problem with exit code 2, at once (a FIFO is never opened), never a traceback or a hang."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import core.scenario
from core.scenario import MAX_INCLUDE_DEPTH, ScenarioError, load_scenario
from sofntsm.cli import EXIT_BAD_INPUT, main

PAPER = (Path(__file__).parents[2] / "scenarios" / "paper.toml").resolve()


def bad_file(tmp_path: Path, kind: str) -> Path:
    path = tmp_path / f"{kind}.toml"
    if kind == "binary":
        path.write_bytes(bytes(range(256)) * 4)
    elif kind == "latin1":
        path.write_bytes('[scenario]\nname = "caf\xe9"\n'.encode("latin-1"))
    elif kind == "folder":
        path.mkdir()
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind == "symlink_loop":
        path.symlink_to(path)
    elif kind == "deep":
        path.write_text("x = " + "[" * 100_000 + "]" * 100_000 + "\n")
    return path


CASES = [("binary", "not UTF-8 text"), ("latin1", "not UTF-8 text"), ("folder", "is a folder, not a file"),
         ("fifo", "is not a regular file"), ("symlink_loop", "cannot be read"), ("deep", "nested too deeply")]


@pytest.mark.parametrize("kind, problem", CASES)
def test_a_scenario_path_that_is_no_scenario_file(capsys, tmp_path, kind, problem):
    path = bad_file(tmp_path, kind)
    code = main(["run", str(path), "--out", str(tmp_path / "out")])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == EXIT_BAD_INPUT and len(lines) == 1
    assert lines[0].startswith(f"sofntsm run: {path}: ") and problem in lines[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("kind, problem", CASES)
def test_a_drive_file_that_is_no_drive_file(capsys, tmp_path, kind, problem):
    path = bad_file(tmp_path, kind)
    code = main(["run", str(PAPER), "--drives", str(path), "--out", str(tmp_path / "out")])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == EXIT_BAD_INPUT and len(lines) == 1
    assert lines[0].startswith(f"sofntsm run: {path}: ") and problem in lines[0]


@pytest.mark.parametrize("include, problem", [
    ('""', "expected the path of a scenario file"),
    ("3", "expected the path of a scenario file"),
    ('"."', "is a folder, not a file"),
    ('"absent.toml"', "absent.toml: no such file"),
])
def test_an_include_that_names_no_scenario_file(tmp_path, include, problem):
    path = tmp_path / "child.toml"
    path.write_text(f"include = {include}\n")
    with pytest.raises(ScenarioError) as raised:
        load_scenario(path)
    assert raised.value.path == path and raised.value.key == "include"
    assert problem in raised.value.problem


def write_cycle(tmp_path: Path, names: list[str]) -> list[Path]:
    paths = [tmp_path / name for name in names]
    for path, included in zip(paths, paths[1:] + paths[:1]):
        path.write_text(f'include = "{included.name}"\n')
    return paths


@pytest.mark.parametrize("names", [["self.toml"], ["a.toml", "b.toml"], ["a.toml", "b.toml", "c.toml"]])
def test_an_include_cycle_is_named_link_by_link(tmp_path, names):
    paths = write_cycle(tmp_path, names)
    with pytest.raises(ScenarioError) as raised:
        load_scenario(paths[0])
    chain = " -> ".join(str(p.resolve()) for p in paths + paths[:1])
    assert raised.value.key == "include" and raised.value.problem == f"include cycle: {chain}"


def test_a_chain_of_includes_reads_every_file_once(tmp_path, monkeypatch):
    reads = []
    read = core.scenario.read_toml
    monkeypatch.setattr(core.scenario, "read_toml", lambda path, error: reads.append(path) or read(path, error))
    base = PAPER
    for level in range(16):
        child = tmp_path / f"level{level}.toml"
        child.write_text(f'include = "{base}"\n[scenario]\nname = "level{level}"\n')
        base = child
    assert load_scenario(base).name == "level15"
    assert len(reads) == 17 and len(set(reads)) == 17


def test_too_many_levels_of_include(tmp_path):
    base = PAPER
    for level in range(MAX_INCLUDE_DEPTH + 1):
        child = tmp_path / f"level{level}.toml"
        child.write_text(f'include = "{base}"\n')
        base = child
    with pytest.raises(ScenarioError, match=f"more than {MAX_INCLUDE_DEPTH} levels of include"):
        load_scenario(base)
