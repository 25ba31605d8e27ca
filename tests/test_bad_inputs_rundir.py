"""Damaged run directories: every reader meets the damage with exit 2 and one line naming the file.

One small real run is made per module (``finished_run`` of tests.test_bad_inputs); each case
copies it, damages one file with real JSON or SQLite edits, then runs every reader that reads
that file -- ``export`` (CSV and Markdown), ``compare``, ``check`` (thresholds and a baseline,
which reads the store too), ``report``, ``run --resume`` -- and each must exit 2 with one line
naming the file (and the key, table or column) and leave the directory as it was.
"""

from __future__ import annotations

import json
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from tests import test_bad_inputs
from tests.test_bad_inputs import ENV, UC, assert_clean_failure, snapshot
from tests.test_bad_inputs_limits import _cap_memory

finished_run = test_bad_inputs.finished_run  # its module-scoped run, a fixture here too


SEP = "\x1e--- exit status "
_DRIVER = f"""
import json, sys, traceback
from dockbench.cli import main
for args in json.loads(sys.argv[1]):
    try:
        status = main(args)
    except SystemExit as exc:
        status = exc.code
    except BaseException:
        traceback.print_exc()
        status = 1
    print("{SEP}%s" % status, file=sys.stderr, flush=True)
"""


def run_each(commands: list[list[str]], cwd) -> list[SimpleNamespace]:
    """Each command as ``dockbench.cli.main(args)`` (what ``python -m dockbench.cli`` calls), one
    after the other in one subprocess (the imports are paid once, not per reader): its exit
    status and its own stderr."""
    r = subprocess.run([sys.executable, "-c", _DRIVER, json.dumps(commands)], capture_output=True, text=True,
                       cwd=cwd, env=ENV, timeout=300, preexec_fn=_cap_memory)
    parts = r.stderr.split(SEP)
    assert len(parts) == len(commands) + 1 and r.returncode == 0, r.stderr[-3000:]
    out = []
    for i, part in enumerate(parts[1:]):
        status, _, _ = part.partition("\n")
        out.append(SimpleNamespace(returncode=int(status), stderr=parts[i].split("\n", 1)[-1] if i else parts[0],
                                   stdout=""))
    return out


def _json(name: str, edit):
    def damage(d: Path) -> None:
        doc = json.loads((d / name).read_text())
        edit(doc)
        (d / name).write_text(json.dumps(doc))
    return damage


def _text(name: str, text: str):
    def damage(d: Path) -> None:
        (d / name).write_text(text)
    return damage


def _replace(name: str, old: str, new: str):
    def damage(d: Path) -> None:
        text = (d / name).read_text()
        assert old in text
        (d / name).write_text(text.replace(old, new, 1))
    return damage


def _directory(name: str):
    def damage(d: Path) -> None:
        (d / name).unlink()
        (d / name).mkdir()
    return damage


def _sql(*statements: str):
    def damage(d: Path) -> None:
        db = sqlite3.connect(d / "results.sqlite")
        try:
            for s in statements:
                db.execute(s)
            db.commit()
        finally:
            db.close()
        for extra in ("results.sqlite-wal", "results.sqlite-shm"):
            (d / extra).unlink(missing_ok=True)
    return damage


def _renamed_suite(name: str):
    """The manifest's suite renamed, and the store's record of the suite following, so that
    only the suite schema (which --resume applies) can object; anywhere else a name is a
    string to show, escaped."""
    def damage(d: Path) -> None:
        _json("manifest.json", lambda m: m["suite"]["suite"].update(name=name))(d)
        from dockbench.rundir import suite_fingerprint

        fingerprint = suite_fingerprint(json.loads((d / "manifest.json").read_text())["suite"])
        _sql(f"UPDATE meta SET value = '{fingerprint}' WHERE key = 'suite'")(d)
    return damage


DEEP = "[" * 100_000 + "]" * 100_000

MANIFEST_CASES = [
    ("nested-100k-deep", _text("manifest.json", DEEP), "manifest.json nests lists or tables more than 64 levels deep"),
    ("int-5000-digits", _replace("manifest.json", '"seed": 7', '"seed": ' + "9" * 5000),
     "manifest.json is not valid JSON: Exceeds the limit (4300 digits) for integer string conversion"),
    ("a-directory", _directory("manifest.json"), "manifest.json is a directory, not a regular file"),
    ("nan", _replace("manifest.json", '"hs_m": 0.88', '"hs_m": NaN'), "manifest.json is not valid JSON: NaN"),
    ("no-target", _json("manifest.json", lambda m: m["controllers"][0].pop("target")),
     "manifest.json: 'controllers[0].target' is missing"),
    ("config-a-list", _json("manifest.json", lambda m: m["controllers"][0].update(config=[1])),
     "manifest.json: 'controllers[0].config' must be dict or null, got list"),
    ("seed-a-string", _json("manifest.json", lambda m: m["suite"]["suite"].update(seed="7")),
     "manifest.json: suite.suite.seed must be an integer, got str '7'"),
    ("no-hs", _json("manifest.json", lambda m: m["suite"]["conditions"][0].pop("hs_m")),
     "manifest.json: missing required key suite.conditions[0].hs_m"),
    ("hs-1e308", _json("manifest.json", lambda m: m["suite"]["conditions"][1].update(hs_m=1e308)),
     "manifest.json: suite.conditions[1].hs_m must be <= 20 m, got 1e+308"),
    ("description-20k", _json("manifest.json", lambda m: m["suite"]["suite"].update(description="x" * 20_000)),
     "manifest.json: suite.suite.description must be at most 1000 characters, got 20000"),
    ("platform-a-list", _json("manifest.json", lambda m: m.update(platform=[])),
     "manifest.json: 'platform' must be dict or null, got list"),
    ("trajectories-text", _json("manifest.json", lambda m: m.update(trajectories="3")),
     "manifest.json: 'trajectories' must be int or null, got str"),
]
STORE_CASES = [
    ("a-directory", _directory("results.sqlite"), "results.sqlite"),
    ("text-in-real", _sql("UPDATE episodes SET impact_velocity_mps = 'fast' WHERE rowid = 2"),
     "results.sqlite: table 'episodes' row 2 column 'impact_velocity_mps' holds text 'fast', not a valid REAL value"),
    ("text-in-integer", _sql("UPDATE episodes SET steps = 'many' WHERE rowid = 1"),
     "table 'episodes' row 1 column 'steps' holds text 'many', not a valid INTEGER value"),
    ("negative-scenario", _sql("UPDATE episodes SET scenario = -1 WHERE rowid = 4"),
     "table 'episodes' row 4 column 'scenario' holds integer -1"),
    ("success-7", _sql("UPDATE episodes SET success = 7 WHERE rowid = 3"),
     "table 'episodes' row 3 column 'success' holds integer 7"),
    ("schema-version-abc", _sql("UPDATE meta SET value = 'abc' WHERE key = 'schema_version'"),
     "results.sqlite: results schema version 'abc', this dockbench reads version 1"),
    ("dropped-episodes", _sql("DROP TABLE episodes"), "results.sqlite has no table 'episodes'"),
    ("dropped-column", _sql("ALTER TABLE scenarios DROP COLUMN hs_m"), "table 'scenarios' has no column 'hs_m'"),
    ("truncated-timings", _sql("UPDATE timings SET decision_us = substr(decision_us, 1, 5)"),
     "table 'timings' row 1 column 'decision_us' holds blob"),
    ("infinite-real", _sql("UPDATE scenarios SET tp_s = 9e999 WHERE rowid = 1"),
     "table 'scenarios' row 1 column 'tp_s' holds real inf, not a valid REAL value"),
]
READ_BY_ONE = [  # what one reader reads: the latencies (the summary), trajectories (the report), the suite
    ("manifest-suite-name", _renamed_suite("../up"), "manifest.json: suite.name must be", "resume"),
    ("nan-timings", _sql("UPDATE timings SET decision_us = x'0000c07f0000c07f'"),
     "table 'timings' row 1 column 'decision_us' holds a latency that is not a finite number", "resume"),
    ("trajectory-a-list", _sql("UPDATE trajectories SET data = '[1, 2]'"),
     "table 'trajectories' row 1 column 'data' is not a table of number series", "report"),
    ("trajectory-nested", _sql(f"UPDATE trajectories SET data = '{{\"t\": {'[' * 5000}{']' * 5000}}}'"),
     "table 'trajectories' row 1 column 'data' nests lists or tables more than 64 levels deep", "report"),
]
SUMMARY_CASES = [
    ("nested-100k-deep", _text("summary.json", DEEP), "summary.json nests lists or tables more than 64 levels deep"),
    ("int-5000-digits", _replace("summary.json", '"seed": 7', '"seed": ' + "9" * 5000),
     "summary.json is not valid JSON: Exceeds the limit (4300 digits)"),
    ("a-directory", _directory("summary.json"), "summary.json is a directory, not a regular file"),
    ("infinity", _replace("summary.json", '"success_rate": ', '"success_rate": 1e999, "x": '),
     "summary.json is not valid JSON: number 1e999 is out of the range of a float"),
    ("stats-a-list", _json("summary.json", lambda s: s["controllers"]["simple-pd"].update(impact_velocity=[1])),
     "controllers.simple-pd.impact_velocity is not a statistics table"),
    ("median-text", _json("summary.json", lambda s: s["conditions"]["ss3"]["simple-pd"]["time_to_land"]
                          .update(median="4.2")),
     "conditions.ss3.simple-pd.time_to_land.median must be a number or null, got str"),
    ("rate-above-1", _json("summary.json", lambda s: s["controllers"]["simple-pd"].update(success_rate=3)),
     "controllers.simple-pd.success_rate must be a rate in [0, 1], got int"),
    ("no-inference", _json("summary.json", lambda s: s["controllers"]["simple-pd"].pop("inference_us")),
     "controllers.simple-pd has no 'inference_us'"),
    ("no-suite", _json("summary.json", lambda s: s.pop("suite")), "the summary has no 'suite'"),
]


def _readers(copy: Path, base: Path, tmp: Path) -> dict[str, list[str]]:
    return {
        "export-csv": ["export", str(copy), "--output", str(tmp / "e.csv")],
        "export-markdown": ["export", str(copy), "--format", "markdown", "--output", str(tmp / "e.md")],
        "compare": ["compare", str(base), str(copy)],
        "check": ["check", str(copy), "--thresholds", str(tmp / "t.toml"), "--baseline", str(base)],
        "report": ["report", str(copy), "--format", "html"],
        "resume": ["run", "--out", str(copy), "--resume", "--controllers", f"{UC}:SimplePD", "--workers", "0",
                   "--no-report", "--no-progress"],
    }


READS = {  # which readers read which file
    "manifest.json": ("export-csv", "export-markdown", "compare", "check", "report", "resume"),
    "results.sqlite": ("export-csv", "compare", "check", "report", "resume"),
    "summary.json": ("export-markdown", "check"),
    "report": ("report",),
    "resume": ("resume",),
}


def _damaged(finished_run, tmp_path, damage):
    copy = tmp_path / "copy"
    shutil.copytree(finished_run, copy)
    (tmp_path / "t.toml").write_text("[simple-pd]\nsuccess_rate = { min = 0.1 }\n")
    damage(copy)
    return copy


def _every_reader_fails(finished_run, tmp_path, damage, message, part):
    copy = _damaged(finished_run, tmp_path, damage)
    before = snapshot(copy)
    readers = _readers(copy, finished_run, tmp_path)
    for r in run_each([readers[n] for n in READS[part]], tmp_path):
        assert_clean_failure(r, message)
    assert snapshot(copy) == before  # no reader wrote anything (resume and check would)
    assert not (tmp_path / "e.csv").exists() and not (tmp_path / "e.md").exists()


@pytest.mark.parametrize("name,damage,message", MANIFEST_CASES, ids=[c[0] for c in MANIFEST_CASES])
def test_damaged_manifest(finished_run, tmp_path, name, damage, message):
    _every_reader_fails(finished_run, tmp_path, damage, message, "manifest.json")


@pytest.mark.parametrize("name,damage,message", STORE_CASES, ids=[c[0] for c in STORE_CASES])
def test_damaged_store(finished_run, tmp_path, name, damage, message):
    _every_reader_fails(finished_run, tmp_path, damage, message, "results.sqlite")


@pytest.mark.parametrize("name,damage,message,reader", READ_BY_ONE, ids=[c[0] for c in READ_BY_ONE])
def test_damaged_records_read_by_one_reader(finished_run, tmp_path, name, damage, message, reader):
    _every_reader_fails(finished_run, tmp_path, damage, message, reader)


@pytest.mark.parametrize("name,damage,message", SUMMARY_CASES, ids=[c[0] for c in SUMMARY_CASES])
def test_damaged_summary(finished_run, tmp_path, name, damage, message):
    """check and the Markdown export judge summary.json: exit 2. The report rebuilds a summary
    it cannot use from the store (its documented fallback) and says why."""
    _every_reader_fails(finished_run, tmp_path, damage, message, "summary.json")
    copy = tmp_path / "copy"
    (r,) = run_each([["report", str(copy), "--format", "html"]], tmp_path)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert "rebuilt from results.sqlite (summary.json" in (copy / "report.html").read_text()


def test_damaged_check_json_is_a_warning_in_the_report(finished_run, tmp_path):
    """check.json is the report's optional extra: nested 100k deep, it is a warning in the
    report, not a traceback."""
    copy = _damaged(finished_run, tmp_path, _text("check.json", DEEP))
    (r,) = run_each([["report", str(copy), "--format", "html"]], tmp_path)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert "check.json nests lists or tables more than 64 levels deep" in (copy / "report.html").read_text()


def test_the_copy_is_readable_before_damage(finished_run, tmp_path):
    """Every reader above succeeds on the undamaged copy: what fails is the damage."""
    copy = _damaged(finished_run, tmp_path, lambda d: None)
    readers = _readers(copy, finished_run, tmp_path)
    names = ("export-csv", "export-markdown", "compare", "check", "report", "resume")
    for name, r in zip(names, run_each([readers[n] for n in names], tmp_path)):
        assert r.returncode == 0 and "Traceback" not in r.stderr, (name, r.stderr)
