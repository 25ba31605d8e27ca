"""Validation of the baselines' keyword options (gains, weights, horizons, solver settings).

Owns: the small checks every baseline runs on its constructor arguments, raising
:class:`dockbench.errors.ConfigError` with one message shape --
``<controller>.<field> must be <rule>, got <value>`` (e.g. ``pid.kp must be >= 0, got -1.0``,
``mpc.horizon must be an integer >= 1, got 0``) -- so that a bad option names itself, what
it received and what is allowed. Does not own: what the options mean (each controller).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from dockbench.errors import ConfigError

__all__ = ["number", "integer", "number_tuple", "choice", "reject_unknown"]


def _fail(path: str, rule: str, value: object) -> ConfigError:
    return ConfigError(f"{path} must be {rule}, got {value!r}")


def number(path: str, value: object, *, ge: float | None = None, gt: float | None = None,
           le: float | None = None, lt: float | None = None) -> float:
    """``value`` as a finite float within the given bounds (``path`` is e.g. ``"pid.kp"``).

    Args:
        path: The option's name in messages.
        value: The value given.
        ge: Lower bound (inclusive), or None.
        gt: Lower bound (exclusive), or None.
        le: Upper bound (inclusive), or None.
        lt: Upper bound (exclusive), or None.

    Returns:
        ``float(value)``.

    Raises:
        ConfigError: ``value`` is not an int or float (a bool is not), is not finite, or
            is outside a bound.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(path, "a number", value)
    x = float(value)
    if not math.isfinite(x):
        raise _fail(path, "a finite number", value)
    for bound, ok, word in ((ge, lambda b: x >= b, ">="), (gt, lambda b: x > b, ">"),
                            (le, lambda b: x <= b, "<="), (lt, lambda b: x < b, "<")):
        if bound is not None and not ok(bound):
            raise _fail(path, f"{word} {bound:g}", value)
    return x


def integer(path: str, value: object, *, ge: int, le: int | None = None) -> int:
    """``value`` as an int in [ge, le] (bools and floats are rejected, not truncated).

    Args:
        path: The option's name in messages.
        value: The value given.
        ge: Lower bound (inclusive).
        le: Upper bound (inclusive), or None.

    Returns:
        ``int(value)``.

    Raises:
        ConfigError: ``value`` is not an int, or is outside [ge, le].
    """
    rule = f"an integer >= {ge}" if le is None else f"an integer in [{ge}, {le}]"
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(path, rule, value)
    if value < ge or (le is not None and value > le):
        raise _fail(path, rule, value)
    return int(value)


def number_tuple(path: str, value: object, length: int | None = None, *,
                 gt: float | None = None, ge: float | None = None) -> tuple[float, ...]:
    """A sequence of finite numbers (of ``length`` if given), each checked like :func:`number`.

    Args:
        path: The option's name in messages (elements are named ``path[i]``).
        value: The value given.
        length: The required number of elements, or None (any, at least one).
        gt: Exclusive lower bound of every element, or None.
        ge: Inclusive lower bound of every element, or None.

    Returns:
        The elements as floats.

    Raises:
        ConfigError: ``value`` is a string, not a sequence, empty, of another length than
            ``length``, or an element fails :func:`number`.
    """
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) == 0:
        raise _fail(path, "a non-empty list of numbers" if length is None
                    else f"a list of {length} numbers", value)
    if length is not None and len(value) != length:
        raise ConfigError(f"{path} must have {length} elements, got {len(value)}")
    return tuple(number(f"{path}[{i}]", v, gt=gt, ge=ge) for i, v in enumerate(value))


def choice(path: str, value: object, allowed: Sequence[str]) -> str:
    """``value`` if it is one of ``allowed``.

    Args:
        path: The option's name in messages.
        value: The value given.
        allowed: The allowed values.

    Returns:
        ``str(value)``.

    Raises:
        ConfigError: ``value`` is not one of ``allowed``.
    """
    if value not in allowed:
        raise _fail(path, "one of " + ", ".join(repr(a) for a in allowed), value)
    return str(value)


def reject_unknown(owner: str, given: dict, valid: Sequence[str]) -> None:
    """Raise for keys of ``given`` not in ``valid`` (used by settings dictionaries).

    Args:
        owner: The settings' name in messages.
        given: The settings given.
        valid: The allowed keys.

    Raises:
        ConfigError: for the first key of ``given`` not in ``valid``.
    """
    from dockbench.config import unknown_key_message

    for key in given:
        if key not in valid:
            raise ConfigError(unknown_key_message(str(key), owner, valid))
