"""Controller ids, run labels, suite and condition names: their grammar and their one check.

Owns: what an id or a name may be, checked once where it enters dockbench, so that everything
downstream (stores, threshold files, reports, paths such as ``runs/<suite>-<time>``) may rely
on it. Does not own: escaping for an output format (``dockbench.escape``), which every writer
still does, since a run directory read back is data that may hold anything.

Grammar (of the whole string: checked with ``re.fullmatch``, so ``"lqr\\n"`` is not ``"lqr"``):

- **controller id** ``[a-z0-9][a-z0-9-]{0,47}``: kebab-case, at most 48 characters. The
  built-ins, names of the ``dockbench.controllers`` entry points and the ``name`` of a
  ``module:attr`` class or factory are refused when they are not ids (they are what their
  authors chose). A ``module:attr`` without ``name`` runs as :func:`attribute_id`: its
  attribute name lowercased when that is an id (``pkg.mod:SimplePD`` -> ``simplepd``, as in
  earlier runs), else made into one (``ppo_paper`` -> ``ppo-paper``).
- **name** ``[A-Za-z0-9][A-Za-z0-9_.-]{0,63}``: suite names, condition (sea state) names and
  the suffix of a run label.
- **run label** ``<controller id>@<name>``: a trained policy given as ``ID=PATH`` runs as its
  agent's id and the policy file's stem (``ppo=runs/a/policy.npz`` -> ``ppo@policy``). A stem
  that is not a name is refused with a suggested file name, never mapped to another label
  silently: threshold files and stores key on the label, and two files must not meet under
  one.
"""

from __future__ import annotations

import re

from dockbench.errors import ConfigError

__all__ = ["CONTROLLER_ID", "NAME", "is_controller_id", "is_name", "check_controller_id", "check_name",
           "controller_label", "attribute_id", "suggest_id", "suggest_name"]

CONTROLLER_ID = re.compile(r"[a-z0-9][a-z0-9-]{0,47}")
"""A controller id (match it with ``fullmatch``)."""
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
"""A suite, condition or run-label name (match it with ``fullmatch``)."""

ID_RULE = "lowercase letters, digits and '-', starting with a letter or digit, at most 48 characters"
NAME_RULE = "1-64 characters of letters, digits, '_', '.', '-' starting with a letter or digit"


def is_controller_id(text: object) -> bool:
    """Whether ``text`` is a controller id (a str matching :data:`CONTROLLER_ID` whole).

    Args:
        text: Any value.

    Returns:
        True if it is a controller id.
    """
    return isinstance(text, str) and CONTROLLER_ID.fullmatch(text) is not None


def is_name(text: object) -> bool:
    """Whether ``text`` is a suite, condition or label name (:data:`NAME`, whole).

    Args:
        text: Any value.

    Returns:
        True if it is a name.
    """
    return isinstance(text, str) and NAME.fullmatch(text) is not None


def id_rule(text: str) -> str:
    """What a controller id is, with the id :func:`suggest_id` makes of ``text``."""
    return f"{ID_RULE}, e.g. {suggest_id(text)!r}"


def check_controller_id(text: object, where: str, fix: str = "") -> str:
    """``text`` if it is a controller id.

    Args:
        text: the candidate id.
        where: what the id is, leading the message (``"pkg.mod:Cls: name"``).
        fix: a hint appended after ``; `` (how to give a valid id).

    Returns:
        ``text``.

    Raises:
        ConfigError: ``text`` is not a str matching :data:`CONTROLLER_ID` as a whole.
    """
    if not is_controller_id(text):
        shown = text if isinstance(text, str) else str(text)
        raise ConfigError(f"{where} {text!r} is not a controller id ({id_rule(shown)})"
                          + (f"; {fix}" if fix else ""))
    return text  # type: ignore[return-value]


def check_name(text: object, where: str, fix: str = "") -> str:
    """``text`` if it is a name (suite, condition, run-label suffix).

    Args:
        text: the candidate name.
        where: the field, leading the message (``"conditions[ss4].name"``).
        fix: a hint appended after ``; ``.

    Returns:
        ``text``.

    Raises:
        ConfigError: ``text`` is not a str matching :data:`NAME` as a whole.
    """
    if not is_name(text):
        raise ConfigError(f"{where} must be {NAME_RULE}, got {text!r}" + (f"; {fix}" if fix else ""))
    return text  # type: ignore[return-value]


def controller_label(cid: str, suffix: str, where: str, fix: str = "") -> str:
    """The run label ``<cid>@<suffix>`` (grammar in the module docstring).

    Args:
        cid: The controller id.
        suffix: The label's name part (a policy file's stem).
        where: What the label is, leading the messages.
        fix: A hint appended to the message about ``suffix``.

    Returns:
        ``"<cid>@<suffix>"``.

    Raises:
        ConfigError: ``cid`` is not a controller id or ``suffix`` not a name; the message
            names ``where`` and ends with ``fix``.
    """
    check_controller_id(cid, f"{where}: controller")
    check_name(suffix, where, fix)
    return f"{cid}@{suffix}"


def attribute_id(attr: str) -> str:
    """The id of a ``module:attr`` controller without a ``name``: ``attr`` lowercased when that
    is an id, else :func:`suggest_id` of it (``Hover_Pad`` -> ``hover-pad``). Always an id.

    Args:
        attr: The attribute name (the part after ``:``, possibly dotted).

    Returns:
        A controller id.
    """
    low = attr.lower()
    return low if is_controller_id(low) else suggest_id(attr)


def suggest_id(text: str) -> str:
    """A controller id made from a name or class name: HoverThenDrop -> hover-then-drop,
    PDController -> pd-controller (an acronym ends before its last capital's word).

    Args:
        text: A name or class name.

    Returns:
        A controller id (kebab-case, at most 48 characters); ``"controller"`` if ``text``
            has no ASCII letter or digit.
    """
    kebab = re.sub(r"(?<=[a-z0-9])(?=[A-Z])|(?<=[A-Z])(?=[A-Z][a-z])", "-", text)
    kebab = re.sub(r"[^a-z0-9]+", "-", kebab.lower()).strip("-")[:48].strip("-")
    return kebab or "controller"


def suggest_name(text: str, default: str = "policy") -> str:
    """A name made from ``text``: each run of other characters becomes one '-', cut to 64.

    Args:
        text: Any string (a file stem).
        default: What to return when nothing of ``text`` is left.

    Returns:
        A name matching :data:`NAME`, or ``default``.
    """
    name = re.sub(r"[^A-Za-z0-9_.-]+", "-", text)
    name = re.sub(r"^[^A-Za-z0-9]+", "", name)[:64].rstrip("-")
    return name or default
