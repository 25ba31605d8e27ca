"""Reports: content of report.html / report.pdf, escaping, rebuilding from the store, errors.

The expensive part (figures) is built once per module: a synthetic run with hostile names
(``reports.synthetic``: real suite, scenarios and store, made-up outcomes) and one real
``dockbench run`` of user controllers on the smoke suite.
"""

from __future__ import annotations

import json
import re
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from dockbench.cli import main
from dockbench.reports.synthetic import SyntheticController, make_synthetic_run

ROOT = Path(__file__).resolve().parents[1]
EVIL_ID = "<script>alert(1)</script>$x$"
EVIL_AGENT = "ok&<b>bold</b>"
EVIL_SUITE = "<img src=x onerror=alert(2)>"
EVIL_DESC = '"quoted" & <i>desc</i>'
EVIL_CMD = 'dockbench run --out "<svg onload=alert(3)>"'
METRICS = ("success rate", "impact velocity", "time to land", "inference")
CHECK = {"thresholds_file": "thresholds/<ci>.toml", "passed": False, "checks": [
    {"controller": "pid", "condition": None, "metric": "success_rate", "value": 0.9, "ci95": [0.8, 0.95],
     "kind": "min", "bound": 0.95, "use_ci": True, "verdict": "fail"},
    {"controller": EVIL_ID, "condition": "ss3", "metric": "impact_velocity.median", "value": 0.2,
     "ci95": None, "kind": "max", "bound": 0.5, "use_ci": False, "verdict": "pass"}]}


def _text(html: str) -> str:
    return re.sub(r"\s+", " ", html)


def pdf_text(path: Path) -> str:
    import pypdf

    return re.sub(r"\s+", " ", " ".join(p.extract_text() for p in pypdf.PdfReader(path).pages))


@pytest.fixture(scope="module")
def hostile_run(tmp_path_factory):
    """A run whose controller ids, suite name, description and command are hostile markup."""
    out = tmp_path_factory.mktemp("hostile") / "run"
    controllers = (SyntheticController("pid", 0.3, kind="baseline"),
                   SyntheticController(EVIL_ID, 0.2),
                   SyntheticController(EVIL_AGENT, 0.4, kind="agent"),
                   SyntheticController("oracle-mpc", 0.08, privileged=True, kind="oracle"))
    make_synthetic_run(out, suite="smoke", episodes=6, controllers=controllers,
                       suite_overrides={"suite": {"name": EVIL_SUITE, "description": EVIL_DESC}},
                       command=EVIL_CMD)
    (out / "check.json").write_text(json.dumps(CHECK))
    from dockbench.reports import build_reports

    paths = build_reports(out)
    assert [p.name for p in paths] == ["report.html", "report.pdf"]
    return out


def test_html_is_self_contained(hostile_run):
    html = (hostile_run / "report.html").read_text()
    assert html.startswith("<!DOCTYPE html>")
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//)""", html, re.I), "external reference"
    assert "<link" not in html and "@import" not in html and "url(http" not in html
    assert html.count("<script") == 1  # the inline table sorter only
    assert html.count("<svg") >= 8  # figures are inline SVG


def test_html_ids_are_unique_and_every_reference_resolves(hostile_run):
    """matplotlib numbers its SVG ids per figure (figure_1, axes_1, glyphs, clip paths); inline
    in one page they must not repeat, and every url(#...) / href="#..." must name one."""
    import collections

    html = (hostile_run / "report.html").read_text()
    ids = collections.Counter(re.findall(r'\bid="([^"]+)"', html))
    assert ids and not [i for i, n in ids.items() if n > 1]
    refs = set(re.findall(r'url\(#([^)]+)\)', html)) | set(re.findall(r'href="#([^"]+)"', html))
    assert refs and refs <= set(ids), sorted(refs - set(ids))[:5]


def test_html_escapes_every_user_string(hostile_run):
    html = (hostile_run / "report.html").read_text()
    for raw in (EVIL_ID, EVIL_AGENT, EVIL_SUITE, EVIL_DESC, "<svg onload", "<i>desc", "<b>bold"):
        assert raw not in html, f"unescaped {raw!r}"
    assert "&lt;script&gt;alert(1)&lt;/script&gt;$x$" in html
    assert "ok&amp;&lt;b&gt;bold&lt;/b&gt;" in html
    assert "&lt;img src=x onerror=alert(2)&gt;" in html
    # inside the SVG figures too (tick labels and legends carry controller ids)
    svgs = re.findall(r"<svg.*?</svg>", html, re.S)
    assert any("&lt;script&gt;alert(1)&lt;/script&gt;$x$" in s for s in svgs)


def test_html_has_every_section(hostile_run):
    html = _text((hostile_run / "report.html").read_text())
    for sec in ("header", "leaderboard", "seastates", "failures", "distributions", "success", "inference",
                "profiles", "pareto", "trajectories", "paired", "thresholds", "training", "provenance", "howto"):
        assert f'<section id="{sec}">' in html, sec
    for fig in ("wave", "impact", "time", "success", "inference", "profiles", "pareto", "trajectories",
                "training"):
        assert f'id="fig-{fig}"' in html, fig
    assert "privileged bound" in html
    assert "FAILED: thresholds from thresholds/&lt;ci&gt;.toml" in html
    for term in ("Hs m", "Tp s", "γ", "Wilcoxon", "Holm", "P(improvement)", "How to read this report"):
        assert term in html, term


def test_privileged_controller_is_shown_apart(hostile_run):
    html = (hostile_run / "report.html").read_text()
    board = html[html.index('id="t-leaderboard"'):]
    board = board[:board.index("</table>")]
    bodies = board.split("<tbody>")[1:]
    assert len(bodies) == 2
    assert "oracle-mpc" not in bodies[0] and "oracle-mpc" in bodies[1]
    assert "pid" in bodies[0]


def test_leaderboard_numbers_come_from_the_summary(hostile_run):
    summary = json.loads((hostile_run / "summary.json").read_text())
    g = summary["controllers"]["pid"]
    html = (hostile_run / "report.html").read_text()
    iv = g["impact_velocity"]
    want = f"{iv['median']:.3f} [{iv['median_ci95'][0]:.3f}, {iv['median_ci95'][1]:.3f}]"
    assert want in html
    lo, hi = g["success_ci95"]
    assert f"{100 * g['success_rate']:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]" in html


def test_pdf_has_extractable_text_for_every_controller_and_metric(hostile_run):
    text = pdf_text(hostile_run / "report.pdf")
    for cid in ("pid", EVIL_ID, EVIL_AGENT, "oracle-mpc"):
        assert cid in text, cid
    for metric in METRICS:
        assert metric in text.lower(), metric
    for s in (EVIL_SUITE, EVIL_DESC, "<svg onload=alert(3)>", "FAILED", "How to read this report",
              "Paired comparison", "Provenance"):
        assert s in text, s


def test_pdf_figures_are_vector_graphics(hostile_run):
    import pypdf

    reader = pypdf.PdfReader(hostile_run / "report.pdf")
    assert len(reader.pages) >= 4
    for page in reader.pages:
        xobjects = (page.get("/Resources") or {}).get("/XObject") or {}
        for ref in xobjects.values():
            assert ref.get_object().get("/Subtype") != "/Image", "a raster image in the PDF"
    fonts = {str(f.get_object().get("/BaseFont")) for p in reader.pages
             for f in ((p.get("/Resources") or {}).get("/Font") or {}).values()}
    assert any("DejaVu" in f for f in fonts)  # embedded TrueType (pdf.fonttype 42), real text


def test_training_curves_only_when_present(tmp_path):
    out = make_synthetic_run(tmp_path / "r", suite="smoke", episodes=2, trajectories=0,
                             controllers=(SyntheticController("pid"), SyntheticController("lqr")))
    from dockbench.reports.content import build_document
    from dockbench.reports.rundata import load_run

    doc = build_document(load_run(out))
    keys = [s.key for s in doc.sections]
    assert "training" not in keys and "thresholds" not in keys
    traj = next(s for s in doc.sections if s.key == "trajectories")
    assert "No trajectories were stored" in traj.blocks[0].text


def test_malformed_training_curves_are_skipped(tmp_path):
    from dockbench.reports import analysis
    from dockbench.reports.rundata import load_run

    bad = {"training": {"curves": {"timesteps": [1, 2, 3], "return_mean": [1, "x", 3], "loss": [1, 2]}}}
    good = {"training": {"curves": {"timesteps": [1, 2, 3], "return_mean": [1.0, None, 3.0]}}}
    out = make_synthetic_run(tmp_path / "r", suite="smoke", episodes=2, trajectories=0, controllers=(
        SyntheticController("a", config=bad), SyntheticController("b", config=good),
        SyntheticController("c", config={"training": "nope"})))
    curves = analysis.training_curves(load_run(out))
    assert list(curves) == ["b"]
    assert curves["b"]["x_name"] == "timesteps" and list(curves["b"]["series"]) == ["return_mean"]


# -- a real run, rebuilt from the store alone ---------------------------------------------------
@pytest.fixture(scope="module")
def real_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("real") / "run"
    env = {"PYTHONPATH": str(ROOT)}
    import os

    r = subprocess.run([sys.executable, "-m", "dockbench.cli", "run", "--suite", "smoke", "--episodes", "2",
                        "--controllers", "tests.fixtures.user_controllers:SimplePD,"
                        "tests.fixtures.user_controllers:Raising", "--workers", "0", "--no-progress",
                        "--out", str(out)], capture_output=True, text=True, cwd=ROOT,
                       env={**os.environ, **env}, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"wrote {out / 'report.html'}" in r.stdout and f"wrote {out / 'report.pdf'}" in r.stdout
    return out


def _stable(html: str) -> str:
    """The report minus its build timestamps."""
    return re.sub(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d[+-]\d{4}", "TIME", html)


def test_report_rebuilds_from_the_store_alone(real_run, capsys):
    html0 = (real_run / "report.html").read_text()
    pdf0 = pdf_text(real_run / "report.pdf")
    assert "simple-pd" in html0 and "raising" in html0 and "RuntimeError: deliberate failure" in html0
    for name in ("report.html", "report.pdf", "summary.json"):
        (real_run / name).unlink()
    assert main(["report", str(real_run)]) == 0
    out = capsys.readouterr().out
    assert "report.html" in out and "report.pdf" in out
    html1 = (real_run / "report.html").read_text()
    assert "rebuilt from results.sqlite (summary.json missing)" in html1
    norm = [_stable(h).replace("rebuilt from results.sqlite (summary.json missing)", "summary.json")
            for h in (html0, html1)]
    assert norm[0] == norm[1]
    pdf1 = pdf_text(real_run / "report.pdf").replace("rebuilt from results.sqlite (summary.json missing)",
                                                     "summary.json")
    assert _stable(pdf0) == _stable(pdf1)
    assert not [p for p in real_run.iterdir() if p.name.endswith(".tmp")]


def test_report_format_option(real_run, capsys):
    before = (real_run / "report.pdf").stat().st_mtime_ns
    assert main(["report", str(real_run), "--format", "html"]) == 0
    assert capsys.readouterr().out.strip().endswith("report.html")
    assert (real_run / "report.pdf").stat().st_mtime_ns == before


# -- errors: one line, exit 2 ------------------------------------------------------------------
def _error(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("dockbench: error: ") and "\n" not in err
    return err


def test_report_refuses_a_directory_without_manifest(tmp_path, capsys):
    assert "not a dockbench run directory (no manifest.json)" in _error(capsys, ["report", str(tmp_path)])
    assert "run directory not found" in _error(capsys, ["report", str(tmp_path / "nope")])


def test_report_refuses_missing_and_corrupt_stores(tmp_path, capsys):
    out = make_synthetic_run(tmp_path / "r", suite="smoke", episodes=1, trajectories=0,
                             controllers=(SyntheticController("pid"),))
    store = out / "results.sqlite"
    data = store.read_bytes()
    store.unlink()
    assert "has no results.sqlite" in _error(capsys, ["report", str(out)])
    store.write_bytes(b"this is not a database" * 100)
    assert "not a readable dockbench results store" in _error(capsys, ["report", str(out)])
    store.write_bytes(data)
    with sqlite3.connect(store) as db:
        db.execute("DELETE FROM episodes")
    assert "holds no evaluation episodes" in _error(capsys, ["report", str(out)])
    (out / "manifest.json").write_text("{broken")
    assert "is not valid JSON" in _error(capsys, ["report", str(out)])


def test_report_refuses_unknown_format(tmp_path, capsys):
    err = _error(capsys, ["report", str(tmp_path), "--format", "html,docx"])
    assert "unknown report format 'docx'; valid: html, pdf" in err
    from dockbench.errors import ConfigError
    from dockbench.reports import build_reports

    with pytest.raises(ConfigError, match="no report format given"):
        build_reports(tmp_path, formats=())


def test_failed_build_keeps_the_previous_report(tmp_path, monkeypatch):
    out = make_synthetic_run(tmp_path / "r", suite="smoke", episodes=1, trajectories=0,
                             controllers=(SyntheticController("pid"),))
    (out / "report.pdf").write_bytes(b"%PDF-old")
    from dockbench.reports import builder, pdf

    def boom(doc):
        raise RuntimeError("renderer failed")

    monkeypatch.setattr(pdf, "render_pdf", boom)
    with pytest.raises(RuntimeError):
        builder.build_reports(out, ("pdf",))
    assert (out / "report.pdf").read_bytes() == b"%PDF-old"
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith("results.sqlite")) == [
        "manifest.json", "report.pdf", "summary.json"]


def test_stale_summary_is_rebuilt(tmp_path):
    from dockbench.reports.rundata import load_run

    out = make_synthetic_run(tmp_path / "r", suite="smoke", episodes=2, trajectories=0,
                             controllers=(SyntheticController("pid"), SyntheticController("lqr")))
    assert load_run(out).summary_source == "summary.json"
    s = json.loads((out / "summary.json").read_text())
    s["controllers"]["pid"]["episodes"] = 999
    (out / "summary.json").write_text(json.dumps(s))
    run = load_run(out)
    assert run.summary_source == "rebuilt from results.sqlite (summary.json does not match the store)"
    assert run.summary["controllers"]["pid"]["episodes"] == 4


def test_reports_import_is_light():
    code = ("import sys, dockbench.reports, dockbench.reports.cli; "
            "print(sorted(m for m in ('matplotlib', 'jinja2', 'scipy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_report_shows_a_real_check_result(tmp_path, capsys):
    out = make_synthetic_run(tmp_path / "r", suite="smoke", episodes=4, trajectories=0,
                             controllers=(SyntheticController("pid", 0.3), SyntheticController("lqr", 0.2)))
    thresholds = tmp_path / "gate.toml"
    thresholds.write_text('[pid]\nsuccess_rate = { min = 0.999 }\n[lqr]\n"impact_velocity.median" = { max = 5.0 }\n')
    assert main(["check", str(out), "--thresholds", str(thresholds)]) == 1
    capsys.readouterr()
    from dockbench.reports.content import build_document
    from dockbench.reports.rundata import load_run

    doc = build_document(load_run(out))
    sec = next(s for s in doc.sections if s.key == "thresholds")
    assert sec.blocks[0].kind == "fail" and str(thresholds) in sec.blocks[0].text
    rows = {(r[0].text, r[2].text): r[7].text for r in sec.blocks[1].rows}
    assert rows == {("pid", "success_rate"): "fail", ("lqr", "impact_velocity.median"): "pass"}


def test_unreadable_check_json_is_reported_not_fatal(tmp_path):
    out = make_synthetic_run(tmp_path / "r", suite="smoke", episodes=1, trajectories=0,
                             controllers=(SyntheticController("pid"),))
    (out / "check.json").write_text("{nope")
    from dockbench.reports.content import build_document
    from dockbench.reports.rundata import load_run

    sec = next(s for s in build_document(load_run(out)).sections if s.key == "thresholds")
    assert sec.blocks[0].kind == "warn" and "check.json is not valid JSON" in sec.blocks[0].text


def test_unwritable_run_directory_is_one_line(tmp_path, capsys, monkeypatch):
    out = make_synthetic_run(tmp_path / "r", suite="smoke", episodes=1, trajectories=0,
                             controllers=(SyntheticController("pid"),))
    from dockbench.reports import builder

    def denied(path, data):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(builder, "atomic_write_bytes", denied)
    err = _error(capsys, ["report", str(out), "--format", "html"])
    assert f"cannot write {out / 'report.html'}: Permission denied" in err


def test_an_incomplete_run_is_flagged(tmp_path):
    """A report of an interrupted run says which controllers have fewer episodes than planned:
    their pooled rows are over other scenarios than the complete controllers'."""
    from dockbench.reports import build_reports

    ctrl = (SyntheticController("pid", 0.3, 5.0, 0.1), SyntheticController("lqr", 0.25, 5.0, 0.0))
    out = make_synthetic_run(tmp_path / "r", suite="smoke", episodes=4, trajectories=0, controllers=ctrl,
                             summary=False)
    with sqlite3.connect(out / "results.sqlite") as db:
        db.execute("DELETE FROM episodes WHERE controller = 'lqr' AND scenario >= 1")
    (html,) = build_reports(out, formats=("html",))
    text = html.read_text()
    assert "Incomplete run: lqr has 2 of 8 episodes" in text and "pid has" not in text
    full = make_synthetic_run(tmp_path / "full", suite="smoke", episodes=4, trajectories=0, controllers=ctrl,
                              summary=False)
    (html,) = build_reports(full, formats=("html",))
    assert "Incomplete run" not in html.read_text()


def test_a_sea_state_every_episode_of_which_succeeds_or_fails_is_drawn(tmp_path):
    """10/10 and 0/10 successes: Wilson's ends rounded across the rate (0.9999999999999999)
    gave a negative error bar, and the success-vs-sea-state figure failed the report build."""
    from dockbench.reports import build_reports

    out = make_synthetic_run(tmp_path / "r", suite="smoke", episodes=10, trajectories=0, controllers=(
        SyntheticController("pid", 0.01, timeout_share=0.0), SyntheticController("lqr", 0.3, timeout_share=1.0)))
    paths = build_reports(out, ["html"])
    assert "success rate per sea state" in paths[0].read_text()


def test_svg_id_scoping_leaves_text_alone():
    """Review finding: the prefix was applied to text too (matplotlib does not escape quotes)."""
    from dockbench.reports.document import FigureBlock
    from dockbench.reports.html import figure_to_svg

    def draw(fig):
        fig.suptitle('see url(#a) and id="b"')

    svg = figure_to_svg(FigureBlock("t", draw, (2.0, 1.0)), id_prefix="f9-")
    assert 'see url(#a) and id="b"' in svg and 'id="f9-figure_1"' in svg
