"""A run's length is checked before anything runs: at least one control period, traces and files that
fit on the disk (each trace spills past its memory budget), a comparison's traces (their budgets) that
fit in this machine's memory (exit 2, one line naming --duration or scenario.duration_s)."""

import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

PAPER = (Path(__file__).parents[2] / "scenarios" / "paper.toml").resolve()
EXIT_BAD_INPUT = 2
MEMORY_GIB = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30


def free_gib(path) -> float:
    return shutil.disk_usage(path).free / 2**30


def sofntsm(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sofntsm.cli", *args], capture_output=True, text=True, timeout=60)


def refused_line(result: subprocess.CompletedProcess) -> str:
    assert result.returncode == EXIT_BAD_INPUT, result.stderr
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    return lines[0]


@pytest.mark.parametrize("duration", ["1e-9", "0.0004", "0", "-1", "nan", "inf"])
@pytest.mark.parametrize("command", ["run", "compare"])
def test_a_run_shorter_than_one_period_is_refused(tmp_path, command, duration):
    result = sofntsm(command, str(PAPER), "--bus", "direct", "--duration", duration, "--out", str(tmp_path / "out"),
                     "--rerun", "none")
    line = refused_line(result)
    assert line.startswith(f"sofntsm {command}: --duration")
    if 0 < float(duration) < 1:
        assert "shorter than one control period (0.001 s)" in line
    else:
        assert "must be a finite time > 0 s" in line
    assert not (tmp_path / "out").exists()


def test_a_scenario_shorter_than_one_period_names_its_key(tmp_path):
    scenario = tmp_path / "short.toml"
    scenario.write_text(f'include = "{PAPER}"\n[scenario]\nduration_s = 1e-9\n')
    line = refused_line(sofntsm("run", str(scenario), "--bus", "direct", "--out", str(tmp_path / "out")))
    assert f"{scenario}: scenario.duration_s: " in line and "shorter than one" in line


@pytest.mark.parametrize("duration", ["1e9", "1e6"])
@pytest.mark.parametrize("bus", ["direct", "virtual"])
def test_a_run_whose_files_would_not_fit_on_the_disk_is_refused_with_its_numbers(tmp_path, duration, bus):
    result = sofntsm("run", str(PAPER), "--bus", bus, "--duration", duration, "--out", str(tmp_path / "out"),
                     "--rerun", "none")
    line = refused_line(result)
    periods = round(float(duration) / 1e-3)
    match = re.search(rf"{periods} periods of 0.001 s need about ([0-9.e+]+) GiB of disk for .*the run's files "
                      rf".*, more than the ([0-9.e+]+) GiB free there", line)
    assert match, line
    assert float(match[1]) > float(match[2]) == pytest.approx(free_gib(tmp_path), rel=1e-2)
    assert not (tmp_path / "out").exists()


def test_an_hour_at_1_khz_is_not_refused_for_memory(tmp_path, monkeypatch):
    """The trace spills to disk past its budget: an hour's run is checked against the disk only
    (the same check refused it on a machine with less than ~22 GiB of memory)."""
    import argparse

    from core.scenario import load_scenario
    from sofntsm import cli_common

    monkeypatch.setattr(cli_common, "physical_memory_bytes", lambda: 2**30)  # a 1 GiB machine
    scenario = load_scenario(PAPER).with_duration(3600.0)
    args = argparse.Namespace(duration=3600.0, rerun="none")
    if free_gib(tmp_path) < 10:
        pytest.skip(f"{free_gib(tmp_path):.3g} GiB free in {tmp_path}: an hour's files need about 4 GiB with margin")
    cli_common.check_run_length(scenario, args, out_dir=tmp_path / "out")  # no refusal
    with pytest.raises(cli_common.CommandError, match="GiB of memory"):
        cli_common.check_run_length(scenario, args, traces=4, out_dir=tmp_path / "out")  # a comparison's traces


def test_a_comparisons_memory_is_its_traces_budgets_and_their_spill_files_are_checked_on_the_disk(
        tmp_path, monkeypatch):
    """A comparison's traces spill as a run's does and go to its recording without their rows
    (sofntsm.trace_writer): an hour's comparison of four controllers takes each trace's memory budget,
    not the hour (before, ~86 GiB were asked for), and needs the disk of four spill files."""
    import argparse

    from core.scenario import load_scenario
    from sofntsm import cli_common

    monkeypatch.setattr(cli_common, "physical_memory_bytes", lambda: 8 * 2**30)  # an 8 GiB machine
    scenario = load_scenario(PAPER).with_duration(3600.0)
    args = argparse.Namespace(duration=3600.0, rerun="none")
    spill_gib = scenario.n_steps * 41 * cli_common.SPILL_BYTES / 2**30  # one trace's: 1.1 GiB
    free = {"tmp": 100 * 2**30}
    monkeypatch.setattr(cli_common, "_file_system",
                        lambda path: (0, free["tmp"]) if Path(path) == Path(tempfile.gettempdir()) else (1, 2**50))
    cli_common.check_run_length(scenario, args, traces=4, out_dir=tmp_path / "out")  # no refusal
    free["tmp"] = int(2 * spill_gib * 2**30)  # room for two spill files of the four
    with pytest.raises(cli_common.CommandError, match=r"of disk for the 4 traces' spill files \(4\.4 GiB\)"):
        cli_common.check_run_length(scenario, args, traces=4, out_dir=tmp_path / "out")
    cli_common.check_run_length(scenario, args, traces=1, out_dir=tmp_path / "out")  # one run's fits


def test_a_scenario_file_too_long_for_the_disk_names_its_key(tmp_path):
    too_long_s = 1e-3 * 2 * free_gib(tmp_path) * 2**30 / 1000  # twice the free disk at 1000 bytes a period
    scenario = tmp_path / "long.toml"
    scenario.write_text(f'include = "{PAPER}"\n[scenario]\nduration_s = {too_long_s}\n')
    line = refused_line(sofntsm("run", str(scenario), "--bus", "direct", "--out", str(tmp_path / "out")))
    assert f"{scenario}: scenario.duration_s: " in line and "of disk" in line
