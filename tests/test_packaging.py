"""Packaging: everything installs under dockbench.*; nothing generic at the top level; the
core never imports baselines, agents or reports (checked with ast)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", ["baselines", "agents", "reports"])
def test_no_generic_top_level_modules(tmp_path, name):
    code = f"import importlib.util, sys; sys.exit(0 if importlib.util.find_spec({name!r}) is None else 1)"
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path)
    assert r.returncode == 0, f"a top-level {name!r} is importable from an installed dockbench"
    code = f"import dockbench.{name}"
    assert subprocess.run([sys.executable, "-c", code], cwd=tmp_path).returncode == 0


def test_core_imports_flow_one_way():
    forbidden = ("dockbench.baselines", "dockbench.agents", "dockbench.reports", "torch",
                 "stable_baselines3")
    allowed_composers = {"cli.py", "api.py"}  # the CLI and the Python API compose the layers
    for path in (ROOT / "dockbench").glob("*.py"):
        if path.name in allowed_composers:
            continue
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for n in names:
                assert not n.startswith(forbidden), f"{path.name} imports {n}"


def test_shipped_data_is_installed():
    from dockbench.suites import shipped_suites

    assert all(p.exists() for p in shipped_suites().values())


def test_import_is_light():
    code = "import sys, dockbench, dockbench.cli; print(any(m in sys.modules for m in ('torch', 'control', 'casadi', 'scipy')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
