"""Generic conversion between TOML tables and frozen stage-config dataclasses.

Each stage owns a frozen dataclass whose field names are the keys of its
site-file table. :func:`from_table` builds one from a dict, refusing unknown
keys (with a "did you mean" hint), wrong types and, through the dataclass's own
``__post_init__``, out-of-range values; every message names the key as
``table.key``. :func:`to_table` is the inverse, for provenance in plan.json.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from typing import Any, Literal, TypeVar, get_args, get_origin, get_type_hints

from missionplan.errors import ConfigError

__all__ = ["from_table", "to_table", "parse_value"]

T = TypeVar("T")



#: keys of earlier versions that are gone, with what replaced them (refused with this hint)
REMOVED_KEYS: dict[str, str] = {
    "mission.split": "the inspection is always planned as sorties that fit the battery and the item capacity "
                     "(mission.battery_time_s, mission.battery_reserve, mission.max_items); delete the key",
}

def _is_dataclass_type(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def _type_name(tp: Any) -> str:
    origin = get_origin(tp)
    if origin is Literal:
        return " | ".join(repr(a) for a in get_args(tp))
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in get_args(tp))
    if origin is tuple:
        return "array"
    return getattr(tp, "__name__", str(tp))


def _convert(value: Any, tp: Any, key: str) -> Any:
    """Convert a TOML value to the annotated type ``tp`` or raise ConfigError naming ``key``."""
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(value, a, key)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(f"{key}: expected {_type_name(tp)}, got {value!r}")
    if origin is Literal:
        allowed = get_args(tp)
        if isinstance(value, str):
            for a in allowed:
                if isinstance(a, str) and a.lower() == value.lower():
                    return a
        if value in allowed and not isinstance(value, bool):
            return value
        raise ConfigError(f"{key}: {value!r} is not one of {', '.join(repr(a) for a in allowed)}")
    if _is_dataclass_type(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a table, got {value!r}")
        return from_table(tp, value, key)
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key}: expected an array, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if args and len(args) != len(value):
            raise ConfigError(f"{key}: expected {len(args)} values, got {len(value)} ({value!r})")
        if not args:
            return tuple(value)
        return tuple(_convert(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if origin is list:
        (arg,) = get_args(tp) or (Any,)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key}: expected an array, got {value!r}")
        return [_convert(v, arg, f"{key}[{i}]") for i, v in enumerate(value)]
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a table, got {value!r}")
        return dict(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{key}: expected a finite number, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    return value


def from_table(cls: type[T], table: dict[str, Any], prefix: str) -> T:
    """Build the frozen dataclass ``cls`` from a TOML table.

    Parameters
    ----------
    cls : dataclass type
        The stage config class; its field names are the table's keys.
    table : dict
        The parsed TOML table (may be empty: every field has a default).
    prefix : str
        The table's name in the site file (``"grid"``, ``"optimizer.ga"``), used in messages.

    Raises
    ------
    ConfigError
        Unknown key, wrong type, or a value the class's own checks refuse.
    """
    if not isinstance(table, dict):
        raise ConfigError(f"{prefix}: expected a table, got {table!r}")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    kwargs: dict[str, Any] = {}
    for key, value in table.items():
        full = f"{prefix}.{key}" if prefix else key
        if key not in fields:
            if full in REMOVED_KEYS:
                raise ConfigError(f"'{full}' was removed: {REMOVED_KEYS[full]}")
            close = difflib.get_close_matches(key, list(fields), n=1)
            hint = f" (did you mean '{prefix + '.' if prefix else ''}{close[0]}'?)" if close else ""
            raise ConfigError(
                f"unknown key '{full}'{hint}; valid keys of [{prefix or 'top level'}]: {', '.join(sorted(fields))}"
            )
        kwargs[key] = _convert(value, hints[key], full)
    missing = [name for name, f in fields.items()
               if name not in kwargs and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    if missing:
        where = f"{prefix}." if prefix else ""
        raise ConfigError(f"{', '.join(where + m for m in missing)}: required but missing in [{prefix or 'top level'}]")
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"[{prefix}]: {exc}") from None


def to_table(obj: Any) -> Any:
    """Inverse of :func:`from_table`: a JSON/TOML-ready structure of plain values."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out = {}
        for f in dataclasses.fields(obj):
            if not f.init:
                continue
            out[f.name] = to_table(getattr(obj, f.name))
        return out
    if isinstance(obj, (list, tuple)):
        return [to_table(v) for v in obj]
    if isinstance(obj, dict):
        return {str(k): to_table(v) for k, v in obj.items()}
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def parse_value(text: str) -> Any:
    """Parse a command-line value as a TOML value (``1.5``, ``true``, ``[1, 2, 0]``, ``"ga"``).

    Bare words that are not TOML (``ga``) are taken as strings.
    """
    import tomllib

    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
