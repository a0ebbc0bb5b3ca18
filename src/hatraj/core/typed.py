"""Typed params sections: a ``params.yaml`` section coerced into a frozen dataclass, its
keys, types and ranges checked, errors naming ``section.key`` (:class:`ConfigError`)."""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

__all__ = ["ConfigError", "from_params"]

C = TypeVar("C")


class ConfigError(ValueError):
    """A ``params.yaml`` value is missing, unknown or out of range."""


def _coerce(value: Any, tp: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false (got {value!r})")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} must be an integer (got {value!r})")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where} must be a number (got {value!r})")
        try:
            out = float(value)
        except OverflowError:
            out = math.inf
        if not math.isfinite(out):
            raise ConfigError(f"{where} must be finite (got {value!r})")
        return out
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be a string (got {value!r})")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where} must be a list (got {value!r})")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{where} must have {len(args)} entries (got {value!r})")
        return tuple(_coerce(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if origin in (types.UnionType, typing.Union):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(value, a, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(" or ".join(errors))
    raise TypeError(f"unsupported config field type {tp!r} at {where}")


def from_params(cls: type[C], section: Mapping[str, Any] | None, name: str) -> C:
    """Build dataclass ``cls`` from ``params[name]``, checking names, types and ranges.

    Unknown keys and missing keys are errors (a typo must not silently fall back to a default).
    After construction ``cls.check(self)`` (if defined) validates ranges.
    """
    if section is None or not isinstance(section, Mapping):
        raise ConfigError(f"params.yaml: section '{name}' is missing or not a mapping")
    hints = typing.get_type_hints(cls)
    fields = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
    unknown = sorted(set(section) - set(fields))
    if unknown:
        raise ConfigError(
            f"params.yaml: unknown key(s) {', '.join(f'{name}.{k}' for k in unknown)}; "
            f"allowed: {', '.join(fields)}"
        )
    missing = [k for k in fields if k not in section]
    if missing:
        raise ConfigError(
            f"params.yaml: missing key(s) {', '.join(f'{name}.{k}' for k in missing)}"
        )
    kwargs = {k: _coerce(section[k], hints[k], f"params.yaml: {name}.{k}") for k in fields}
    obj = cls(**kwargs)
    check = getattr(obj, "check", None)
    if check is not None:
        check(name)
    return obj


def _require(cond: bool, where: str, msg: str) -> None:
    if not cond:
        raise ConfigError(f"params.yaml: {where} {msg}")


def _range(lo_hi: tuple[float, float], where: str, lo: float = -math.inf) -> None:
    _require(lo_hi[0] <= lo_hi[1], where, f"must be [low, high] with low <= high (got {lo_hi})")
    _require(lo_hi[0] >= lo, where, f"must be >= {lo} (got {lo_hi})")
