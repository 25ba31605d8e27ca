"""Hostile ids and names: refused where they enter (policy file stems, ``module:attr`` names,
suite and condition names, a trailing newline), and escaped by every writer for its own
format when a run directory -- data, perhaps made by anyone -- brings them anyway: GitHub
workflow commands, the check table, JUnit XML, a threshold file, the Markdown leaderboard,
CSV, the terminal leaderboard, ``compare``. Fuzzed with hypothesis in this process; the ids'
entry points end to end through the CLI."""

from __future__ import annotations

import copy
import csv
import dataclasses
import io
import json
import re
import shutil
import sqlite3
import sys
import tempfile
import types
import unicodedata
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from dockbench.check import (
    CheckResult,
    evaluate,
    format_github,
    format_text,
    load_thresholds,
    thresholds_toml,
    write_junit,
)
from dockbench.errors import ConfigError, RunDirectoryError
from dockbench.export import episodes_csv, leaderboard_markdown
from dockbench.ids import check_name, is_controller_id, is_name
from tests.test_bad_inputs import GOOD_SUITE, UC, _policy, assert_clean_failure, run, snapshot

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
OC = "tests.fixtures.outputs_controllers"
FUZZ = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
FORMULA = ("=", "+", "-", "@", "\t", "\r")  # what a spreadsheet may run as a formula (OWASP)
BIDI = set("\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069")


def raw_controls(text: str, allow: str = "") -> list[str]:
    """The characters of ``text`` a terminal or log would act on (C0, C1, DEL, lone
    surrogates, line separators, bidi overrides), but those in ``allow``."""
    return [c for c in text if c not in allow and (unicodedata.category(c) in ("Cc", "Cs", "Zl", "Zp") or c in BIDI)]


# -- hostile strings ---------------------------------------------------------------------------
TOKENS = ["\n", "\r", "\r\n", "::error title=x::y", "::warning::w", "\x1b[31m", "\x1b]8;;http://e.x\x07", "\x00",
          "\x07", "\x08", "\x7f", "\x85", "\x9b2J", "|", "\\|", "\\", "`", "``", "=", "+", "-", "@", "\t", '"', "'",
          "[", "]", "[red]", "[/]", "%", "%0A", "%25", ",", ":", ".", "<b>", "&amp;", "*", "_", "~", "!",
          "\u202e", "\u2028", "\ud800", "\udfff", "\ufffe", "é", "🚀", "ss.3", "pid", " ", "=HYPERLINK(\"http://e.x\")"]
hostile = st.one_of(
    st.lists(st.sampled_from(TOKENS), min_size=1, max_size=6).map("".join),
    st.text(st.characters(min_codepoint=0, max_codepoint=0x10FFFF, exclude_categories=()), min_size=1, max_size=10),
)


def hostile_names(n: int = 3):
    return st.lists(hostile, min_size=1, max_size=n, unique=True)


# -- ids and names where they enter ------------------------------------------------------------
@pytest.mark.parametrize("text,ok", [
    ("lqr", True), ("kf-lqr", True), ("a" * 48, True), ("0-pd", True),
    ("lqr\n", False), ("lqr\r", False), ("a" * 49, False), ("-lqr", False), ("Lqr", False), ("kf_lqr", False),
    ("ppo@policy", False), ("x\n::error title=x::y", False), ("\x1b[31mred", False), ("", False), (" lqr", False),
])
def test_controller_id_is_the_whole_string(text, ok):
    assert is_controller_id(text) is ok


@pytest.mark.parametrize("text,ok", [
    ("ss4", True), ("ss.3", True), ("Sea_State-5", True), ("x" * 64, True),
    ("ss4\n", False), ("x" * 65, False), ("../etc", False), (".hidden", False), ("ss 4", False), ("ss4|x", False),
    ("\x1b[2Jss4", False), ("ss\u202e4", False),
])
def test_suite_and_condition_names_are_the_whole_string(text, ok):
    assert is_name(text) is ok
    if not ok:
        with pytest.raises(ConfigError, match=r"conditions\[0\]\.name must be 1-64 characters"):
            check_name(text, "conditions[0].name")


def _policy_named(stem: str):
    """The shipped ppo policy as ``<stem>.npz`` + ``<stem>.json``."""
    def make(d: Path) -> Path:
        path = _policy(d)
        target = d / f"{stem}.npz"
        path.with_suffix(".json").rename(target.with_suffix(".json"))
        path.rename(target)
        return target
    return make


def _suite_named(old: str, new: str):
    def make(d: Path) -> Path:
        d.mkdir(exist_ok=True)
        p = d / "suite.toml"
        p.write_text(GOOD_SUITE.replace(old, new))
        return p
    return make


ENTRY_CASES = [  # (name, make(dir) -> path or None, --controllers given that path, suite, message)
    ("policy-forged-annotation", _policy_named("evil\n::error title=x::y"), "ppo={}", "smoke",
     r"the stem of policy file 'evil\n::error title=x::y.npz' (the run names the controller ppo@STEM) must be "
     r"1-64 characters of letters, digits, '_', '.', '-' starting with a letter or digit, got 'evil\n::error "
     r"title=x::y'; rename the file and its .json, e.g. to 'evil-error-title-x-y.npz'"),
    ("policy-trailing-newline", _policy_named("policy\n"), "ppo={}", "smoke", "e.g. to 'policy.npz'"),
    ("policy-ansi", _policy_named("\x1b[31mred"), "ppo={}", "smoke", "e.g. to '31mred.npz'"),
    ("policy-space", _policy_named("my policy"), "ppo={}", "smoke", "e.g. to 'my-policy.npz'"),
    ("policy-too-long", _policy_named("p" * 65), "ppo={}", "smoke", "must be 1-64 characters"),
    ("policy-missing-newline-path", lambda d: Path("/nonexistent/a\n::error title=x::y.npz"), "ppo={}", "smoke",
     r"policy file for 'ppo' not found: /nonexistent/a\n::error title=x::y.npz"),
    ("name-trailing-newline", None, f"{OC}:TrailingNewline", "smoke", r"name 'trailing-nl\n' is not a controller id"),
    ("name-forged-annotation", None, f"{OC}:ForgedAnnotation", "smoke",
     r"name 'x\n::error title=forged::pwned' is not a controller id"),
    ("name-ansi", None, f"{OC}:AnsiName", "smoke", r"name '\x1b[31mred' is not a controller id"),
    ("suite-name-trailing-newline", _suite_named('name = "mini"', 'name = "mini\\n"'), f"{UC}:SimplePD", "{}",
     r"suite.name must be 1-64 characters of letters, digits, '_', '.', '-' starting with a letter or digit, "
     r"got 'mini\n'"),
    ("condition-name-ansi", _suite_named('name = "ss4"', 'name = "\\u001b[2Jss4\\n"'), f"{UC}:SimplePD", "{}",
     r"conditions[\x1b[2Jss4\n].name must be 1-64 characters"),
]


@pytest.mark.parametrize("name,make,controllers,suite,message", ENTRY_CASES, ids=[c[0] for c in ENTRY_CASES])
def test_ids_and_names_are_refused_where_they_enter(tmp_path, name, make, controllers, suite, message):
    """Exit 2, one line (a newline or escape sequence in a file name or value is shown
    escaped), nothing written, and nothing a GitHub runner or a terminal would act on."""
    path = make(tmp_path / "in") if make is not None else None
    before = snapshot(tmp_path)
    r = run(["run", "--suite", suite.format(path), "--controllers", controllers.format(path), "--episodes", "1",
             "--workers", "0", "--out", str(tmp_path / "out"), "--no-report", "--no-progress"], tmp_path)
    assert_clean_failure(r, message)
    assert not raw_controls(r.stderr.rstrip("\n")) and not raw_controls(r.stdout)
    assert not any(line.startswith("::") for line in (r.stdout + r.stderr).splitlines())
    assert not (tmp_path / "out").exists() and snapshot(tmp_path) == before


def test_argument_errors_are_one_line_too(tmp_path):
    """argparse quotes some values as they are (unrecognized arguments): escaped as well."""
    r = run(["suites", "\x1b[2J", "x\n::error title=x::y"], tmp_path)
    assert_clean_failure(r, r"unrecognized arguments: \x1b[2J x\n::error title=x::y")
    assert not raw_controls(r.stderr.rstrip("\n"))


def test_a_plugin_name_with_a_trailing_newline_is_no_id(monkeypatch, capsys):
    from importlib.metadata import EntryPoint

    from dockbench import registry

    eps = [EntryPoint("fancy-pd\n", f"{UC}:SimplePD", registry.ENTRY_POINT_GROUP)]
    monkeypatch.setattr(registry, "entry_points", lambda group: eps)
    monkeypatch.setattr(registry, "_WARNED", set())
    assert "fancy-pd\n" not in registry.available_controllers()
    assert r"registers controller 'fancy-pd\n', which is not a controller id" in capsys.readouterr().err


@pytest.mark.parametrize("target,cid", [(f"{OC}:Hoverpad", "hoverpad"), (f"{OC}:Hover_Pad", "hover-pad"),
                                        ("dockbench.agents.policy:ppo_paper", "ppo-paper")])
def test_a_class_without_name_runs_as_a_kebab_case_id(target, cid):
    """``module:attr`` without ``name`` runs as its attribute name lowercased (earlier runs'
    ids) when that is an id, else as the id made of it (the run fixture below runs Hover_Pad
    end to end); the policy stem of `dockbench train` is a label."""
    from dockbench.registry import resolve_controller

    assert resolve_controller(target).id == cid
    assert resolve_controller(f"ppo={ROOT / 'agents' / 'policies' / 'ppo.npz'}").id == "ppo@ppo"


@FUZZ
@given(stem=hostile)
def test_a_policy_file_gives_a_valid_label_or_a_clear_error(stem):
    """Whatever a policy file is called, ID=PATH gives ``ppo@<name>`` or a ConfigError."""
    from dockbench.registry import resolve_controller

    assume("/" not in stem and "\x00" not in stem and not re.search("[\ud800-\udfff]", stem))
    assume(len(stem.encode()) < 200)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / f"{stem}.npz"
        p.write_bytes(b"")
        try:
            spec = resolve_controller(f"ppo={p}")
        except ConfigError as exc:
            assert not is_name(p.stem) and "rename the file" in str(exc)
            return
        cid, _, suffix = spec.id.partition("@")
        assert cid == "ppo" and suffix == p.stem and is_name(suffix)


# -- a real run, and the same run under hostile names ------------------------------------------
TWO_CONDITIONS = GOOD_SUITE.replace("episodes = 2", "episodes = 1") + """
[[conditions]]
name = "ss.3"
hs_m = 0.9
tp_s = 6.5
"""


@pytest.fixture(scope="module")
def real_run(tmp_path_factory):
    """One episode per sea state of two controllers, one a class without a name whose attribute
    name is no id (it runs as hover-pad); one sea state is called ``ss.3`` (a valid name with
    a dot)."""
    base = tmp_path_factory.mktemp("names")
    (base / "suite.toml").write_text(TWO_CONDITIONS)
    r = run(["run", "--suite", "suite.toml", "--controllers", f"{UC}:SimplePD,{OC}:Hover_Pad", "--workers", "0",
             "--out", "run", "--no-report", "--no-progress"], base)
    assert r.returncode == 0, r.stderr
    return base / "run"


def _sub(x, names: dict[str, str]):
    """``x`` (JSON data) with each key and string equal to a name in ``names`` renamed."""
    if isinstance(x, dict):
        return {names.get(k, k): _sub(v, names) for k, v in x.items()}
    if isinstance(x, list):
        return [_sub(v, names) for v in x]
    return names.get(x, x) if isinstance(x, str) else x


EVIL = {"simple-pd": "evil\n::error title=x::y", "hover-pad": "pd|x\x1b[31m<b>`[red]", "ss4": '=HYPERLINK("http://e.x")',
        "ss.3": "ss.3"}


def _hostile_copy(src: Path, dst: Path, names: dict[str, str]) -> Path:
    """A copy of run ``src`` whose controllers and sea states are renamed (manifest, summary,
    store), as anyone could hand over a run directory; one stored error is a formula."""
    shutil.copytree(src, dst)
    for part in ("manifest.json", "summary.json"):
        (dst / part).write_text(json.dumps(_sub(json.loads((dst / part).read_text()), names)))
    db = sqlite3.connect(dst / "results.sqlite")
    try:
        for (table,) in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'").fetchall():
            cols = {row[1] for row in db.execute(f"PRAGMA table_info({table})")}
            for col in {"controller", "condition"} & cols:
                for old, new in names.items():
                    db.execute(f"UPDATE {table} SET {col} = ? WHERE {col} = ?", (new, old))
        db.execute("UPDATE episodes SET error = ? WHERE rowid = (SELECT MIN(rowid) FROM episodes)",
                   ('=HYPERLINK("http://e.x","click")',))
        db.commit()
    finally:
        db.close()
    return dst


def test_generated_thresholds_load_back_and_the_run_passes_them(real_run, tmp_path):
    """--write-thresholds quotes every key: ``ss.3`` is one sea state, not a table 3 in ss."""
    t = tmp_path / "t.toml"
    r = run(["check", str(real_run), "--write-thresholds", str(t)], tmp_path)
    assert r.returncode == 0, r.stderr
    data = tomllib.loads(t.read_text())
    assert set(data) == {"simple-pd", "hover-pad"}
    assert set(data["simple-pd"]["conditions"]) == {"ss4", "ss.3"}
    r = run(["check", str(real_run), "--thresholds", str(t)], tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.parametrize("path", sorted((ROOT / "thresholds").glob("*.toml")), ids=lambda p: p.name)
def test_shipped_threshold_files_load(path):
    data = tomllib.loads(path.read_text())
    assert data and all(is_controller_id(k) or "@" in k for k in data)


def test_a_hostile_run_directory_end_to_end(real_run, tmp_path):
    """The run renamed to hostile ids: its generated threshold file reads back and passes;
    --format github writes one annotation per check and none forged; JUnit parses; the
    text table, the Markdown, CSV and compare carry no control character and no split row."""
    bad = _hostile_copy(real_run, tmp_path / "bad", EVIL)
    t = tmp_path / "t.toml"
    assert run(["check", str(bad), "--write-thresholds", str(t)], tmp_path).returncode == 0
    data = tomllib.loads(t.read_text())
    assert set(data) == {EVIL["simple-pd"], EVIL["hover-pad"]}
    assert set(data[EVIL["simple-pd"]]["conditions"]) == {EVIL["ss4"], "ss.3"}

    junit = tmp_path / "j.xml"
    r = run(["check", str(bad), "--thresholds", str(t), "--format", "github", "--junit", str(junit)], tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    checks = json.loads((bad / "check.json").read_text())["checks"]
    lines = r.stdout.splitlines()
    assert len(lines) == len(checks) and all(re.fullmatch(r"::notice title=[^:,]*::[^\r]*", x) for x in lines)
    cases = ET.parse(junit).getroot().findall("testsuite/testcase")
    assert len(cases) == len(checks)
    assert {c.get("classname") for c in cases} == {"dockbench.evil\n::error title=x::y", "dockbench.pd|x\\x1b[31m<b>`[red]"}

    r = run(["check", str(bad), "--thresholds", str(t)], tmp_path)
    assert r.returncode == 0 and len(r.stdout.splitlines()) == len(checks) + 2, r.stdout
    assert not raw_controls(r.stdout, allow="\n")

    r = run(["export", str(bad), "--format", "markdown"], tmp_path)
    assert r.returncode == 0, r.stderr
    rows = r.stdout.splitlines()
    assert len(rows) == 4 and all(len(_md_cells(row)) == 6 for row in rows), rows
    assert not raw_controls(r.stdout, allow="\n")

    r = run(["export", str(bad), "--format", "csv", "--output", str(tmp_path / "e.csv")], tmp_path)
    assert r.returncode == 0, r.stderr
    with open(tmp_path / "e.csv", newline="", encoding="utf-8") as f:
        table = list(csv.DictReader(f))
    assert len(table) == 4 and {row["controller"] for row in table} == {EVIL["simple-pd"], EVIL["hover-pad"]}
    assert {row["condition"] for row in table} == {"'" + EVIL["ss4"], "ss.3"}
    assert "'=HYPERLINK(\"http://e.x\",\"click\")" in {row["error"] for row in table}
    assert not any(row[k].startswith(FORMULA) for row in table for k in ("controller", "condition", "error"))

    r = run(["compare", str(bad), str(bad)], tmp_path)
    assert r.returncode == 0, r.stderr
    assert not raw_controls(r.stdout, allow="\n") and "evil\\n::error title=x::y" in r.stdout
    assert not any(line.startswith("::") for line in r.stdout.splitlines())


# -- every writer, fuzzed in this process ------------------------------------------------------
@pytest.fixture(scope="module")
def base(real_run):
    """The real run's summary, episode rows and self-comparison, renamed per example below."""
    from dockbench.reports.compare import compare_runs
    from dockbench.store import ResultStore

    class Base(types.SimpleNamespace):
        def __repr__(self):  # hypothesis shows the arguments of a failing example
            return "base"

    with ResultStore(real_run / "results.sqlite", readonly=True) as s:
        rows = s.episodes()
    return Base(summary=json.loads((real_run / "summary.json").read_text()), rows=rows,
                comparison=compare_runs(real_run, real_run))


def _renaming(ids: list[str], conds: list[str]) -> dict[str, str]:
    return {**dict(zip(["simple-pd", "hover-pad"], ids)), **dict(zip(["ss4", "ss.3"], conds))}


def _results(ids, conds, notes) -> list[CheckResult]:
    return [CheckResult(cid, cond, "success_rate", "min", 0.5, 0.7, [0.4, 0.9], False, verdict, note)
            for cid in ids for cond in [None, *conds] for verdict, note in (("pass", ""), ("fail", notes[0]))]


def _gh_unescape(text: str) -> str:
    """What GitHub's runner makes of escaped command data."""
    return text.replace("%0D", "\r").replace("%0A", "\n").replace("%3A", ":").replace("%2C", ",").replace("%25", "%")


@FUZZ
@given(ids=hostile_names(), conds=hostile_names(), notes=hostile_names(1))
def test_github_annotations_cannot_be_forged(ids, conds, notes):
    results = _results(ids, conds, notes)
    lines = format_github(results).split("\n")
    assert len(lines) == len(results)
    for line, r in zip(lines, results):
        m = re.fullmatch(r"::(error|notice) title=([^:,\r]*)::([^\r]*)", line)
        assert m and m.group(1) == ("error" if r.verdict == "fail" else "notice"), line
        assert not raw_controls(line)
        if r.controller.isprintable():
            assert _gh_unescape(m.group(3)).startswith(r.controller)


@FUZZ
@given(ids=hostile_names(), conds=hostile_names(), notes=hostile_names(1))
def test_the_check_table_is_one_line_per_result(ids, conds, notes):
    results = _results(ids, conds, notes)
    text = format_text(results)
    assert not raw_controls(text, allow="\n") and len(text.split("\n")) == len(results) + 2


@FUZZ
@given(ids=hostile_names(), conds=hostile_names(), notes=hostile_names(1))
def test_junit_parses_whatever_the_names(ids, conds, notes):
    results = _results(ids, conds, notes)
    with tempfile.TemporaryDirectory() as d:
        write_junit(results, Path(d) / "j.xml")
        cases = ET.parse(Path(d) / "j.xml").getroot().findall("testsuite/testcase")
    assert len(cases) == len(results)
    assert len([c for c in cases if c.find("failure") is not None]) == len(results) // 2
    for case, r in zip(cases, results):
        if not re.search("[^\t\n\r\u0020-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]", r.controller):
            assert case.get("classname") == f"dockbench.{r.controller}"  # what XML can carry, carried as it is


@FUZZ
@given(ids=hostile_names(2), conds=hostile_names(2), source=hostile)
def test_generated_thresholds_read_back_and_pass(base, ids, conds, source):
    summary = _sub(base.summary, _renaming(ids, conds))
    try:
        text = thresholds_toml(summary, source)
    except RunDirectoryError as exc:
        assert "lone surrogate" in str(exc) and any(re.search("[\ud800-\udfff]", n) for n in [*ids, *conds])
        return
    data = tomllib.loads(text)
    assert set(data) == set(summary["controllers"])
    for cid, table in data.items():
        assert set(table["conditions"]) == {c for c, g in summary["conditions"].items() if cid in g}
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "t.toml").write_text(text, encoding="utf-8")
        results = evaluate(summary, load_thresholds(Path(d) / "t.toml", summary))
    assert results and all(r.verdict == "pass" for r in results)


def _md_cells(row: str) -> list[str]:
    """A GitHub-flavoured Markdown table row's cells: split on each ``|`` not escaped by a
    backslash (a backslash escapes the next character, itself included)."""
    cells, cur, i = [], "", 0
    while i < len(row):
        if row[i] == "\\" and i + 1 < len(row):
            cur, i = cur + row[i:i + 2], i + 2
            continue
        if row[i] == "|":
            cells.append(cur)
            cur = ""
        else:
            cur += row[i]
        i += 1
    cells.append(cur)
    assert cells[0] == "" and cells[-1].strip() == "", row  # a row starts and ends with a pipe
    return cells[1:-1]


def _md_text(cell: str) -> str:
    """The text a cell renders: inline code as it is (but ``\\|``), else backslash escapes undone."""
    cell = cell.strip().removesuffix("*(privileged bound)*").strip()  # (an id may be blank: data)
    if len(cell) > 1 and cell.startswith("`") and cell.endswith("`"):
        return cell[1:-1].replace("\\|", "|")
    return re.sub(r"\\(.)", r"\1", cell)


@FUZZ
@given(ids=hostile_names(2), privileged=st.lists(st.booleans(), min_size=2, max_size=2))
def test_markdown_rows_keep_their_cells(base, ids, privileged):
    summary = _sub(base.summary, _renaming(ids, []))
    for flag, g in zip(privileged, summary["controllers"].values()):
        g["privileged"] = flag
    rows = leaderboard_markdown(summary).rstrip("\n").split("\n")
    assert len(rows) == 2 + len(summary["controllers"])
    assert not raw_controls("".join(rows))
    names = []
    for row in rows:
        cells = _md_cells(row)
        assert len(cells) == 6, row
        names.append(_md_text(cells[0]))
    for cid in summary["controllers"]:
        if cid.isprintable():
            assert cid.strip() in [n.strip() for n in names[2:]]


@FUZZ
@given(texts=st.lists(hostile, min_size=4, max_size=4), negative=st.floats(-1e6, -1e-6))
def test_csv_cells_round_trip_and_run_no_formula(base, texts, negative):
    rows = [dict(r) for r in base.rows]
    for r, text in zip(rows, texts):
        r.update(controller=text, error=text, failure_reason=text, condition=text.upper())
        r["impact_velocity_mps"], r["steps"] = negative, -3
    parsed = list(csv.DictReader(io.StringIO(episodes_csv(rows), newline="")))
    assert len(parsed) == len(rows)
    for row, cells in zip(rows, parsed):
        for key, value in row.items():
            if isinstance(value, str):
                assert cells[key] == ("'" + value if value.startswith(FORMULA) else value)
            elif value is not None and not isinstance(value, bool):
                assert cells[key] == str(value)  # numbers, a negative one too, as they are
        assert not any(cells[k].startswith(FORMULA) for k, v in row.items() if isinstance(v, str))


def _rendered(renderable) -> str:
    from rich.console import Console

    out = io.StringIO()
    Console(file=out, width=4000, color_system=None, force_terminal=False, legacy_windows=False).print(renderable)
    return out.getvalue()


@FUZZ
@given(ids=hostile_names(2), suite=hostile)
def test_the_terminal_leaderboard_prints_names_as_text(base, ids, suite):
    from dockbench.progress import RunProgress, leaderboard_table

    summary = _sub(base.summary, _renaming(ids, []))
    summary["suite"] = suite
    text = _rendered(leaderboard_table(summary))
    assert not raw_controls(text, allow="\n")
    assert len(text.rstrip("\n").split("\n")) == len(summary["controllers"]) + 5  # title, 3 rules, head
    for cid in summary["controllers"]:
        if cid.isprintable():
            assert cid in text  # not read as rich markup
    live = RunProgress(len(ids), enabled=False)
    for cid in ids:
        live.update(types.SimpleNamespace(controller=cid, success=True, impact_velocity_mps=0.2,
                                          time_to_land_s=3.0, inference_us_p50=5.0))
    text = _rendered(live._render())
    assert not raw_controls(text, allow="\n") and len(text.rstrip("\n").split("\n")) == 2 + len(ids)


@FUZZ
@given(ids=hostile_names(2), conds=hostile_names(2), note=hostile, created=hostile)
def test_compare_output_is_one_line_per_row(base, ids, conds, note, created):
    from dockbench.reports.compare import format_comparison

    cmp = copy.copy(base.comparison)
    clean = format_comparison(cmp).split("\n")
    names = _renaming(ids, conds)
    cmp.rows = [{**r, "controller": names.get(r["controller"], r["controller"]),
                 "condition": names.get(r["condition"], r["condition"])} for r in cmp.rows]
    cmp.notes = [*cmp.notes, note]
    cmp.a = dataclasses.replace(cmp.a, manifest={**cmp.a.manifest, "created": created})
    text = format_comparison(cmp)
    assert not raw_controls(text, allow="\n") and len(text.split("\n")) == len(clean) + 1
