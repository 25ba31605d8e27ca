"""report.html in a real headless browser (Debian's chromium): no console errors, a page that
is not blank, and a table sorter that sorts. Skipped when chromium is not installed."""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

from dockbench.reports.synthetic import SyntheticController, make_synthetic_run

CHROMIUM = next((p for p in (shutil.which(n) for n in ("chromium", "chromium-browser")) if p), None)
pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (Debian: apt-get install -y chromium); "
                                                "the headless-browser check of report.html is skipped"),
]
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run", "--enable-logging=stderr",
         "--v=0"]


def chromium(url: str, *extra: str) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory() as profile:
        return subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={profile}", *extra, url],
                              capture_output=True, text=True, timeout=120)


def console_messages(stderr: str) -> list[str]:
    """Every page console message chromium logged (errors, warnings, uncaught exceptions)."""
    return [line for line in stderr.splitlines() if ":CONSOLE" in line or "Uncaught" in line]


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("browser") / "run"
    make_synthetic_run(out, suite="smoke", episodes=5, controllers=(
        SyntheticController("pid", 0.3), SyntheticController("<script>alert(1)</script>", 0.2),
        SyntheticController("lqr", 0.5), SyntheticController("oracle-mpc", 0.1, privileged=True),
        SyntheticController("ppo", 0.35, kind="agent")))
    from dockbench.reports import build_reports

    build_reports(out, ("html",))
    return out / "report.html"


def test_console_check_catches_errors(tmp_path):
    # the detector itself: a page with a console error and an uncaught exception
    bad = tmp_path / "bad.html"
    bad.write_text('<!DOCTYPE html><p>x</p><script>console.error("boom"); nope();</script>')
    msgs = console_messages(chromium(bad.as_uri(), "--dump-dom").stderr)
    assert any("boom" in m for m in msgs) and any("Uncaught ReferenceError" in m for m in msgs)


def test_report_renders_without_console_errors_and_is_not_blank(report, tmp_path):
    shot = tmp_path / "shot.png"
    r = chromium(report.as_uri(), f"--screenshot={shot}", "--window-size=1280,2000")
    assert shot.is_file(), r.stderr[-2000:]
    assert console_messages(r.stderr) == []
    import matplotlib.image as mpimg

    img = mpimg.imread(shot)[..., :3]
    assert img.shape[:2] == (2000, 1280)
    assert float(img.std()) > 0.05  # not a blank page
    dark = (img.mean(axis=2) < 0.5).mean()
    assert 0.02 < dark < 0.6  # text, tables and figures drawn; not one flat colour


def test_table_sorting_in_the_browser(report, tmp_path):
    # click the "impact velocity median" header of the leaderboard twice, then dump the DOM
    page = tmp_path / "sorted.html"
    click = ("<script>var th=document.querySelectorAll('#t-leaderboard thead th')[4];"
             "th.click();th.click();</script></body>")
    page.write_text(report.read_text().replace("</body>", click, 1))
    r = chromium(page.as_uri(), "--dump-dom")
    assert console_messages(r.stderr) == []
    dom = r.stdout
    board = dom[dom.index('id="t-leaderboard"'):]
    board = board[:board.index("</table>")]
    ranked = board.split("<tbody>")[1]
    keys = [float(v) for v in re.findall(r'<tr><td data-sort="[^"]*"[^>]*>.*?</td>(?:<td[^>]*>.*?</td>){3}'
                                         r'<td data-sort="([^"]+)"', ranked)]
    assert len(keys) == 4  # the privileged bound stays in its own group
    assert keys == sorted(keys, reverse=True) and not np.allclose(keys, keys[0])
    assert 'aria-sort="descending"' in board
