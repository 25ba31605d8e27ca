"""Validate plain mappings (parsed TOML) against frozen dataclasses.

Owns: turning ``dict`` data into typed, validated, frozen dataclass instances, with errors that
name the dotted field path, the value received and the allowed range, and that suggest the
closest valid key for a typo. Does not own: what the fields mean (the dataclasses that use it).

Why not pydantic or attrs: the schema *is* the frozen dataclasses (docstrings and units per
field, picklable, cheap to construct), and the messages must read exactly
``sea_state.tp_s must be > 0 s, got -3.0`` -- a 100-line validator is smaller than adapting a
library's error format, and keeps the core free of another dependency.

A field declares its constraints in ``dataclasses.field(metadata=...)`` via :func:`spec`.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from collections.abc import Mapping
from typing import Any, get_args, get_origin

from dockbench.errors import ConfigError

__all__ = ["spec", "from_mapping", "closest", "unknown_key_message"]


def spec(
    default: Any = dataclasses.MISSING,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    choices: tuple[Any, ...] | None = None,
    unit: str = "",
    doc: str = "",
    default_factory: Any = dataclasses.MISSING,
) -> Any:
    """A dataclass field with validation metadata (bounds, choices, unit, one-line doc)."""
    metadata = {"gt": gt, "ge": ge, "lt": lt, "le": le, "choices": choices, "unit": unit, "doc": doc}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def closest(name: str, valid: typing.Iterable[str]) -> str | None:
    """The valid name closest to ``name`` (difflib ratio >= 0.6), or None."""
    matches = difflib.get_close_matches(name, list(valid), n=1, cutoff=0.6)
    return matches[0] if matches else None


def unknown_key_message(key: str, where: str, valid: typing.Iterable[str]) -> str:
    valid = sorted(valid)
    msg = f"unknown key {key!r} in {where}; valid: {', '.join(valid)}"
    hint = closest(key, valid)
    if hint:
        msg += f" (did you mean {hint!r}?)"
    return msg


def _describe(value: Any) -> str:
    return repr(value) if isinstance(value, str) else f"{value!r}"


def _check_number(path: str, value: float, meta: Mapping[str, Any]) -> None:
    unit = f" {meta['unit']}" if meta.get("unit") else ""
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{path} must be a finite number (in{unit}), got {value!r}" if unit
                          else f"{path} must be a finite number, got {value!r}")
    for key, op, word in (("gt", float.__gt__, ">"), ("ge", float.__ge__, ">="),
                          ("lt", float.__lt__, "<"), ("le", float.__le__, "<=")):
        bound = meta.get(key)
        if bound is not None and not op(float(value), float(bound)):
            raise ConfigError(f"{path} must be {word} {bound:g}{unit}, got {value!r}")


def _coerce(path: str, value: Any, tp: Any, meta: Mapping[str, Any]) -> Any:
    origin = get_origin(tp)
    if origin is typing.Union or origin is types.UnionType:
        args = [a for a in get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _coerce(path, value, args[0], meta)
    if origin is typing.Literal:
        allowed = get_args(tp)
        if value not in allowed:
            options = ", ".join(repr(a) for a in allowed)
            raise ConfigError(f"{path} must be one of {options}, got {_describe(value)}")
        return value
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path} must be a list, got {type(value).__name__} {_describe(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(f"{path}[{i}]", v, args[0], meta) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{path} must have {len(args)} elements, got {len(value)}")
        return tuple(_coerce(f"{path}[{i}]", v, a, meta) for i, (v, a) in enumerate(zip(value, args)))
    if dataclasses.is_dataclass(tp):
        return from_mapping(tp, value, path)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path} must be true or false, got {_describe(value)}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path} must be an integer, got {type(value).__name__} {_describe(value)}")
        _check_number(path, value, meta)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path} must be a number, got {type(value).__name__} {_describe(value)}")
        _check_number(path, value, meta)
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path} must be a string, got {type(value).__name__} {_describe(value)}")
        if not value.strip():
            raise ConfigError(f"{path} must not be empty")
        choices = meta.get("choices")
        if choices and value not in choices:
            options = ", ".join(repr(c) for c in choices)
            raise ConfigError(f"{path} must be one of {options}, got {value!r}")
        return value
    raise TypeError(f"unsupported field type {tp!r} at {path}")  # a schema bug, not user input


def from_mapping(cls: type, data: Any, path: str) -> Any:
    """Build the frozen dataclass ``cls`` from ``data``, validating every field.

    ``path`` is the dotted location used in messages (e.g. ``"sensors"``). Unknown keys are
    rejected with the valid ones listed; missing required keys are named. After construction,
    a ``_validate()`` method on ``cls`` (if any) checks relations between fields.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path} must be a table, got {type(data).__name__} {_describe(data)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for key in data:
        if key not in fields:
            raise ConfigError(unknown_key_message(str(key), path, fields))
    kwargs = {}
    for name, f in fields.items():
        if name in data:
            kwargs[name] = _coerce(f"{path}.{name}", data[name], hints[name], f.metadata)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"missing required key {path}.{name}")
    obj = cls(**kwargs)
    validate = getattr(obj, "_validate", None)
    if validate is not None:
        validate(path)
    return obj
