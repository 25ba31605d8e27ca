"""The one ranking of controllers that every view of a run shares, and its text cells.

Owns: :func:`leaderboard_order` -- the terminal table, the Markdown export and the HTML and
PDF reports all list controllers in this order, so a reader never sees two rankings of one
run -- and the text of the terminal's and the Markdown's cells (:func:`value_ci`,
:func:`success_ci`), so the two leaderboards read alike. Kept apart from ``dockbench.summary`` so that light commands do not import the
statistics stack.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["leaderboard_order", "value_ci", "success_ci", "percent_interval"]


def leaderboard_order(groups: dict[str, dict[str, Any]], ids: list[str]) -> list[str]:
    """Ranked: success rate (high first), then median impact velocity (low first); bounds last.

    Args:
        groups: Summary group per controller id (``success_rate``, ``impact_velocity``
            with its ``median`` in m/s, ``privileged`` for bounds).
        ids: The controller ids to rank; ids without a group are left out.

    Returns:
        The ids in ranking order; ties are broken by the id.
    """
    def key(cid: str):
        g = groups[cid]
        med = (g.get("impact_velocity") or {}).get("median")
        return (bool(g.get("privileged")), -float(g.get("success_rate") or 0.0),
                med if med is not None else math.inf, cid)

    return sorted((c for c in ids if c in groups), key=key)


def value_ci(block: dict[str, Any], stat: str, digits: int) -> str:
    """``0.321 [0.300, 0.340]``: a statistic and its 95 % interval; ``-`` for an end the sample
    cannot give (a p95's upper end below 72 landings), the point alone without an interval.

    Args:
        block: A statistics block holding ``stat`` and ``<stat>_ci95``.
        stat: The statistic's key (e.g. ``"median"``).
        digits: Decimal places.

    Returns:
        The cell's text; ``-`` when the block has no ``stat``.
    """
    v, ci = block.get(stat), block.get(f"{stat}_ci95")
    if v is None:
        return "-"
    if not ci:
        return f"{v:.{digits}f}"
    lo, hi = ("-" if e is None else f"{e:.{digits}f}" for e in ci)
    return f"{v:.{digits}f} [{lo}, {hi}]"


def percent_interval(ci) -> str:
    """``[53, 98]``: an interval of rates in whole %, its ends rounded outwards (a rounded
    interval never claims more than the computed one).

    Args:
        ci: The interval's ends (low, high) as fractions in [0, 1].

    Returns:
        The interval's text.
    """
    lo, hi = ci
    return f"[{math.floor(100 * lo + 1e-9):.0f}, {math.ceil(100 * hi - 1e-9):.0f}]"


def success_ci(group: dict[str, Any]) -> str:
    """``87.5 [53, 98]``: the success rate in % and its Wilson interval (:func:`percent_interval`).

    Args:
        group: A summary group with ``success_rate`` and ``success_ci95`` (fractions).

    Returns:
        The cell's text.
    """
    return f"{100 * group['success_rate']:.1f} {percent_interval(group['success_ci95'])}"
