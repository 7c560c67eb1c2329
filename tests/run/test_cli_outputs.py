"""Nothing lost on bad input: `--out` replaces only a folder sofntsm wrote (or, with --force, another
one, never the current folder or one above it); a scenario name cannot lead outside runs/; outputs
and options that do not go together are refused before the run computes. As a user runs them."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
PAPER = ROOT / "scenarios" / "paper.toml"
QUICK = ("--duration", "0.05", "--bus", "direct", "--rerun", "none")
# far longer than the subprocess timeout below if it ran: a check made after the run cannot pass
LONG = ("--duration", "2000", "--bus", "direct", "--rerun", "none")


def sofntsm(*args: str, cwd: Path = ROOT, timeout: float = 120) -> subprocess.CompletedProcess:
    """The CLI of this checkout (PYTHONPATH: from another folder, `-m` would find the installed one)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, (str(ROOT), os.environ.get("PYTHONPATH"))))}
    return subprocess.run([sys.executable, "-m", "sofntsm.cli", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd, env=env)


def one_line(result: subprocess.CompletedProcess) -> str:
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    return lines[0]


def precious_folder(path: Path) -> Path:
    path.mkdir(parents=True)
    (path / "thesis.tex").write_text("years of work\n")
    return path


@pytest.mark.parametrize("force", [(), ("--force",)])
def test_out_the_current_folder_is_refused_even_with_force(tmp_path, force):
    work = precious_folder(tmp_path / "work")
    result = sofntsm("run", str(PAPER), *LONG, "--out", ".", *force, cwd=work, timeout=60)
    assert result.returncode == 2
    line = one_line(result)
    assert line.startswith("sofntsm run: output folder .: ") and "current folder" in line
    assert sorted(p.name for p in work.iterdir()) == ["thesis.tex"]


def test_out_a_folder_above_the_current_one_is_refused_even_with_force(tmp_path):
    precious_folder(tmp_path / "project")
    work = tmp_path / "project" / "sub"
    work.mkdir()
    result = sofntsm("run", str(PAPER), *QUICK, "--out", "..", "--force", cwd=work)
    assert result.returncode == 2 and "current folder or a folder it is in" in one_line(result)
    assert sorted(p.name for p in (tmp_path / "project").iterdir()) == ["sub", "thesis.tex"]


def test_out_a_folder_sofntsm_did_not_write_is_refused_and_replaced_with_force(tmp_path):
    precious = precious_folder(tmp_path / "precious")
    result = sofntsm("run", str(PAPER), *LONG, "--out", str(precious), timeout=60)
    assert result.returncode == 2
    line = one_line(result)
    assert str(precious) in line and "not written by sofntsm" in line and "--force" in line
    assert sorted(p.name for p in precious.iterdir()) == ["thesis.tex"]

    forced = sofntsm("run", str(PAPER), *QUICK, "--out", str(precious), "--force")
    assert forced.returncode == 0, forced.stderr
    assert sorted(p.name for p in precious.iterdir()) == [".sofntsm-run", "metrics.json", "trace.csv", "trace.npz"]


def test_a_run_replaces_its_own_earlier_run_folder(tmp_path):
    out = tmp_path / "run"
    assert sofntsm("run", str(PAPER), *QUICK, "--out", str(out)).returncode == 0
    again = sofntsm("run", str(PAPER), *QUICK, "--controller", "mobayen", "--out", str(out))
    assert again.returncode == 0, again.stderr
    assert json.loads((out / "metrics.json").read_text())["controller"] == "mobayen"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no staging or set-aside folder left


def test_compare_refuses_a_foreign_folder_replaces_its_own_and_a_forced_one(tmp_path):
    precious = precious_folder(tmp_path / "precious")
    refused = sofntsm("compare", str(PAPER), *LONG, "--out", str(precious), timeout=60)
    assert refused.returncode == 2 and "not written by sofntsm" in one_line(refused)
    assert sorted(p.name for p in precious.iterdir()) == ["thesis.tex"]

    out = tmp_path / "cmp"
    assert sofntsm("compare", str(PAPER), *QUICK, "--out", str(out)).returncode == 0
    again = sofntsm("compare", str(PAPER), *QUICK, "--controllers", "mobayen", "--out", str(out))
    assert again.returncode == 0, again.stderr
    assert sorted(p.name for p in out.iterdir()) == [".sofntsm-run", "mobayen", "table.txt"]

    forced = sofntsm("compare", str(PAPER), *QUICK, "--controllers", "sofntsm", "--out", str(precious), "--force")
    assert forced.returncode == 0, forced.stderr
    assert sorted(p.name for p in precious.iterdir()) == [".sofntsm-run", "sofntsm", "table.txt"]


def test_a_run_folder_inside_a_foreign_folder_is_not_replaced_by_its_contents(tmp_path):
    """A run folder's marker says only that folder is sofntsm's: its parent is still refused."""
    parent = precious_folder(tmp_path / "mine")
    assert sofntsm("run", str(PAPER), *QUICK, "--out", str(parent / "run")).returncode == 0
    assert sofntsm("run", str(PAPER), *QUICK, "--out", str(parent)).returncode == 2
    assert (parent / "thesis.tex").exists() and (parent / "run" / "metrics.json").exists()


def test_out_an_existing_file_is_refused_before_the_run(tmp_path):
    target = tmp_path / "notes.txt"
    target.write_text("keep\n")
    result = sofntsm("run", str(PAPER), *LONG, "--out", str(target), timeout=60)
    assert result.returncode == 2 and one_line(result).endswith(f"output folder {target}: is a file, not a folder")
    assert target.read_text() == "keep\n"


@pytest.mark.parametrize("where, problem", [
    ("folder", "is a folder"),
    ("in_file", "is a file, not a folder"),
    ("no_log_suffix", "needs a .log file name"),
])
def test_an_unwritable_can_log_is_refused_before_the_run(tmp_path, where, problem):
    (tmp_path / "folder.log").mkdir()
    (tmp_path / "plain.txt").write_text("")
    can_log = {"folder": tmp_path / "folder.log", "in_file": tmp_path / "plain.txt" / "can.log",
               "no_log_suffix": tmp_path / "can.txt"}[where]
    result = sofntsm("run", str(PAPER), "--duration", "2000", "--rerun", "none", "--out", str(tmp_path / "run"),
                     "--can-log", str(can_log), timeout=60)
    assert result.returncode == 2
    line = one_line(result)
    assert f"CAN log {can_log}: " in line and problem in line
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("option, value", [("--can-log", "can.log"), ("--drives", "drives.toml"),
                                           ("--mode", "realtime")])
def test_bus_options_with_a_direct_run_are_refused(tmp_path, option, value):
    if option != "--mode":
        value = str(tmp_path / value)
    result = sofntsm("run", str(PAPER), *QUICK, option, value, "--out", str(tmp_path / "run"))
    assert result.returncode == 2
    named = "--mode realtime" if option == "--mode" else option
    assert one_line(result) == f"sofntsm run: {named}: only for a bus run, not with --bus direct"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["/abs/victim", "../../..", "", ".", "..", "a/b", "a\\\\b", "tab\\there"])
def test_a_scenario_name_that_leads_outside_runs_is_refused(tmp_path, name):
    victim = precious_folder(tmp_path / "victim")
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    scenario = tmp_path / "bad.toml"
    name = name.replace("/abs/victim", str(victim))
    scenario.write_text(f'include = "{PAPER}"\n[scenario]\nname = "{name}"\n')
    result = sofntsm("run", str(scenario), *QUICK, cwd=work)
    assert result.returncode == 2
    line = one_line(result)
    assert line.startswith(f"sofntsm run: {scenario}: scenario.name: ") and "plain folder name" in line
    assert sorted(p.name for p in victim.iterdir()) == ["thesis.tex"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "bad.toml", "victim"]
    assert list(work.iterdir()) == []


def test_a_plain_scenario_name_is_the_run_folder_under_runs(tmp_path):
    scenario = tmp_path / "named.toml"
    scenario.write_text(f'include = "{PAPER}"\n[scenario]\nname = "my run"\n')
    result = sofntsm("run", str(scenario), *QUICK, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "runs" / "my run" / "sofntsm" / "metrics.json").exists()


@pytest.mark.parametrize("where, problem", [
    ("folder", "is a folder"),
    ("in_file", "is a file, not a folder"),
    ("not_rrd", "give an .rrd file name"),
])
def test_an_unwritable_rerun_file_is_refused_before_the_run(tmp_path, where, problem):
    (tmp_path / "folder.rrd").mkdir()
    (tmp_path / "notes.txt").write_text("keep\n")
    target = {"folder": tmp_path / "folder.rrd", "in_file": tmp_path / "notes.txt" / "trace.rrd",
              "not_rrd": tmp_path / "notes.txt"}[where]
    result = sofntsm("run", str(PAPER), "--duration", "2000", "--bus", "direct", "--out", str(tmp_path / "run"),
                     "--rerun", str(target), timeout=60)
    assert result.returncode == 2
    line = one_line(result)
    assert f"Rerun trace {target}: " in line and problem in line
    assert (tmp_path / "notes.txt").read_text() == "keep\n" and not (tmp_path / "run").exists()


def test_an_unmarked_folder_of_an_earlier_sofntsm_is_replaced_one_with_more_in_it_is_not(tmp_path):
    """Run and comparison folders from before the marker hold only what a run writes."""
    out = tmp_path / "cmp"
    assert sofntsm("compare", str(PAPER), *QUICK, "--controllers", "sofntsm", "--out", str(out)).returncode == 0
    for marker in (out / ".sofntsm-run", out / "sofntsm" / ".sofntsm-run"):
        marker.unlink()
    again = sofntsm("compare", str(PAPER), *QUICK, "--controllers", "mobayen", "--out", str(out))
    assert again.returncode == 0, again.stderr
    assert (out / "mobayen").is_dir() and not (out / "sofntsm").exists()

    run = out / "mobayen"
    (run / ".sofntsm-run").unlink()
    (run / "notes.txt").write_text("mine\n")
    refused = sofntsm("run", str(PAPER), *QUICK, "--out", str(run))
    assert refused.returncode == 2 and "not written by sofntsm" in one_line(refused)
    assert (run / "notes.txt").read_text() == "mine\n"


@pytest.mark.parametrize("files", [{"table.txt": "my table\n"}, {"metrics.json": "{}\n", "trace.csv": "t\n"}])
def test_a_folder_that_only_looks_like_an_earlier_run_is_refused(tmp_path, files):
    folder = tmp_path / "mine"
    folder.mkdir()
    for name, text in files.items():
        (folder / name).write_text(text)
    result = sofntsm("run", str(PAPER), *QUICK, "--out", str(folder))
    assert result.returncode == 2 and "not written by sofntsm" in one_line(result)
    assert {p.name: p.read_text() for p in folder.iterdir()} == files


@pytest.mark.parametrize("option, name, what", [("--can-log", "can.log", "CAN log"),
                                                ("--rerun", "trace.rrd", "Rerun trace")])
def test_a_file_written_inside_the_output_folder_is_refused(tmp_path, option, name, what):
    """The output folder is replaced as a whole when the run is written: a CAN log or trace written
    into it during the run would be gone."""
    out = tmp_path / "run"
    bus = ("--bus", "virtual") if option == "--can-log" else ("--bus", "direct")
    result = sofntsm("run", str(PAPER), "--duration", "2000", *bus, "--out", str(out), option, str(out / name),
                     timeout=60)
    assert result.returncode == 2
    assert one_line(result) == (f"sofntsm run: {what} {out / name}: inside the output folder {out}, which is "
                                "replaced as a whole; write it elsewhere")


def test_force_never_replaces_a_folder_holding_the_scenario_file(tmp_path):
    folder = tmp_path / "scenarios"
    folder.mkdir()
    scenario = folder / "mine.toml"
    scenario.write_text(f'include = "{PAPER}"\n')
    result = sofntsm("run", str(scenario), *QUICK, "--out", str(folder), "--force")
    assert result.returncode == 2 and one_line(result).endswith(f"holds the scenario file {scenario}; never replaced")
    assert scenario.exists()
