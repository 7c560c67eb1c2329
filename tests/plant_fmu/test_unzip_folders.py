"""The FMU's unpacked files: a folder per PlantFmu, named with its owner's PID, removed on close;
a process killed before it could close leaves one behind, which the next PlantFmu removes."""

import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from plant_fmu.plant import UNZIP_PREFIX, PlantFmu

ROOT = Path(__file__).parents[2]


@pytest.fixture
def temporary_folder(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    return tmp_path


def test_a_sigkilled_process_leaves_its_folder_and_the_next_plant_removes_it(fmu3, temporary_folder):
    child = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\nfrom plant_fmu.plant import PlantFmu\n"
         f"plant = PlantFmu({str(fmu3)!r})\nprint('ready', flush=True)\ntime.sleep(60)\n"],
        cwd=ROOT, env={**os.environ, "TMPDIR": str(temporary_folder)}, stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "ready"
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait()
    left = list(temporary_folder.glob(f"{UNZIP_PREFIX}{child.pid}-*"))
    assert len(left) == 1 and any(left[0].iterdir())  # SIGKILL: no close, no atexit
    with PlantFmu(fmu3) as plant:
        own = Path(plant._unzipdir)
        assert not left[0].exists()
        assert own.name.startswith(f"{UNZIP_PREFIX}{os.getpid()}-") and own.parent == temporary_folder
    assert not own.exists()


def test_folders_of_live_processes_and_other_names_are_kept(fmu3, temporary_folder):
    mine = temporary_folder / f"{UNZIP_PREFIX}{os.getpid()}-other"  # another PlantFmu of this process
    parents = temporary_folder / f"{UNZIP_PREFIX}{os.getppid()}-x"
    unrelated = temporary_folder / f"{UNZIP_PREFIX}abc123"  # the naming before PIDs: not ours to judge
    for folder in (mine, parents, unrelated):
        folder.mkdir()
    with PlantFmu(fmu3):
        pass
    assert mine.exists() and parents.exists() and unrelated.exists()
