"""The study's table (Parquet, pyarrow): one row per point and controller, in point order then the
study's controller order, whatever order the runs completed in. Columns: point, key, scenario_file,
one per axis (its dotted key), controller, seed, METRIC_jointJ per kept metric and joint, safe_stop,
error, wall_time_s. Written whole: a temporary file renamed into place."""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from sofntsm.study.points import ResolvedPoint
from sofntsm.study.study_file import Study

TABLE = "results.parquet"


def metric_columns(study: Study, n_joints: int) -> list[str]:
    return [f"{name}_joint{j}" for name in study.metrics for j in range(1, n_joints + 1)]


def build_table(study: Study, points: list[ResolvedPoint], controllers: tuple[str, ...], results: dict[str, dict],
                n_joints: int, out_dir: Path) -> pa.Table:
    """The rows of every point and controller that has a result (all of them once a study is complete)."""
    metrics = metric_columns(study, n_joints)
    columns: dict[str, list] = {name: [] for name in ("point", "key", "scenario_file")}
    columns.update({axis.key: [] for axis in study.axes})
    columns.update({"controller": [], "seed": []})
    columns.update({name: [] for name in metrics})
    columns.update({"safe_stop": [], "error": [], "wall_time_s": []})
    for resolved in points:
        values = dict(resolved.point.values)
        for controller in controllers:
            key = resolved.key(controller)
            if key not in results:
                continue
            result = results[key]
            columns["point"].append(resolved.point.index)
            columns["key"].append(key)
            columns["scenario_file"].append(os.path.relpath(resolved.scenario_file, out_dir))
            for axis in study.axes:
                columns[axis.key].append(values[axis.key])
            columns["controller"].append(controller)
            columns["seed"].append(resolved.point.seed)
            for name in metrics:
                value = result["metrics"].get(name)
                columns[name].append(math.nan if value is None else float(value))
            columns["safe_stop"].append(result["safe_stop"])
            columns["error"].append(result["error"])
            columns["wall_time_s"].append(result["wall_time_s"])
    types = {"point": pa.int64(), "key": pa.string(), "scenario_file": pa.string(), "controller": pa.string(),
             "seed": pa.int64(), "safe_stop": pa.string(), "error": pa.string(), "wall_time_s": pa.float64()}
    types.update({name: pa.float64() for name in metrics})
    return pa.table({name: pa.array(values, type=types.get(name)) for name, values in columns.items()})


def write_table(table: pa.Table, out_dir: Path, name: str = TABLE) -> Path:
    target = Path(out_dir) / name
    handle, staging = tempfile.mkstemp(prefix=".results-", suffix=".parquet", dir=out_dir)
    os.close(handle)
    try:
        pq.write_table(table, staging)
        os.replace(staging, target)
    except BaseException:
        Path(staging).unlink(missing_ok=True)
        raise
    return target


def failed(table: pa.Table) -> list[bool]:
    """Per row: the run ended in a safe stop or with an error."""
    return [stop is not None or error is not None
            for stop, error in zip(table.column("safe_stop").to_pylist(), table.column("error").to_pylist())]
