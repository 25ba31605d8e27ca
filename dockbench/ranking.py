"""The one ranking of controllers that every view of a run shares.

Owns: :func:`leaderboard_order` -- the terminal table, the Markdown export and the HTML and
PDF reports all list controllers in this order, so a reader never sees two rankings of one
run. Kept apart from ``dockbench.summary`` so that light commands do not import the
statistics stack.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["leaderboard_order"]


def leaderboard_order(groups: dict[str, dict[str, Any]], ids: list[str]) -> list[str]:
    """Ranked: success rate (high first), then median impact velocity (low first); bounds last."""
    def key(cid: str):
        g = groups[cid]
        med = (g.get("impact_velocity") or {}).get("median")
        return (bool(g.get("privileged")), -float(g.get("success_rate") or 0.0),
                med if med is not None else math.inf, cid)

    return sorted((c for c in ids if c in groups), key=key)
