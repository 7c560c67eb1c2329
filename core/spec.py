"""Typed reading of parsed TOML tables, where every error names the key path it is about."""

from __future__ import annotations

import dataclasses
import math
import os
import re
import stat
import tomllib
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import msgspec


class InputFileError(ValueError):
    """An input file that cannot be used (a scenario, a drive configuration): file, key and problem,
    on one line."""

    def __init__(self, path: Path | str, key: str, problem: str):
        self.path, self.key, self.problem = Path(path), key, problem
        super().__init__(f"{path}: {key}: {problem}" if key else f"{path}: {problem}")


MAX_INPUT_FILE_BYTES = 16 * 2**20  # a scenario or drive file is text of a few kB; anything near this is no such file


def read_toml(path: Path, error: type[InputFileError]) -> dict:
    """A TOML file's tables; a path that is not a readable regular file of UTF-8 TOML raises `error`
    naming it. The kind of file is checked before it is opened: opening a FIFO would wait forever."""
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise error(path, "", "no such file") from None
    except OSError as os_error:  # a symlink loop, a name too long, a component that is not a folder
        raise error(path, "", f"cannot be read: {os_error.strerror}") from None
    if stat.S_ISDIR(info.st_mode):
        raise error(path, "", "is a folder, not a file")
    if not stat.S_ISREG(info.st_mode):
        raise error(path, "", "is not a regular file (a FIFO, socket or device)")
    if info.st_size > MAX_INPUT_FILE_BYTES:
        raise error(path, "", f"is {info.st_size} bytes, more than an input file may be ({MAX_INPUT_FILE_BYTES})")
    try:
        with open(path, "rb") as file:
            return tomllib.load(file)
    except OSError as os_error:
        raise error(path, "", f"cannot be read: {os_error.strerror}") from None
    except UnicodeDecodeError as decode_error:
        raise error(path, "", f"not UTF-8 text (byte {decode_error.start}): a TOML file is text") from None
    except tomllib.TOMLDecodeError as decode_error:
        raise error(path, "", f"not valid TOML: {decode_error}") from None
    except RecursionError:
        raise error(path, "", "not valid TOML here: tables or arrays nested too deeply") from None


class SpecError(ValueError):
    """A bad value in a parsed scenario table; `key` is its path, e.g. "reference.joints[1].terms[0].rate"."""

    def __init__(self, key: str, message: str):
        self.key = key
        self.message = message
        super().__init__(f"{key}: {message}")


_REQUIRED: Any = object()


class SpecReader:
    """Typed access to one table of a parsed TOML spec; every error names the offending key path."""

    def __init__(self, data: object, key: str):
        if not isinstance(data, Mapping):
            raise SpecError(key, f"expected a table, got {_type_name(data)}")
        self.key = key
        self._data = data

    def allow_keys(self, *names: str) -> None:
        for name in self._data:
            if name not in names:
                raise SpecError(self._child(name), f"unknown key (expected one of: {', '.join(names)})")

    def has(self, name: str) -> bool:
        return name in self._data

    def number(
        self, name: str, default: Any = _REQUIRED, *, positive: bool = False, nonnegative: bool = False
    ) -> float:
        if not self.has(name):
            return self._default(name, default)
        value, key = self._data[name], self._child(name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SpecError(key, f"expected a number, got {_type_name(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise SpecError(key, f"must be finite, got {value}")
        if positive and not value > 0:
            raise SpecError(key, f"must be > 0, got {value}")
        if nonnegative and not value >= 0:
            raise SpecError(key, f"must be >= 0, got {value}")
        return value

    def integer(self, name: str, default: Any = _REQUIRED, *, nonnegative: bool = False) -> int:
        if not self.has(name):
            return self._default(name, default)
        return _as_integer(self._data[name], self._child(name), nonnegative)

    def integers(self, name: str, default: Any = _REQUIRED, *, nonnegative: bool = False) -> list[int]:
        if not self.has(name):
            return self._default(name, default)
        value, key = self._data[name], self._child(name)
        if not isinstance(value, list):
            raise SpecError(key, f"expected an array of integers, got {_type_name(value)}")
        return [_as_integer(item, f"{key}[{i}]", nonnegative) for i, item in enumerate(value)]

    def numbers(self, name: str, default: Any = _REQUIRED, *, length: int | None = None,
                positive: bool = False) -> list[float]:
        """An array of finite numbers; length, when given, is the count it must have (one per joint)."""
        if not self.has(name):
            return self._default(name, default)
        value, key = self._data[name], self._child(name)
        if not isinstance(value, list):
            raise SpecError(key, f"expected an array of numbers, got {_type_name(value)}")
        items = SpecReader({f"[{i}]": item for i, item in enumerate(value)}, key)
        numbers = [items.number(f"[{i}]", positive=positive) for i in range(len(value))]
        if length is not None and len(numbers) != length:
            raise SpecError(key, f"expected {length} values (one per joint), got {len(numbers)}")
        return numbers

    def boolean(self, name: str, default: Any = _REQUIRED) -> bool:
        if not self.has(name):
            return self._default(name, default)
        value = self._data[name]
        if not isinstance(value, bool):
            raise SpecError(self._child(name), f"expected true or false, got {_type_name(value)}")
        return value

    def string(self, name: str, default: Any = _REQUIRED, *, choices: Sequence[str] | None = None) -> str:
        if not self.has(name):
            return self._default(name, default)
        value, key = self._data[name], self._child(name)
        if not isinstance(value, str):
            raise SpecError(key, f"expected a string, got {_type_name(value)}")
        if choices is not None and value not in choices:
            raise SpecError(key, f"{value!r} is not one of: {', '.join(choices)}")
        return value

    def convert(self, target: type, **extra: Any) -> Any:
        """This table (with `extra` keys added) as `target`, a dataclass whose fields carry their type
        and bounds (Annotated[..., msgspec.Meta]); unknown keys are refused, every error names the key."""
        self.allow_keys(*(f.name for f in dataclasses.fields(target) if f.init))
        try:
            return msgspec.convert({**self._data, **extra}, target)
        except msgspec.ValidationError as error:
            raise _spec_error(error, self.key, {**self._data, **extra}, target) from None

    def part(self, *names: str) -> SpecReader:
        """The keys `names` of this table (those it has), under the same key: a record of some of a
        table's keys, the others read apart."""
        return SpecReader({name: value for name, value in self._data.items() if name in names}, self.key)

    def table(self, name: str) -> SpecReader:
        if not self.has(name):
            return self._default(name, _REQUIRED)
        return SpecReader(self._data[name], self._child(name))

    def tables(self, name: str) -> list[SpecReader]:
        """An array of tables, which must not be empty."""
        if not self.has(name):
            return self._default(name, _REQUIRED)
        value, key = self._data[name], self._child(name)
        if not isinstance(value, list):
            raise SpecError(key, f"expected an array of tables, got {_type_name(value)}")
        if not value:
            raise SpecError(key, "must not be empty")
        return [SpecReader(item, f"{key}[{i}]") for i, item in enumerate(value)]

    def _default(self, name: str, default: Any) -> Any:
        if default is _REQUIRED:
            raise SpecError(self._child(name), "missing")
        return default

    def _child(self, name: str) -> str:
        if name.startswith("["):
            return f"{self.key}{name}"
        return f"{self.key}.{name}" if self.key else name


_MESSAGE = re.compile(r"^(?P<problem>.*?)(?: - at `\$(?P<path>[^`]*)`)?$", re.DOTALL)
_PATH_PART = re.compile(r"\.([^.\[]+)|\[(\d+)\]")
_MSGSPEC_TYPES = {"int": "an integer", "float": "a number", "str": "a string", "bool": "true or false",
                  "array": "an array", "object": "a table", "null": "nothing"}


def _spec_error(error: msgspec.ValidationError, key: str, data: object, target: type) -> SpecError:
    """msgspec's "Expected `int` <= 127 - at `$.joints[0].node_id`" as a SpecError on the full
    dotted key with the project's wording: "must be <= 127, got 128"."""
    match = _MESSAGE.match(str(error))
    problem, path = match["problem"], match["path"] or ""
    if missing := re.fullmatch(r"Object missing required field `(.+)`", problem):
        path, problem = f"{path}.{missing[1]}", "missing"
    full_key = key + path if key else path.lstrip(".")
    if problem == "missing":
        return SpecError(full_key, problem)
    value: object = data
    for name, index in _PATH_PART.findall(path):
        value = value[name] if name else value[int(index)]  # type: ignore[index]
    if bound := re.fullmatch(r"Expected `\w+` (.+)", problem):
        if isinstance(value, float) and not math.isfinite(value):  # nan fails every bound: name the cause
            return SpecError(full_key, f"must be finite, got {value!r}")
        return SpecError(full_key, f"must be {bound[1]}, got {value!r}")
    if kinds := re.fullmatch(r"Expected `(\w+)(?: \| null)?`, got `(\w+)`", problem):  # TOML has no null
        expected = _MSGSPEC_TYPES.get(kinds[1], kinds[1])
        return SpecError(full_key, f"expected {expected}, got {_type_name(value)}")
    if problem.startswith("Invalid enum value") and (choices := _literal_choices(target, path)):
        listed = ", ".join(map(repr, choices[:-1])) + f" or {choices[-1]!r}"
        return SpecError(full_key, f"must be {listed}, got {value!r}")
    return SpecError(full_key, problem[:1].lower() + problem[1:])


def _literal_choices(target: type, path: str) -> tuple:
    """The values a Literal field of `target` allows, for a path one field deep ("" otherwise)."""
    parts = _PATH_PART.findall(path)
    if len(parts) != 1 or not parts[0][0]:
        return ()
    hint = typing.get_type_hints(target, include_extras=True).get(parts[0][0])
    while typing.get_origin(hint) is typing.Annotated:
        hint = typing.get_args(hint)[0]
    return typing.get_args(hint) if typing.get_origin(hint) is typing.Literal else ()


def _as_integer(value: object, key: str, nonnegative: bool) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise SpecError(key, f"expected an integer, got {_type_name(value)}")
    if nonnegative and value < 0:
        raise SpecError(key, f"must be >= 0, got {value}")
    return value


def _type_name(value: object) -> str:
    return {dict: "a table", list: "an array", str: "a string", bool: "a boolean", int: "an integer",
            float: "a number"}.get(
        type(value), type(value).__name__
    )
