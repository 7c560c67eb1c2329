"""Where a command writes, checked before it computes: the output folder (which may replace only a
folder sofntsm wrote itself), the CAN log file and the Rerun trace file.

A run folder and a comparison folder carry a marker file (MARKER) from the moment they are
written; only a folder with it, an empty folder or a new path is replaced without --force. The
current working directory and the folders it is in are never replaced, --force or not."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

MARKER = ".sofntsm-run"  # its text says which command wrote the folder


class OutputError(ValueError):
    """An output path that cannot or must not be written: the path and why, on one line."""


def _existing_ancestor(path: Path) -> Path:
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _check_writable_place(path: Path, what: str) -> None:
    """The first existing folder above `path` is where it gets created: a folder we may write in."""
    ancestor = _existing_ancestor(path.parent)
    if not ancestor.is_dir():
        raise OutputError(f"{what} {path}: {ancestor} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputError(f"{what} {path}: cannot write in {ancestor}")


# what run and compare folders held before they were marked: such a folder holds nothing else
_RUN_FILES = {"metrics.json", "trace.csv", "trace.npz", "trace.rrd", "bus.json", "report"}
_COMPARE_FILES = {"table.txt", "compare.rrd", "report"}


def written_by_sofntsm(folder: Path) -> bool:
    """A folder with the marker, or an unmarked run or comparison folder of an earlier sofntsm."""
    folder = Path(folder)
    return (folder / MARKER).is_file() or _unmarked_run(folder) or _unmarked_comparison(folder)


def _unmarked_run(folder: Path) -> bool:
    if not {p.name for p in folder.iterdir()} <= _RUN_FILES:
        return False
    try:
        summary = json.loads((folder / "metrics.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(summary, dict) and {"scenario", "controller", "period_s", "metrics"} <= summary.keys()


def _unmarked_comparison(folder: Path) -> bool:
    runs = [entry for entry in folder.iterdir() if entry.name not in _COMPARE_FILES]
    return (folder / "table.txt").is_file() and bool(runs) and all(
        entry.is_dir() and not entry.is_symlink() and _unmarked_run(entry) for entry in runs)


def check_out_dir(out_dir: str | Path, force: bool = False) -> None:
    """Raise OutputError unless out_dir may be written (and, if it exists, replaced)."""
    path = Path(out_dir)
    what = "output folder"
    if path.is_symlink():
        raise OutputError(f"{what} {path}: is a symbolic link; give the folder itself")
    if path.exists():
        if not path.is_dir():
            raise OutputError(f"{what} {path}: is a file, not a folder")
        resolved, cwd = path.resolve(), Path.cwd().resolve()
        if resolved == cwd or resolved in cwd.parents:
            raise OutputError(f"{what} {path}: is the current folder or a folder it is in; never replaced")
        if not force and not written_by_sofntsm(path) and any(path.iterdir()):
            raise OutputError(f"{what} {path}: not written by sofntsm (no {MARKER} in it) and not empty; "
                              "refused (--force replaces it)")
    _check_writable_place(path.absolute(), what)


def _inside(path: Path, folder: Path) -> bool:
    path, folder = Path(path).resolve(), Path(folder).resolve()
    return path == folder or folder in path.parents


def check_apart(out_dir: str | Path, outputs: dict[str, Path], inputs: dict[str, Path]) -> None:
    """Files a command writes beside its output folder (by what they are, e.g. "CAN log") must not be
    in it: the folder is replaced as a whole when the run is written. Files it reads must not be in an
    existing output folder that --force would replace."""
    for what, path in outputs.items():
        if _inside(path, out_dir):
            raise OutputError(f"{what} {path}: inside the output folder {out_dir}, which is replaced as a whole; "
                              "write it elsewhere")
    if Path(out_dir).is_dir():
        for what, path in inputs.items():
            if _inside(path, out_dir):
                raise OutputError(f"output folder {out_dir}: holds the {what} {path}; never replaced")


def check_can_log(path: str | Path) -> None:
    """A CAN log (candump format) that can be written: a .log file name, not a folder, in a folder."""
    path = Path(path)
    what = "CAN log"
    if path.suffix != ".log":
        raise OutputError(f"{what} {path}: the candump format needs a .log file name")
    if path.is_dir():
        raise OutputError(f"{what} {path}: is a folder")
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputError(f"{what} {path}: not writable")
    _check_writable_place(path.absolute(), what)


def check_rerun_file(path: str | Path) -> None:
    """An .rrd file a trace can be written to (written beside it, then moved over it)."""
    path = Path(path)
    what = "Rerun trace"
    if path.suffix != ".rrd":
        raise OutputError(f"{what} {path}: give an .rrd file name, 'spawn', a viewer URL or 'none'")
    if path.is_dir():
        raise OutputError(f"{what} {path}: is a folder")
    _check_writable_place(path.absolute(), what)


@contextmanager
def staged_folder(out_dir: str | Path, written_by: str, force: bool = False) -> Iterator[Path]:
    """A temporary folder beside out_dir, marked as written by `written_by` (e.g. "sofntsm run"),
    to fill; moved into out_dir's place when the block ends without an exception (the folder there
    before is removed only then), removed otherwise. out_dir is checked again first."""
    out_dir = Path(out_dir)
    check_out_dir(out_dir, force)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}-", dir=out_dir.parent))
    try:
        staging.chmod(0o755)  # mkdtemp's private 0700 is for the staging only, not the folder
        (staging / MARKER).write_text(f"written by {written_by}\n")
        yield staging
        _replace(staging, out_dir)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def _replace(staging: Path, out_dir: Path) -> None:
    """Move staging to out_dir; an earlier out_dir is set aside first and deleted after the move."""
    if not out_dir.exists():
        os.replace(staging, out_dir)
        return
    old = out_dir.parent / f".{out_dir.name}-old-{uuid.uuid4().hex[:8]}"
    os.replace(out_dir, old)
    try:
        os.replace(staging, out_dir)
    except BaseException:
        os.replace(old, out_dir)
        raise
    shutil.rmtree(old)
