"""The API reference has a page for every public module, listing exactly its ``__all__``."""

from __future__ import annotations

import importlib
import pkgutil
import re
from pathlib import Path

import dockbench

ROOT = Path(__file__).resolve().parents[1]


def _public_modules() -> list[str]:
    names = []
    for info in pkgutil.walk_packages(dockbench.__path__, "dockbench."):
        module = importlib.import_module(info.name)
        if hasattr(module, "__all__"):
            names.append(info.name)
    return sorted(names)


def test_every_public_module_has_a_reference_page_with_its_all():
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    missing, differ = [], []
    for name in _public_modules():
        page = ROOT / "docs" / "api" / f"{name}.md"
        if not page.is_file() or f"api/{name}.md" not in nav:
            missing.append(name)
            continue
        listed = re.findall(r"^\s+- (\S+)\s*$", page.read_text(encoding="utf-8"), re.M)
        if listed and sorted(listed) != sorted(importlib.import_module(name).__all__):
            differ.append(name)
    assert not missing, f"no API page (or not in mkdocs.yml's nav) for {missing}"
    assert not differ, f"API pages whose members are not the module's __all__: {differ}"
