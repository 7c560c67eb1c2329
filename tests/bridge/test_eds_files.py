"""A drive file's EDS that is garbage, empty, truncated or short of an object is refused when the drive
file is read (exit 2, one line naming the drive file, its `eds` key and the EDS); a drive that refuses
an object at start-up is a DriveSetupError naming the joint, its node and the object."""

from __future__ import annotations

import os
import re

import pytest

from bridge.cia402 import profile as cia402
from bridge.drive_config import DEFAULT_DRIVE_CONFIG
from bridge.inprocess import InProcessBus
from bridge.protocols import DriveSetupError
from sofntsm.cli import EXIT_BAD_INPUT, EXIT_OK, main
from tests.bridge.conftest import SCENARIOS

EDS = cia402.EDS_PATH.read_bytes()


def _without(index: int) -> bytes:
    """The EDS without the object `index` (its section and its subindex sections)."""
    text = EDS.decode()
    sections = re.split(r"(?m)^(?=\[)", text)
    kept = [s for s in sections if not re.match(rf"\[{index:04X}(sub[0-9A-Fa-f]+)?\]", s, re.IGNORECASE)]
    assert len(kept) < len(sections)
    return "".join(kept).encode()


BAD_EDS = {
    "empty": (b"", "not a valid EDS"),
    "garbage bytes": (bytes(range(256)) * 8, "not a readable EDS"),
    "text without sections": (b"hello\nworld\n", "not a readable EDS"),
    "a number that is none": (EDS.replace(b"DataType=0x0003", b"DataType=zz", 1), "not a readable EDS"),
    "no target torque": (_without(cia402.TARGET_TORQUE), "has no object 0x6071"),
    "no statusword": (_without(cia402.STATUSWORD), "has no object 0x6041"),
}


def _drive_file(tmp_path, eds_path) -> os.PathLike:
    drives = tmp_path / "drives.toml"
    drives.write_text(DEFAULT_DRIVE_CONFIG.read_text().replace('eds = "../cia402/data/virtual_cia402_drive.eds"',
                                                               f'eds = "{eds_path}"'))
    assert str(eds_path) in drives.read_text()
    return drives


def _run(tmp_path, drives):
    return main(["run", str(SCENARIOS / "paper.toml"), "--bus", "virtual", "--drives", str(drives),
                 "--duration", "0.01", "--rerun", "none", "--out", str(tmp_path / "out")])


@pytest.mark.parametrize("name", BAD_EDS)
def test_a_bad_eds_is_one_line_naming_the_drive_file_and_the_eds(tmp_path, capsys, name):
    content, problem = BAD_EDS[name]
    eds = tmp_path / "drive.eds"
    eds.write_bytes(content)
    drives = _drive_file(tmp_path, eds)
    code = _run(tmp_path, drives)
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == EXIT_BAD_INPUT and len(lines) == 1, lines
    assert lines[0].startswith(f"sofntsm run: {drives}: eds: {eds}: {problem}"), lines[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("kind", ["folder", "fifo"])
def test_an_eds_path_that_is_no_file_is_refused(tmp_path, capsys, kind):
    eds = tmp_path / "drive.eds"
    eds.mkdir() if kind == "folder" else os.mkfifo(eds)  # a FIFO would block a reader for ever
    drives = _drive_file(tmp_path, eds)
    assert _run(tmp_path, drives) == EXIT_BAD_INPUT
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [f"sofntsm run: {drives}: eds: {eds}: is not a regular file (a folder, FIFO or device)"]


@pytest.mark.parametrize("fraction", [0.05, 0.25, 0.5, 0.75, 0.95, 0.999])
def test_a_truncated_eds_is_refused_or_complete(tmp_path, capsys, fraction):
    """Cut anywhere: refused in one line, or (the cut left every object the drives need) a run."""
    eds = tmp_path / "drive.eds"
    eds.write_bytes(EDS[:int(len(EDS) * fraction)])
    drives = _drive_file(tmp_path, eds)
    code = _run(tmp_path, drives)
    lines = capsys.readouterr().err.strip().splitlines()
    assert code in (EXIT_OK, EXIT_BAD_INPUT), lines
    if code == EXIT_BAD_INPUT:
        assert len(lines) == 1 and lines[0].startswith(f"sofntsm run: {drives}: eds: {eds}: "), lines
    if fraction <= 0.5:  # the profile objects (0x6000s) come last: a cut this early loses some
        assert code == EXIT_BAD_INPUT


def test_a_drive_that_refuses_an_object_at_start_up_is_named(paper, config):
    with InProcessBus(paper, config) as setup:
        del setup.drives.joints[1].node.object_dictionary[cia402.MAX_TORQUE]  # node 2 lost its 0x6072
        with pytest.raises(DriveSetupError) as caught:
            setup.master.start(0.0)
    message = str(caught.value)
    assert message.startswith("joint 'elbow' (node 2) refused writing 0x6072 (max torque, per mille) = "), message
    assert "0x06020000" in message  # the abort code: object does not exist


def test_an_eds_is_refused_again_when_read_again_and_read_anew_when_it_changes(tmp_path, capsys):
    """The EDS's parse is kept per version of the file: a bad one stays refused (its warnings kept with
    it), a good one written over it is read anew, and a bad one over that is refused again."""
    eds = tmp_path / "drive.eds"
    drives = _drive_file(tmp_path, eds)
    for content, code in ((b"", EXIT_BAD_INPUT), (b"", EXIT_BAD_INPUT), (EDS, EXIT_OK), (_without(cia402.STATUSWORD),
                                                                                          EXIT_BAD_INPUT)):
        eds.write_bytes(content)
        assert _run(tmp_path, drives) == code, capsys.readouterr().err
        capsys.readouterr()


def test_a_bus_run_parses_each_nodes_eds_once_and_its_nodes_get_their_own(paper, config, monkeypatch):
    import canopen

    from bridge.cia402.config import _parse_eds

    parses = []
    import_od = canopen.import_od
    monkeypatch.setattr(canopen, "import_od", lambda *args: parses.append(args) or import_od(*args))
    _parse_eds.cache_clear()
    with InProcessBus(paper, config) as setup:
        master_od = setup.master.nodes[1].object_dictionary
        drive_od = setup.drives.joints[1].node.object_dictionary
    assert len(parses) == len(config.joints), parses  # the master and the drives share a node's parse
    assert master_od is not drive_od and cia402.MAX_TORQUE in master_od
    del drive_od[cia402.MAX_TORQUE]
    assert cia402.MAX_TORQUE in master_od


def test_an_eds_rewritten_at_once_with_as_many_bytes_is_read_anew(tmp_path):
    """The parse is kept by the file's content: a rewrite within the clock's tick, of the same size
    (same inode, size and modification time), is not taken for the file read before."""
    from bridge.drive_config import DriveConfigError, load_drive_config

    eds = tmp_path / "drive.eds"
    drives = _drive_file(tmp_path, eds)
    eds.write_bytes(EDS)
    load_drive_config(drives)
    read = eds.stat()
    broken = EDS.replace(b"DataType=0x0003", b"DataType=zzzzzz", 1)
    assert len(broken) == len(EDS) and broken != EDS
    eds.write_bytes(broken)
    os.utime(eds, ns=(read.st_atime_ns, read.st_mtime_ns))  # as a rewrite within the same tick leaves it
    assert (eds.stat().st_ino, eds.stat().st_mtime_ns) == (read.st_ino, read.st_mtime_ns)
    with pytest.raises(DriveConfigError, match="not a readable EDS"):
        load_drive_config(drives)
