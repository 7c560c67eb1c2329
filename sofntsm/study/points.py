"""Every point of a study as a scenario file of its own: `include` of the base scenario plus the
tables the point changes, written with tomli-w and loaded with core.scenario.load_scenario, so a bad
axis value is the one-line error a scenario file gets, and each point can be rerun alone with
`sofntsm run POINT.toml`.

A key inside an array (`plant.q0[1]`) replaces the whole array in the point's file (an include
replaces arrays whole), the other elements copied from the base. The point is identified by the
SHA-256 of its resolved tables (the base's include chain merged, the point's values set): the same
values over the same base give the same hash, whatever the study or the run."""

from __future__ import annotations

import copy
import hashlib
import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tomli_w

from core.plant_setup import configure_plant
from core.scenario import Scenario, load_scenario, scenario_tables
from sofntsm.study.sampling import Point
from sofntsm.study.study_file import Study, StudyError

HASH_CHARS = 16  # of the SHA-256 hex digest: file names and table keys


@dataclass(frozen=True)
class ResolvedPoint:
    point: Point
    scenario_file: Path  # the point's own scenario file
    scenario: Scenario
    digest: str  # of the resolved tables

    def key(self, controller: str) -> str:
        """The result key of this point run with one controller."""
        return hashlib.sha256(f"{self.digest}/{controller}".encode()).hexdigest()[:HASH_CHARS]


def set_value(tables: dict, path: tuple[str | int, ...], value: Any, study_path: Path, where: str) -> None:
    """Set tables[path] = value, making missing tables on the way; an index must exist in the base."""
    node: Any = tables
    for depth, step in enumerate(path[:-1]):
        following = path[depth + 1]
        if isinstance(step, int):
            node = node[step]
        elif step not in node and isinstance(following, str):
            node = node.setdefault(step, {})
        else:
            node = node.get(step)
        _check_container(node, path[depth + 1], path[: depth + 1], study_path, where)
    node[path[-1]] = value


def _check_container(node: Any, step: str | int, prefix: tuple, study_path: Path, where: str) -> None:
    name = _key_text(prefix)
    if isinstance(step, int):
        if not isinstance(node, list):
            raise StudyError(study_path, where, f"{name} is not an array in the base scenario")
        if step >= len(node):
            raise StudyError(study_path, where, f"{name} has {len(node)} elements in the base scenario, no [{step}]")
    elif not isinstance(node, dict):
        raise StudyError(study_path, where, f"{name} is not a table in the base scenario")


def _key_text(path: tuple[str | int, ...]) -> str:
    text = ""
    for step in path:
        text += f"[{step}]" if isinstance(step, int) else (f".{step}" if text else step)
    return text


def _override_root(path: tuple[str | int, ...]) -> tuple[str, ...]:
    """The part of a key a point's file sets whole: up to the first array, which it replaces."""
    root = []
    for step in path:
        if isinstance(step, int):
            break
        root.append(step)
    return tuple(root)


def _get(tables: dict, path: tuple) -> Any:
    for step in path:
        tables = tables[step]
    return tables


def point_tables(study: Study, point: Point, base: dict, n_joints: int) -> tuple[dict, dict]:
    """(resolved tables, the tables the point's file sets over its include) of one point."""
    resolved = copy.deepcopy(base)
    settings = [(key, path, value, f"fixed.{key}") for key, path, value in study.fixed]
    by_key = dict(point.values)
    settings += [(axis.key, axis.path, [by_key[axis.key]] * n_joints if axis.per_joint else by_key[axis.key],
                  f"axes[{i}].key") for i, axis in enumerate(study.axes)]
    if point.seed is not None:
        key, path = study.seed_key
        settings.append((key, path, point.seed, "repetitions.key"))
    override: dict = {}
    for key, path, value, where in settings:
        set_value(resolved, path, value, study.path, where)
        copy_override(resolved, override, path)
    return resolved, override


def copy_override(resolved: dict, override: dict, path: tuple[str | int, ...]) -> None:
    """Put into override (the tables a point's file sets over its include) what setting `path` in
    the resolved tables changed: the key's table entry, or its whole array."""
    root = _override_root(path)
    target = override
    for step in root[:-1]:
        target = target.setdefault(step, {})
    target[root[-1]] = copy.deepcopy(_get(resolved, root))


def digest(tables: dict) -> str:
    text = json.dumps(tables, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:HASH_CHARS]


def write_point_file(folder: Path, base_path: Path, name: str, override: dict) -> Path:
    """folder/NAME.toml: include of the base (relative to folder) and the point's tables, written
    whole (a temporary file renamed into place)."""
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{name}.toml"
    include = os.path.relpath(os.path.realpath(base_path), os.path.realpath(folder))
    text = tomli_w.dumps({"include": include, **override})
    if target.exists() and target.read_text() == text:
        return target
    handle, staging = tempfile.mkstemp(prefix=f".{name}-", suffix=".toml", dir=folder)
    with os.fdopen(handle, "w") as file:
        file.write(text)
    os.replace(staging, target)
    return target


def resolve_points(study: Study, points: list[Point], base: Scenario, folder: Path) -> list[ResolvedPoint]:
    """Every point's scenario file written into folder and loaded before anything runs, checked as
    `sofntsm run` checks a scenario file: read, then set on a plant FMU (which checks the [plant]
    names and values)."""
    base_tables = scenario_tables(base.path)
    resolved = []
    with base.plant.open() as plant:
        for point in points:
            tables, override = point_tables(study, point, base_tables, base.model.n_joints)
            point_digest = digest(tables)
            file = write_point_file(folder, base.path, point_digest, override)
            scenario = load_scenario(file)
            configure_plant(plant, scenario)
            resolved.append(ResolvedPoint(point, file, scenario, point_digest))
    return resolved
