"""The API reference has a page for every public module, listing exactly its ``__all__``."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


PACKAGES = {"dockbench": ROOT / "dockbench", "dockbench.baselines": ROOT / "baselines",
            "dockbench.agents": ROOT / "agents", "dockbench.reports": ROOT / "reports"}


def _declared_all(path: Path) -> list[str] | None:
    """A module's ``__all__`` read from its source (importing every module would run their
    import-time work here: ``dockbench.workerinit`` freezes the collector, for one)."""
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            return list(ast.literal_eval(node.value))
    return None


def _public_modules() -> dict[str, list[str]]:
    """Every module of the four packages that declares ``__all__``, with it."""
    out = {}
    for package, folder in PACKAGES.items():
        for path in sorted(folder.glob("*.py")):
            name = package if path.stem == "__init__" else f"{package}.{path.stem}"
            names = _declared_all(path)
            if names is not None:
                out[name] = names
    return out


def test_every_public_module_has_a_reference_page_with_its_all():
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    missing, differ = [], []
    for name, names in _public_modules().items():
        page = ROOT / "docs" / "api" / f"{name}.md"
        if not page.is_file() or f"api/{name}.md" not in nav:
            missing.append(name)
            continue
        listed = re.findall(r"^\s+- (\S+)\s*$", page.read_text(encoding="utf-8"), re.M)
        if listed and sorted(listed) != sorted(names):
            differ.append(name)
    assert not missing, f"no API page (or not in mkdocs.yml's nav) for {missing}"
    assert not differ, f"API pages whose members are not the module's __all__: {differ}"
    assert "dockbench.api" in _public_modules() and len(_public_modules()) > 50
