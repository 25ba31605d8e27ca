"""Griffe extensions for the documentation build (``mkdocs.yml`` names them); not part of dockbench.

:class:`PackageDirs`: the repository keeps ``baselines/``, ``agents/`` and ``reports/`` at the
top level, and ``pyproject.toml`` installs them as ``dockbench.baselines``,
``dockbench.agents`` and ``dockbench.reports`` (``[tool.setuptools] package-dir``). Griffe,
which reads the source without importing it, finds ``dockbench`` in ``dockbench/`` and looks
for subpackages inside that folder only. When griffe has loaded ``dockbench``, this extension
reads the same ``package-dir`` table and adds every subpackage it maps elsewhere, visited from
its own folder (static analysis, as for the rest of the package), so that
``::: dockbench.agents.policy`` resolves.

:class:`SphinxRoles`: some docstrings name objects with Sphinx roles (``:class:`Suite```),
which Markdown would show literally; they are rendered as inline code (``Suite``, and the last
component for ``~a.b.C``). The docstrings in the source are not changed.

Neither extension generates a page.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import griffe

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent


def package_dirs(root: Path = ROOT) -> dict[str, Path]:
    """``[tool.setuptools] package-dir`` of ``root/pyproject.toml``: package name -> folder."""
    data = tomllib.loads((root / "pyproject.toml").read_text(encoding="utf-8"))
    table = data.get("tool", {}).get("setuptools", {}).get("package-dir", {})
    return {name: root / folder for name, folder in table.items()}


class PackageDirs(griffe.Extension):
    """Attach the subpackages that ``package-dir`` maps outside their parent's folder."""

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader, **kwargs) -> None:
        for name, folder in sorted(package_dirs().items()):
            parent_name, _, child = name.rpartition(".")
            if parent_name != pkg.path or child in pkg.members:
                continue
            sub = self._visit(loader, child, folder / "__init__.py", pkg)
            for path in sorted(folder.glob("*.py")):
                if path.stem != "__init__":
                    sub.set_member(path.stem, self._visit(loader, path.stem, path, sub))
            pkg.set_member(child, sub)
            loader.expand_exports(sub)

    @staticmethod
    def _visit(loader: griffe.GriffeLoader, name: str, path: Path, parent: griffe.Module) -> griffe.Module:
        code = path.read_text(encoding="utf-8-sig")
        loader.lines_collection[path] = code.splitlines(keepends=False)
        return griffe.visit(name, filepath=path, code=code, extensions=loader.extensions, parent=parent,
                            docstring_parser=loader.docstring_parser, docstring_options=loader.docstring_options,
                            lines_collection=loader.lines_collection, modules_collection=loader.modules_collection)


_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|attr|data|mod|exc|obj|const):`(~?)([^`<>]+)`")


def _plain(match: re.Match) -> str:
    tilde, target = match.groups()
    return f"`{target.rsplit('.', 1)[-1] if tilde else target}`"


class SphinxRoles(griffe.Extension):
    """Render ``:role:`target``` in docstrings as inline code."""

    def on_instance(self, *, obj: griffe.Object, **kwargs) -> None:
        if obj.docstring is not None and ":`" in obj.docstring.value:
            obj.docstring.value = _ROLE.sub(_plain, obj.docstring.value)
