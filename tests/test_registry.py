"""Controller ids suggested for names that are not ids."""

from __future__ import annotations

import pytest


@pytest.mark.parametrize("text,want", [("HoverThenDrop", "hover-then-drop"), ("PDController", "pd-controller"),
                                       ("MPC", "mpc"), ("KF LQR!", "kf-lqr"), ("Bad Name!", "bad-name")])
def test_a_suggested_id_splits_words_and_acronyms(text, want):
    from dockbench.ids import is_controller_id, suggest_id

    assert suggest_id(text) == want and is_controller_id(want)


def test_a_plugin_controller_whose_name_is_not_an_id_is_ignored_with_a_warning(monkeypatch, capsys):
    from importlib.metadata import EntryPoint

    from dockbench import registry

    eps = [EntryPoint("Fancy PD", "tests.fixtures.user_controllers:SimplePD", registry.ENTRY_POINT_GROUP),
           EntryPoint("fancy-pd", "tests.fixtures.user_controllers:SimplePD", registry.ENTRY_POINT_GROUP)]
    monkeypatch.setattr(registry, "entry_points", lambda group: eps)
    monkeypatch.setattr(registry, "_WARNED", set())
    found = registry.available_controllers()
    assert "fancy-pd" in found and "Fancy PD" not in found
    registry.available_controllers()  # resolved again later in the run: warned once
    err = capsys.readouterr().err
    assert "registers controller 'Fancy PD', which is not a controller id" in err and "'fancy-pd'" in err
    assert err.count("registers controller") == 1
