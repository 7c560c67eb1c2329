"""A study's results as they complete: one small JSON file per run in OUT/results/, named by the run's
key (the hash of its resolved point and controller) and written whole (a temporary file renamed into
place), so a study killed at any moment leaves only complete results, and --resume runs only what
has none."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from sofntsm.study.job import Job

RESULTS = "results"


def results_folder(out_dir: Path) -> Path:
    return Path(out_dir) / RESULTS


def has_results(out_dir: Path) -> bool:
    folder = results_folder(out_dir)
    return folder.is_dir() and any(folder.glob("*.json"))


def store(out_dir: Path, job: Job, result: dict) -> Path:
    folder = results_folder(out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    record = {"key": job.key, "controller": job.controller, "scenario_file": job.scenario_file, "result": result}
    handle, staging = tempfile.mkstemp(prefix=f".{job.key}-", suffix=".json", dir=folder)
    with os.fdopen(handle, "w") as file:
        json.dump(record, file)  # NaN as JSON's NaN extension: Python reads it back
    target = folder / f"{job.key}.json"
    os.replace(staging, target)
    return target


def load(out_dir: Path) -> dict[str, dict]:
    """{key: result} of every complete result in the folder (temporary files of a killed study are
    not results: they start with a dot and are removed here)."""
    folder = results_folder(out_dir)
    if not folder.is_dir():
        return {}
    for leftover in folder.glob(".*.json"):
        leftover.unlink(missing_ok=True)
    results = {}
    for file in sorted(folder.glob("*.json")):
        record = json.loads(file.read_text())
        results[record["key"]] = record["result"]
    return results
