"""Frozen dataclasses built from TOML tables, with unknown keys, wrong types and
out-of-range values rejected in one line naming the file, the key and the value.

A field's range goes in its metadata: ``field(default=1.0, metadata=bounds(lo=0, lo_open=True))``.
Supported field types: ``float``, ``int``, ``bool``, ``str``, ``tuple[str, ...]``,
``tuple[float, ...]`` and ``X | None`` of those.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

import numpy as np

from ilc_mj.errors import ConfigError

T = TypeVar("T")


def bounds(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    doc: str = "",
) -> dict[str, Any]:
    """Field metadata: the allowed range [lo, hi] (open ends if asked) and a doc line."""
    return {"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open, "doc": doc}


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _is_number(value: Any, kind: type) -> bool:
    return isinstance(value, kind) and not isinstance(value, bool | np.bool_)


def _coerce(value: Any, tp: Any, where: str, key: str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _coerce(value, args[0], where, key)
    if origin is tuple:
        (item, _ellipsis) = typing.get_args(tp)
        if isinstance(value, str) or _is_number(value, numbers.Real):
            value = [value]
        if not isinstance(value, list | tuple):
            raise ConfigError(where, key, f"must be a list of {_type_name(item)}, got {value!r}")
        return tuple(_coerce(v, item, where, key) for v in value)
    # numpy's scalars are numbers too (np.int64 from an array, np.float32); bools are not
    if tp is float:
        if not _is_number(value, numbers.Real) or not math.isfinite(value):
            raise ConfigError(where, key, f"must be a finite number, got {value!r}")
        return float(value)
    if tp is int:
        if not _is_number(value, numbers.Integral):
            raise ConfigError(where, key, f"must be an integer, got {value!r}")
        return int(value)
    if tp is bool:
        if isinstance(value, np.bool_):
            value = bool(value)
        if not isinstance(value, bool):
            raise ConfigError(where, key, f"must be true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(where, key, f"must be a string, got {value!r}")
        return value
    raise TypeError(f"schema: unsupported field type {tp!r} for {key}")


def _check_range(value: Any, meta: Mapping[str, Any], where: str, key: str) -> None:
    if value is None or not meta:
        return
    values = value if isinstance(value, tuple) else (value,)
    lo, hi = meta.get("lo"), meta.get("hi")
    for v in values:
        if not isinstance(v, int | float):
            continue
        if lo is not None and (v < lo or (meta.get("lo_open") and v == lo)):
            sign = ">" if meta.get("lo_open") else ">="
            raise ConfigError(where, key, f"must be {sign} {lo}, got {value!r}")
        if hi is not None and (v > hi or (meta.get("hi_open") and v == hi)):
            sign = "<" if meta.get("hi_open") else "<="
            raise ConfigError(where, key, f"must be {sign} {hi}, got {value!r}")


def from_table(cls: type[T], table: Any, where: str, prefix: str = "") -> T:
    """Builds the frozen dataclass ``cls`` from a TOML table.

    ``where`` names the file; ``prefix`` the table's dotted key (``"deadzone"``), so
    that a message reads ``tasks/x.toml: deadzone.b_r: must be >= 0, got -1.0``.
    """
    if table is None:
        table = {}
    if not isinstance(table, Mapping):
        raise ConfigError(where, prefix, f"must be a table, got {table!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for key in table:
        if key not in fields:
            raise ConfigError(
                where,
                f"{prefix}.{key}" if prefix else key,
                f"unknown key (allowed: {', '.join(sorted(fields))})",
            )
    kwargs = {}
    for name, f in fields.items():
        dotted = f"{prefix}.{name}" if prefix else name
        if name in table:
            value = _coerce(table[name], hints[name], where, dotted)
            _check_range(value, f.metadata, where, dotted)
            kwargs[name] = value
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(where, dotted, "is required")
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError) as err:  # __post_init__ cross-field checks
        raise ConfigError(where, prefix, str(err)) from None


def check_keys(table: Mapping, allowed: set[str] | Mapping, where: str, prefix: str = "") -> None:
    """Rejects any key of ``table`` that is not in ``allowed``."""
    for key in table:
        if key not in allowed:
            raise ConfigError(
                where,
                f"{prefix}.{key}" if prefix else key,
                f"unknown key (allowed: {', '.join(sorted(allowed))})",
            )
