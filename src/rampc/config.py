"""Configuration plumbing: frozen dataclasses built from nested dicts / TOML, unknown keys refused.

``from_dict(Cls, data)`` builds ``Cls`` (a frozen dataclass whose fields may themselves be dataclasses),
refusing unknown keys with the list of valid ones and naming the parameter whose value is invalid.
"""

from __future__ import annotations

import dataclasses
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from rampc._inputs import is_real_number
from rampc.errors import ConfigurationError

T = TypeVar("T")


def either_refused(errors: list[str], where: str) -> ConfigurationError:
    """One error for a value every alternative of a union refused: each one's complaint, joined by "or"."""
    return ConfigurationError(errors[0] + "".join(f"; or {e.removeprefix(where + ' ')}" for e in errors[1:]))


def _convert(value: Any, tp: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if isinstance(value, tp):  # (the Python API: an instance, checked by its own __post_init__)
            return value
        if not isinstance(value, dict):
            raise ConfigurationError(f"{where} must be a {tp.__name__} (in a config file: a table of keys); got "
                                     f"{type(value).__name__} {value!r:.80}")
        return from_dict(tp, value, where)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(value, a, where)
            except ConfigurationError as exc:
                errors.append(str(exc))
        if not errors:
            raise ConfigurationError(f"{where}: invalid value {value!r}")
        # every alternative refused it: name them all (e.g. "a number" and "one of ['auto']")
        raise either_refused(errors, where)
    if origin is typing.Literal:
        if not any(isinstance(value, type(a)) and value == a for a in args):  # (an array's == is no truth value)
            raise ConfigurationError(f"{where} must be one of {list(args)}; got {value!r}")
        return value
    if origin is tuple:
        if isinstance(value, np.ndarray) and value.ndim == 1:
            value = value.tolist()
        if not isinstance(value, list | tuple):
            raise ConfigurationError(f"{where} must be a list; got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigurationError(f"{where} must have {len(args)} entries; got {len(value)}: {value!r}")
        return tuple(_convert(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True)))
    if tp is float:
        if not is_real_number(value):
            raise ConfigurationError(f"{where} must be a number; got {value!r}")
        if value != value or value in (float("inf"), float("-inf")):
            raise ConfigurationError(f"{where} must be a finite number; got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
            raise ConfigurationError(f"{where} must be an integer; got {value!r}")
        return int(value)
    if tp is bool:
        if not isinstance(value, bool | np.bool_):
            raise ConfigurationError(f"{where} must be true or false; got {value!r}")
        return bool(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigurationError(f"{where} must be a string; got {value!r}")
        return value
    return value


def from_dict(cls: type[T], data: dict[str, Any], where: str = "") -> T:
    """Build dataclass ``cls`` from ``data``; missing keys take their defaults."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls} is not a dataclass")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        loc = f"[{where}]" if where else "the top level"
        raise ConfigurationError(
            f"unknown key(s) {unknown} in {loc}; valid keys: {sorted(fields)}"
        )
    missing = sorted(n for n, f in fields.items() if n not in data and f.default is dataclasses.MISSING
                     and f.default_factory is dataclasses.MISSING)
    if missing:
        loc = f"[{where}]" if where else "the top level"
        raise ConfigurationError(f"missing key(s) {missing} in {loc} (no default)")
    kwargs = {}
    for name, value in data.items():
        kwargs[name] = _convert(value, hints[name], f"{where}.{name}" if where else name)
    return cls(**kwargs)  # the dataclasses' own checks name the parameter (e.g. "mpc.horizon must be ≥ 1")


_HINTS: dict[type, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    """The type hints of dataclass ``cls`` (resolved once per class)."""
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def check_field_types(obj: Any, where: str = "") -> None:
    """Check the fields of the frozen dataclass instance ``obj`` against their type hints, as :func:`from_dict`
    checks a config file's values, and store them normalised (a numpy scalar as a Python number, a list or a 1-D
    array as a tuple): the Python API and the config files refuse the same values with the same message. Call it
    first in ``__post_init__``; ``where`` is the section's name in messages (``"mpc"``: ``mpc.horizon``)."""
    hints = _hints(type(obj))
    for f in dataclasses.fields(obj):
        if not f.init:
            continue
        v = getattr(obj, f.name)
        new = _convert(v, hints[f.name], f"{where}.{f.name}" if where else f.name)
        if new is not v:
            object.__setattr__(obj, f.name, new)


def merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """Deep-merge ``override`` into a copy of ``base`` (tables merged, values replaced)."""
    out = dict(base)
    for k, v in override.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = v
    return out


def to_dict(obj: Any) -> Any:
    """A dataclass (tree) as plain JSON/TOML-friendly data."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [to_dict(v) for v in obj]
    return obj


def load_toml(path: str | Path) -> dict[str, Any]:
    p = Path(path)
    if p.is_dir():
        raise ConfigurationError(f"config file {str(p)!r} is a directory; give a .toml file")
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError as exc:
        raise ConfigurationError(f"config file not found: {p}") from exc
    except PermissionError as exc:
        raise ConfigurationError(f"config file {p} is not readable: {exc}") from exc
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigurationError(f"config file {p} is not valid TOML: {exc}") from exc


def dumps_toml(data: dict[str, Any]) -> str:
    """Serialise nested dicts of scalars/lists to TOML (enough for our configs; None values are omitted)."""

    def fmt(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int | float):
            return repr(float(v)) if isinstance(v, float) else str(v)
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, list | tuple):
            return "[" + ", ".join(fmt(x) for x in v) + "]"
        raise TypeError(f"cannot write {type(v).__name__} to TOML")

    lines: list[str] = []

    def emit(table: dict[str, Any], prefix: str) -> None:
        scalars = {k: v for k, v in table.items() if not isinstance(v, dict) and v is not None}
        tables = {k: v for k, v in table.items() if isinstance(v, dict)}
        if prefix and scalars:
            lines.append(f"[{prefix}]")
        for k, v in scalars.items():
            lines.append(f"{k} = {fmt(v)}")
        if scalars:
            lines.append("")
        for k, v in tables.items():
            emit(v, f"{prefix}.{k}" if prefix else k)

    emit(data, "")
    return "\n".join(lines)
