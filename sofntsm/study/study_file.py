"""Study files (TOML): the base scenario, the controllers, the axes, the repetitions over noise seeds
and the metrics to keep, read and checked before anything runs. Every problem is one StudyError
naming the file, the key and the problem.

    [study]
    name = "gains"                         # default: the file's stem
    scenario = "../paper.toml"             # the base scenario, relative to this file
    controllers = ["sofntsm"]              # default: the base scenario's controller
    metrics = ["iae", "itae", "isv"]       # per joint, of core.metrics.JointMetrics

    [fixed]                                # values every point gets, by dotted scenario key
    "scenario.duration_s" = 1.0

    [sampling]                             # for the random axes (uniform, normal, log_uniform)
    method = "random"                      # or "latin_hypercube" (scipy.stats.qmc)
    samples = 16
    seed = 1

    [[axes]]
    key = "plant.load_change.m2"           # any scenario key; arrays by index: "plant.q0[1]"
    values = [1.5, 2.0, 3.0]               # a grid; or linspace = { start, stop, num }
                                           # or uniform = { low, high }, normal = { mean, std },
                                           # log_uniform = { low, high }
    per_joint = false                      # true: the value is written once per joint (gains)

    [repetitions]                          # each point once per seed
    seeds = [1, 2, 3]                      # or count = 3 (seeds 0, 1, 2)
    key = "measurement.noise.seed"         # the default
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controller.registry import CONTROLLERS
from core.metrics import JointMetrics
from core.spec import InputFileError, SpecError, SpecReader, read_toml

GRID_KINDS = ("values", "linspace")
RANDOM_KINDS = ("uniform", "normal", "log_uniform")
RANDOM_PARAMETERS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "log_uniform": ("low", "high")}
SAMPLING_METHODS = ("random", "latin_hypercube")
METRICS = tuple(name for name in JointMetrics.__dataclass_fields__ if name != "rms_error_rad")
DEFAULT_METRICS = ("iae", "itae", "isv")
DEFAULT_SEED_KEY = "measurement.noise.seed"
_SEGMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


class StudyError(InputFileError):
    """A study file that cannot be run: file, key and problem, on one line."""


@dataclass(frozen=True)
class Axis:
    key: str  # dotted scenario key, e.g. "plant.q0[1]"
    path: tuple[str | int, ...]  # the key parsed: table names and array indices
    kind: str  # one of GRID_KINDS + RANDOM_KINDS
    values: tuple = ()  # a grid axis's values
    parameters: tuple[float, ...] = ()  # a random axis's (low, high) or (mean, std)
    per_joint: bool = False

    @property
    def is_grid(self) -> bool:
        return self.kind in GRID_KINDS


@dataclass(frozen=True)
class Study:
    path: Path
    name: str
    scenario_path: Path  # the base scenario
    controllers: tuple[str, ...]  # () : the base scenario's controller
    metrics: tuple[str, ...]
    fixed: tuple[tuple[str, tuple[str | int, ...], Any], ...]  # (key, path, value)
    axes: tuple[Axis, ...]
    sampling_method: str = "random"
    samples: int = 0  # draws of the random axes (0: not given)
    sampling_seed: int = 0
    seed_key: tuple[str, tuple[str | int, ...]] | None = None  # (key, path) the repetition seed goes to
    seeds: tuple[int, ...] = field(default=(None,))  # (None,): no repetitions


def parse_key(key: str) -> tuple[str | int, ...]:
    """'plant.disturbance[0].offset' -> ('plant', 'disturbance', 0, 'offset'); ValueError if malformed."""
    path: list[str | int] = []
    for segment in key.split("."):
        match = _SEGMENT.match(segment)
        if not match:
            raise ValueError(f"{key!r} is not a dotted scenario key (names, arrays as name[i])")
        path.append(match.group(1))
        path.extend(int(index) for index in re.findall(r"\[(\d+)\]", match.group(2)))
    return tuple(path)


def load_study(path: str | Path) -> Study:
    path = Path(path)
    data = read_toml(path, StudyError)
    try:
        return _build(path, data)
    except SpecError as error:
        raise StudyError(path, error.key, error.message) from None


def _build(path: Path, data: dict) -> Study:
    root = SpecReader(data, "")
    root.allow_keys("study", "fixed", "sampling", "axes", "repetitions")
    head = root.table("study")
    head.allow_keys("name", "scenario", "controllers", "metrics")
    scenario = head.string("scenario")
    if not scenario.strip():
        raise SpecError("study.scenario", "expected the path of a scenario file (a non-empty string)")
    controllers = tuple(_strings(data["study"], "study.controllers", (), CONTROLLERS))
    metrics = tuple(_strings(data["study"], "study.metrics", DEFAULT_METRICS, METRICS))
    if not metrics:
        raise SpecError("study.metrics", "must not be empty")

    fixed = []
    if root.has("fixed"):
        root.table("fixed")  # a table, checked
        for key, value in data["fixed"].items():
            _not_a_table(f"fixed.{key}", value)
            fixed.append((key, _key_path(f"fixed.{key}", key), value))

    axes = tuple(_axis(entry, raw) for entry, raw in zip(root.tables("axes"), data["axes"])) if root.has("axes") else ()
    seen = {key for key, _, _ in fixed}
    for i, axis in enumerate(axes):
        if axis.key in seen:
            raise SpecError(f"axes[{i}].key", f"{axis.key!r} is set twice (by [fixed] or another axis)")
        seen.add(axis.key)

    sampling = root.table("sampling") if root.has("sampling") else SpecReader({}, "sampling")
    sampling.allow_keys("method", "samples", "seed")
    method = sampling.string("method", "random", choices=SAMPLING_METHODS)
    samples = sampling.integer("samples", 0)  # a sweep with random axes needs it (sampling.study_points)
    if sampling.has("samples") and samples < 1:
        raise SpecError("sampling.samples", f"must be >= 1, got {samples}")

    seed_key, seeds = None, (None,)
    if root.has("repetitions"):
        repetitions = root.table("repetitions")
        repetitions.allow_keys("seeds", "count", "key")
        if repetitions.has("seeds") == repetitions.has("count"):
            raise SpecError("repetitions", "give exactly one of seeds (a list) or count")
        if repetitions.has("seeds"):
            seeds = tuple(repetitions.integers("seeds", nonnegative=True))
        else:
            seeds = tuple(range(repetitions.integer("count", nonnegative=True)))
        if not seeds:
            raise SpecError("repetitions", "no seeds: give at least one")
        if len(set(seeds)) != len(seeds):
            raise SpecError("repetitions.seeds", "a seed is repeated")
        key = repetitions.string("key", DEFAULT_SEED_KEY)
        if key in seen:
            raise SpecError("repetitions.key", f"{key!r} is set by [fixed] or an axis too")
        seed_key = (key, _key_path("repetitions.key", key))

    return Study(path=path, name=head.string("name", path.stem), scenario_path=path.parent / scenario,
                 controllers=controllers, metrics=metrics, fixed=tuple(fixed), axes=axes,
                 sampling_method=method, samples=samples, sampling_seed=sampling.integer("seed", 0, nonnegative=True),
                 seed_key=seed_key, seeds=seeds)


def _strings(table: dict, key: str, default, choices) -> list[str]:
    """The array of names at key ("study.NAME") of the table, each one of choices."""
    name = key.rpartition(".")[2]
    if name not in table:
        return list(default)
    value = table[name]
    if not isinstance(value, list):
        raise SpecError(key, "expected an array of strings")
    items = SpecReader({f"[{i}]": item for i, item in enumerate(value)}, key)
    strings = [items.string(f"[{i}]", choices=tuple(choices)) for i in range(len(value))]
    if len(set(strings)) != len(strings):
        raise SpecError(key, "a name is repeated")
    return strings


def _not_a_table(where: str, value: Any) -> None:
    """A point's file would merge a table over the base's where the study means to replace it."""
    if isinstance(value, dict):
        raise SpecError(where, "a table: set its keys one by one (e.g. \"plant.load_change.m2\")")


def _key_path(where: str, key: str) -> tuple[str | int, ...]:
    try:
        return parse_key(key)
    except ValueError as error:
        raise SpecError(where, str(error)) from None


def _axis(entry: SpecReader, raw: dict) -> Axis:
    entry.allow_keys("key", "per_joint", *GRID_KINDS, *RANDOM_KINDS)
    key = entry.string("key")
    path = _key_path(f"{entry.key}.key", key)
    kinds = [kind for kind in (*GRID_KINDS, *RANDOM_KINDS) if entry.has(kind)]
    if len(kinds) != 1:
        raise SpecError(entry.key, f"give exactly one of: {', '.join(GRID_KINDS + RANDOM_KINDS)}")
    kind = kinds[0]
    per_joint = entry.boolean("per_joint", False)
    if kind == "values":
        values = raw["values"]  # any TOML values: the scenario checks each
        if not isinstance(values, list) or not values:
            raise SpecError(f"{entry.key}.values", "expected a non-empty array of values")
        for i, value in enumerate(values):
            _not_a_table(f"{entry.key}.values[{i}]", value)
        return Axis(key, path, kind, values=tuple(values), per_joint=per_joint)
    table = entry.table(kind)
    if kind == "linspace":
        table.allow_keys("start", "stop", "num")
        num = table.integer("num")
        if num < 1:
            raise SpecError(f"{table.key}.num", f"must be >= 1, got {num}")
        start, stop = table.number("start"), table.number("stop")
        values = tuple(float(value) for value in np.linspace(start, stop, num))
        return Axis(key, path, kind, values=values, per_joint=per_joint)
    names = RANDOM_PARAMETERS[kind]
    table.allow_keys(*names)
    first, second = (table.number(name) for name in names)
    if kind == "normal" and not second > 0:
        raise SpecError(f"{table.key}.std", f"must be > 0, got {second}")
    if kind in ("uniform", "log_uniform") and not second > first:
        raise SpecError(f"{table.key}.high", f"must be > low ({first}), got {second}")
    if kind == "log_uniform" and not first > 0:
        raise SpecError(f"{table.key}.low", f"must be > 0 for a log-uniform axis, got {first}")
    return Axis(key, path, kind, parameters=(first, second), per_joint=per_joint)
