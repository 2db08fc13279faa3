"""Read a station layout from a TOML or YAML file into its dataclass, checking every field's type.

A file holds only the fields it changes; the rest keep their defaults. Unknown keys and values
of the wrong type are errors that name the field path (`bins[1].size`), never silently ignored.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any

import yaml

from wastesort.errors import ConfigError, WastesortError
from wastesort.text_files import read_text
from wastesort.world.layouts import LAYOUTS


def read_mapping(path: Path) -> dict[str, Any]:
    """The top-level table of a .toml, .yaml or .yml file."""
    if not path.is_file():
        raise WastesortError(f"{path}: config file not found")
    text = read_text(path, "config")
    try:
        if path.suffix == ".toml":
            data = tomllib.loads(text)
        elif path.suffix in (".yaml", ".yml"):
            data = yaml.safe_load(text) or {}
        else:
            raise WastesortError(f"{path}: config must be .toml, .yaml or .yml")
    except (tomllib.TOMLDecodeError, yaml.YAMLError) as e:
        first = str(e).strip().splitlines()[0]
        raise WastesortError(f"{path}: not valid {path.suffix[1:].upper()}: {first}") from None
    if not isinstance(data, dict):
        raise WastesortError(f"{path}: top level must be a table of fields")
    return data


def _convert(value: Any, tp: Any, name: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(name, f"must be a table, got {value!r}")
        return from_mapping(tp, value, name)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _convert(value, inner[0], name)
    if origin in (tuple, list):
        if not isinstance(value, list | tuple):
            raise ConfigError(name, f"must be a list, got {value!r}")
        if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
            if len(value) != len(args):
                raise ConfigError(name, f"must have {len(args)} entries, got {len(value)}")
            return tuple(
                _convert(v, a, f"{name}[{i}]") for i, (v, a) in enumerate(zip(value, args))
            )
        items = [_convert(v, args[0], f"{name}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(name, f"must be a number, got {value!r}")
        try:
            value = float(value)
        except OverflowError:  # an integer past a float's range
            value = math.inf
        if not math.isfinite(value):  # no length, speed or angle of a layout is
            raise ConfigError(name, f"must be a finite number, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(name, f"must be an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(name, f"must be true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(name, f"must be a string, got {value!r}")
        return value
    raise TypeError(f"unsupported config type {tp} for {name}")


def from_mapping(cls: type, data: dict[str, Any], prefix: str = "") -> Any:
    """An instance of dataclass `cls` with `data` overriding its defaults."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        name = f"{prefix}.{key}" if prefix else key
        if key not in names:
            raise ConfigError(name, f"unknown field; known: {', '.join(sorted(names))}")
        kwargs[key] = _convert(value, hints[key], name)
    try:
        return cls(**kwargs)
    except TypeError as e:
        raise ConfigError(prefix or cls.__name__, str(e)) from None


def station_layout(station: str, path: Path | None = None, **overrides: Any) -> Any:
    """The validated layout of `station`, from defaults, then `path`, then non-None `overrides`.
    A field that both the file and an override set is an error, not a silent override."""
    if station not in LAYOUTS:
        raise ConfigError("station", f"unknown station {station!r}; known: {', '.join(LAYOUTS)}")
    data = read_mapping(path) if path is not None else {}
    given = {k: v for k, v in overrides.items() if v is not None}
    if path is not None:  # the file's own mistakes named with the file
        for name in sorted(data.keys() & given.keys()):
            raise ConfigError(name, "set it with the command's own option", str(path))
        try:
            from_mapping(LAYOUTS[station], data).validate()
        except ConfigError as e:
            raise ConfigError(e.field, e.problem, str(path)) from None
    data.update(given)
    layout = from_mapping(LAYOUTS[station], data)
    layout.validate()
    return layout
