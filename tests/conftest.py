"""Shared fixtures: shipped suites and a tiny custom suite writer."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def smoke_suite():
    from dockbench.suites import load_suite

    return load_suite("smoke")


@pytest.fixture(scope="session")
def offshore_suite():
    from dockbench.suites import load_suite

    return load_suite("offshore")


MINIMAL_SUITE = """
[suite]
name = "mini"
seed = 1
episodes = 2
[[conditions]]
name = "ss4"
hs_m = 2.0
tp_s = 8.0
gamma = 3.3
"""


@pytest.fixture
def write_suite(tmp_path):
    """Write TOML text to a file in tmp_path and return its path."""

    def _write(text: str = MINIMAL_SUITE, name: str = "suite.toml"):
        p = tmp_path / name
        p.write_text(text)
        return p

    return _write
