"""Typed configuration: frozen dataclasses filled from TOML, with unknown keys and wrong types rejected.

`from_dict(cls, data, where)` builds any dataclass (nested ones too) and names the offending key
as `where.key`; `load_toml(cls, path, overrides)` does it for a file plus `--set section.key=value`
overrides (validated the same way, errors naming the `--set`); `to_toml(obj)` writes the resolved
config back as TOML text (stored in every result file).
"""

from __future__ import annotations

import copy
import dataclasses
import tomllib
import typing
from pathlib import Path
from typing import Any, Sequence, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration value that does not fit; the message names the key."""


def _check(value: Any, tp: Any, where: str, default: Any = None) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a table, got {type(value).__name__}")
        return from_dict(tp, value, where, default)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {type(value).__name__}")
        args = typing.get_args(tp)
        inner = args[0] if len(args) == 2 and args[1] is Ellipsis else None
        if inner is None and len(args) != len(value):
            raise ConfigError(f"{where}: expected {len(args)} items, got {len(value)}")
        return tuple(_check(v, inner or a, f"{where}[{i}]") for i, (v, a) in
                     enumerate(zip(value, [inner] * len(value) if inner else args)))
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp in (str, bool) and not isinstance(value, tp):
        raise ConfigError(f"{where}: expected {tp.__name__}, got {value!r}")
    return value


def from_dict(cls: type[T], data: dict, where: str = "config", base: T | None = None) -> T:
    """Build dataclass `cls` from a dict; missing keys keep their values in `base` (None: the
    defaults of `cls`). A nested table missing keys keeps those of its field's default, so
    `[between] sigma = 0.2` leaves the between-person kernel as SolverConfig declares it."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{where}.{unknown[0]}: unknown key (known: {', '.join(fields)})")
    values = {k: _check(v, hints[k], f"{where}.{k}", _field_value(fields[k], base)) for k, v in data.items()}
    try:
        return dataclasses.replace(base, **values) if base is not None else cls(**values)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None


def _field_value(f: dataclasses.Field, base: Any) -> Any:
    """The value field `f` has in `base`, or its default (None where it has none)."""
    if base is not None:
        return getattr(base, f.name)
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None if f.default is dataclasses.MISSING else f.default


def with_overrides(data: dict, overrides: Sequence[str]) -> dict:
    """A copy of `data` with each `section.key=value` applied; the value is read as TOML (a
    number, true/false, a quoted string, a list) and a bare word as a string."""
    out = copy.deepcopy(data)
    for text in overrides:
        key, sep, raw = text.partition("=")
        path = key.strip().split(".")
        if not sep or not all(path):
            raise ConfigError(f"--set {text!r}: expected section.key=value")
        try:
            value = tomllib.loads(f"v = {raw.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw.strip()
        node = out
        for part in path[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"--set {text!r}: {part} is a value, not a section")
        node[path[-1]] = value
    return out


def load_toml(cls: type[T], path, overrides: Sequence[str] = ()) -> T:
    """Read a TOML file (a path, or a shipped preset's Traversable; None: none, `cls`'s defaults)
    into dataclass `cls`, keys it leaves out at their defaults, then apply `--set` overrides;
    errors name the file and key, or the override."""
    data: dict = {}
    if path is not None:
        path = path if hasattr(path, "read_text") else Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise ConfigError(f"{path}: file not found") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    base = from_dict(cls, data, where=str(path) if path is not None else "config")
    if not overrides:
        return base
    try:
        return from_dict(cls, with_overrides(data, overrides), where="--set")
    except ConfigError as exc:
        raise ConfigError(str(exc).replace("--set.", "--set ", 1)) from None


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def to_toml(obj: Any, prefix: str = "") -> str:
    """TOML text of a (nested) dataclass; `from_dict` of its parse gives the same object."""
    scalars, tables = [], []
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            tables.append(to_toml(v, f"{prefix}{f.name}."))
        else:
            scalars.append(f"{f.name} = {_toml_value(v)}")
    head = f"[{prefix[:-1]}]\n" if prefix else ""
    return head + "\n".join(scalars) + ("\n" if scalars else "") + "".join("\n" + t for t in tables)
