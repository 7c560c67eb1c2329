"""A run's length is checked before anything runs: at least one control period, and a trace that
fits in this machine's memory (exit 2, one line naming --duration or scenario.duration_s)."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

PAPER = (Path(__file__).parents[2] / "scenarios" / "paper.toml").resolve()
EXIT_BAD_INPUT = 2
MEMORY_GIB = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30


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
def test_a_trace_that_would_not_fit_in_memory_is_refused_with_its_numbers(tmp_path, duration, bus):
    result = sofntsm("run", str(PAPER), "--bus", bus, "--duration", duration, "--out", str(tmp_path / "out"),
                     "--rerun", "none")
    line = refused_line(result)
    periods = round(float(duration) / 1e-3)
    match = re.search(rf"{periods} periods of 0.001 s need about ([0-9.e+]+) GiB for the trace .*than this "
                      rf"machine's ([0-9.e+]+) GiB of memory", line)
    assert match, line
    assert float(match[1]) > float(match[2]) == pytest.approx(MEMORY_GIB, rel=1e-2)
    assert not (tmp_path / "out").exists()


def test_a_scenario_file_too_long_for_memory_names_its_key(tmp_path):
    too_long_s = 1e-3 * 2 * MEMORY_GIB * 2**30 / 1000  # twice the memory at a generous 1000 bytes a period
    scenario = tmp_path / "long.toml"
    scenario.write_text(f'include = "{PAPER}"\n[scenario]\nduration_s = {too_long_s}\n')
    line = refused_line(sofntsm("run", str(scenario), "--bus", "direct", "--out", str(tmp_path / "out")))
    assert f"{scenario}: scenario.duration_s: " in line and "of memory" in line
