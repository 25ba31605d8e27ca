"""Every example the README and the docs mark as runnable runs, as a reader would run it.

A page marks a fenced block for this test with an HTML comment on the line before it:

- ``<!-- test: run -->`` before a ``bash``/``console``/``python`` block: run it (bash with
  ``set -euo pipefail``; Python with this interpreter);
- ``<!-- test: file NAME -->`` before any block: write its text to ``NAME`` first (a threshold
  file, a suite, a controller module the next block uses).

The README's blocks run first, then each page of the site in the order of ``mkdocs.yml``'s
``nav`` -- a reader's order: a later page may use a run an earlier one made -- all in one
fresh directory that sees the repository's ``docs/``, ``agents/``, ``benchmarks/`` and
``thresholds/`` (as a reader in a checkout does) and is on ``PYTHONPATH`` (a module a block
writes is importable, as ``PYTHONPATH=.`` makes it). A block that fails names the page, its
line and its output.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

def _nav_pages() -> list[Path]:
    """The site's pages in ``mkdocs.yml``'s nav order (every ``- Title: page.md`` entry)."""
    text = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    nav = text[text.index("\nnav:"):]
    return [ROOT / "docs" / m for m in re.findall(r"^\s*-\s*[^:\n]+:\s*(\S+\.md)\s*$", nav, re.M)]


PAGES = [ROOT / "README.md", *_nav_pages()]

_MARK = re.compile(r"^<!-- test: (run|file (\S+)) -->\s*$")
_FENCE = re.compile(r"^(\s*)(```+|~~~+)\s*([\w+-]*)")


def marked_blocks(page: Path) -> list[tuple[int, str, str | None, str]]:
    """(line, kind, file name or None, text) of every marked block of ``page``, in order.

    Raises:
        ValueError: a marker is not followed by a fenced block.
    """
    lines = page.read_text(encoding="utf-8").splitlines()
    out = []
    for i, line in enumerate(lines):
        m = _MARK.match(line.strip())
        if not m:
            continue
        j = i + 1
        fence = _FENCE.match(lines[j]) if j < len(lines) else None
        if fence is None:
            raise ValueError(f"{page.name}:{i + 1}: a test marker must stand right before a fenced block")
        indent, ticks, lang = fence.groups()
        body = []
        for k in range(j + 1, len(lines)):
            if lines[k].strip().startswith(ticks[0] * len(ticks)) and lines[k].strip().strip(ticks[0]) == "":
                break
            body.append(lines[k][len(indent):] if lines[k].startswith(indent) else lines[k])
        else:
            raise ValueError(f"{page.name}:{j + 1}: unterminated fenced block")
        kind = "file" if m.group(2) else ("python" if lang in ("python", "py", "pycon") else "shell")
        out.append((j + 1, kind, m.group(2), "\n".join(body) + "\n"))
    return out


def test_every_page_with_examples_is_in_the_nav():
    """A marked block on a page outside the nav would never run: every docs page is in it."""
    pages = set(PAGES)
    assert all(p in pages for p in (ROOT / "docs").rglob("*.md") if marked_blocks(p))
    assert ROOT / "docs" / "getting-started.md" in pages


def test_marked_examples_run_in_reading_order(tmp_path):
    for name in ("docs", "agents", "benchmarks", "thresholds"):
        (tmp_path / name).symlink_to(ROOT / name)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), str(ROOT)]),
           "PATH": os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")])}
    ran = 0
    for page in PAGES:
        for line, kind, name, text in marked_blocks(page):
            where = f"{page.relative_to(ROOT)}:{line}"
            if kind == "file":
                (tmp_path / name).write_text(text, encoding="utf-8")
                continue
            cmd = [sys.executable, "-c", text] if kind == "python" else ["bash", "-euo", "pipefail", "-c", text]
            r = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
            assert r.returncode == 0, (f"{where} exited {r.returncode}:\n{text}\n--- stdout\n{r.stdout[-4000:]}"
                                       f"\n--- stderr\n{r.stderr[-4000:]}")
            ran += 1
    assert ran >= 10  # the README's quickstart and the guide's examples
