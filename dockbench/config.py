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
import operator
import reprlib
import types
import typing
from collections.abc import Mapping
from typing import Any, get_args, get_origin

from dockbench.errors import ConfigError

__all__ = ["spec", "from_mapping", "check_field", "check_fields", "closest", "unknown_key_message", "describe_value",
           "MAX_STR_LEN"]

MAX_STR_LEN = 1000
"""Longest string a field takes unless its :func:`spec` says otherwise (``max_len``)."""


def spec(
    default: Any = dataclasses.MISSING,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    choices: tuple[Any, ...] | None = None,
    max_len: int = MAX_STR_LEN,
    unit: str = "",
    doc: str = "",
    default_factory: Any = dataclasses.MISSING,
) -> Any:
    """A dataclass field with validation metadata (bounds, choices, unit, one-line doc).

    ``max_len`` is the longest string a ``str`` field takes (characters): a description is
    shown in every report, so a suite must not be able to make one of megabytes.

    Args:
        default: The field's default; omitted (with no ``default_factory``), it is required.
        gt: The value must be > this (numbers).
        ge: The value must be >= this (numbers).
        lt: The value must be < this (numbers).
        le: The value must be <= this (numbers).
        choices: The allowed values of a ``str`` field.
        max_len: Longest string, in characters (None: no limit).
        unit: The unit named in messages and docs (``"m"``, ``"m/s^2"``, ...).
        doc: One line describing the field.
        default_factory: Makes the default (for mutable or dataclass defaults).

    Returns:
        A ``dataclasses.field`` carrying the constraints in its metadata.
    """
    metadata = {"gt": gt, "ge": ge, "lt": lt, "le": le, "choices": choices, "max_len": max_len,
                "unit": unit, "doc": doc}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def closest(name: str, valid: typing.Iterable[str]) -> str | None:
    """The valid name closest to ``name`` (difflib ratio >= 0.6), or None.

    Args:
        name: The name given.
        valid: The names allowed.

    Returns:
        The closest valid name, or None if none is close enough.
    """
    matches = difflib.get_close_matches(name, list(valid), n=1, cutoff=0.6)
    return matches[0] if matches else None


def unknown_key_message(key: str, where: str, valid: typing.Iterable[str]) -> str:
    """The message for an unknown key: the key (shortened), where it was, the valid keys
    and the closest one.

    Args:
        key: The unknown key.
        where: Where it was found (a table's path or a file).
        valid: The keys allowed there.

    Returns:
        ``"unknown key K in WHERE; valid: A, B (did you mean 'A'?)"``.
    """
    valid = sorted(valid)
    msg = f"unknown key {describe_value(key)} in {where}; valid: {', '.join(valid)}"
    hint = closest(key, valid)
    if hint:
        msg += f" (did you mean {hint!r}?)"
    return msg


class _Repr(reprlib.Repr):
    """reprlib with room for a field's value, and integers of any size (``repr`` of one above
    4300 digits raises)."""

    def __init__(self) -> None:
        super().__init__()
        self.maxstring, self.maxother, self.maxlevel = 80, 80, 3

    def repr_int(self, x: int, level: int) -> str:
        a = abs(x)
        if a.bit_length() <= 128:
            return repr(x)
        digits = int((a.bit_length() - 1) * math.log10(2)) + 1  # exact once checked against 10**digits
        return f"an integer of {digits + (a >= 10 ** digits)} digits"


_REPR = _Repr()


def describe_value(value: Any) -> str:
    """A value for a message: its repr, shortened (long strings, deep or long lists, huge
    integers), so a hostile file cannot make a message of megabytes or fail to print one.

    Args:
        value: Any value.

    Returns:
        Its shortened repr (strings and others to about 80 characters, nesting to 3 levels,
            an integer above 128 bits as its number of digits).
    """
    return _REPR.repr(value)


_describe = describe_value


def _check_number(path: str, value: float, meta: Mapping[str, Any]) -> None:
    unit = f" {meta['unit']}" if meta.get("unit") else ""
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{path} must be a finite number (in{unit}), got {value!r}" if unit
                          else f"{path} must be a finite number, got {value!r}")
    for key, op, word in (("gt", operator.gt, ">"), ("ge", operator.ge, ">="),
                          ("lt", operator.lt, "<"), ("le", operator.le, "<=")):
        bound = meta.get(key)
        if bound is not None and not op(value, bound):  # exact for ints of any size (no float())
            raise ConfigError(f"{path} must be {word} {bound:g}{unit}, got {_describe(value)}")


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
        max_len = meta.get("max_len", MAX_STR_LEN)
        if max_len is not None and len(value) > max_len:
            raise ConfigError(f"{path} must be at most {max_len} characters, got {len(value)}")
        choices = meta.get("choices")
        if choices and value not in choices:
            options = ", ".join(repr(c) for c in choices)
            raise ConfigError(f"{path} must be one of {options}, got {_describe(value)}")
        return value
    raise TypeError(f"unsupported field type {tp!r} at {path}")  # a schema bug, not user input


def check_field(cls: type, name: str, value: Any, path: str) -> Any:
    """``value`` validated as the field ``name`` of the dataclass ``cls`` (type, bounds,
    choices, length), with ``path`` naming it in the message: one schema for a setting that
    also comes from elsewhere than a file (a CLI option).

    Args:
        cls: The dataclass.
        name: The field's name.
        value: The value to check.
        path: The name of the setting in messages (e.g. ``"--episodes"``).

    Returns:
        The value as the field holds it (an int given for a float field becomes a float).

    Raises:
        ConfigError: the value does not fit the field.
    """
    f = next(f for f in dataclasses.fields(cls) if f.name == name)
    return _coerce(path, value, typing.get_type_hints(cls)[name], f.metadata)


def check_fields(cls: type, data: Any, path: str, *, required: typing.Iterable[str] = ()) -> None:
    """Check the fields of ``cls`` that ``data`` has, each as :func:`from_mapping` would (type,
    bounds, choices, length), without building ``cls`` or its ``_validate()`` relations: for
    a record written by an earlier or later version (unknown keys are ignored, missing ones
    allowed unless ``required``).

    Args:
        cls: The dataclass whose fields are checked.
        data: The record.
        path: The record's dotted location in messages.
        required: Fields that must be present.

    Raises:
        ConfigError: ``data`` is not a table, a field in it does not fit, or a required one is
            missing.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path} must be a table, got {type(data).__name__} {_describe(data)}")
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name in data:
            _coerce(f"{path}.{f.name}", data[f.name], hints[f.name], f.metadata)
        elif f.name in required:
            raise ConfigError(f"missing required key {path}.{f.name}")


def from_mapping(cls: type, data: Any, path: str) -> Any:
    """Build the frozen dataclass ``cls`` from ``data``, validating every field.

    ``path`` is the dotted location used in messages (e.g. ``"sensors"``). Unknown keys are
    rejected with the valid ones listed; missing required keys are named. After construction,
    a ``_validate()`` method on ``cls`` (if any) checks relations between fields.

    Args:
        cls: The frozen dataclass to build (its fields declared with :func:`spec`).
        data: The mapping (a parsed TOML table).
        path: The dotted location used in messages.

    Returns:
        The instance; nested dataclass fields are built from nested tables the same way.

    Raises:
        ConfigError: ``data`` is not a table, has an unknown key, lacks a required one, a
            value does not fit its field (type, bounds, choices, length), or ``_validate()``
            refuses the relations between fields.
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
