"""Controller ids suggested for names that are not ids."""

from __future__ import annotations

import pytest


@pytest.mark.parametrize("text,want", [("HoverThenDrop", "hover-then-drop"), ("PDController", "pd-controller"),
                                       ("MPC", "mpc"), ("KF LQR!", "kf-lqr"), ("Bad Name!", "bad-name")])
def test_a_suggested_id_splits_words_and_acronyms(text, want):
    from dockbench.registry import _ID_RE, _suggest_id

    assert _suggest_id(text) == want and _ID_RE.match(want)
