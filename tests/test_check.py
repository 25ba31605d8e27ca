"""`dockbench check`: pass, fail and bad input end to end; JUnit parsed by a real XML parser;
a deliberately degraded controller fails the gate."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

ROOT = Path(__file__).resolve().parents[1]
UC = "tests.fixtures.user_controllers"
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def cli(*args, cwd=None):
    """Run the CLI in this process (fast); returns an object like CompletedProcess."""
    import contextlib
    import io
    import types

    from dockbench.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exc:  # argparse usage errors
            code = exc.code
    return types.SimpleNamespace(returncode=code, stdout=out.getvalue(), stderr=err.getvalue())


def cli_subprocess(*args):
    return subprocess.run([sys.executable, "-m", "dockbench.cli", *args], capture_output=True,
                          text=True, env=ENV, timeout=300)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("check")
    good, bad = base / "good", base / "bad"
    for out, ctrl in ((good, "SimplePD"), (bad, "Degraded")):
        r = cli("run", "--suite", "smoke", "--controllers", f"{UC}:{ctrl}", "--out", str(out),
                "--workers", "1", "--no-report", "--episodes", "6")
        assert r.returncode == 0, r.stderr
    return good, bad


def thresholds(tmp_path, text, name="t.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


GATE = """
[{cid}]
success_rate = {{ min = {succ} }}
"impact_velocity.median" = {{ max = {med} }}
"inference_us.p99" = {{ max = 5000 }}

[{cid}.conditions.ss3]
success_rate = {{ min = 0.5 }}
"""


def test_passing_gate_exits_0_and_writes_junit_and_check_json(runs, tmp_path):
    good, _ = runs
    summary = json.loads((good / "summary.json").read_text())
    med = summary["controllers"]["simple-pd"]["impact_velocity"]["median"]
    succ = summary["controllers"]["simple-pd"]["success_rate"]
    t = thresholds(tmp_path, GATE.format(cid="simple-pd", succ=succ, med=med * 1.05))
    junit = tmp_path / "j.xml"
    r = cli_subprocess("check", str(good), "--thresholds", str(t), "--junit", str(junit))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "4 passed, 0 failed" in r.stdout
    root = ET.parse(junit).getroot()
    cases = root.findall(".//testcase")
    assert len(cases) == 4 and not root.findall(".//failure")
    doc = json.loads((good / "check.json").read_text())
    assert doc["passed"] is True and len(doc["checks"]) == 4


def test_degraded_controller_fails_the_gate(runs, tmp_path):
    good, bad = runs
    summary = json.loads((good / "summary.json").read_text())
    g = summary["controllers"]["simple-pd"]
    # the gate a user would commit for their controller, from a good run: a little slack
    t = thresholds(tmp_path, GATE.format(cid="degraded-pd", succ=g["success_rate"] * 0.9,
                                         med=g["impact_velocity"]["median"] * 1.1))
    junit = tmp_path / "j.xml"
    r = cli_subprocess("check", str(bad), "--thresholds", str(t), "--junit", str(junit))
    assert r.returncode == 1, r.stdout
    assert r.stdout.splitlines()[1].startswith("FAIL")  # failures first
    failures = ET.parse(junit).getroot().findall(".//testcase/failure")
    assert failures and any("impact_velocity.median" in f.get("message") for f in failures)


def test_baseline_regression_is_caught(runs, tmp_path):
    good, bad = runs
    # Compare like for like: the degraded controller's run against the good run, renamed.
    r = cli("check", str(good), "--baseline", str(good), "--tolerance", "0%")
    assert r.returncode == 0
    r = cli("check", str(bad), "--baseline", str(good))
    assert r.returncode == 2 and "no controller in common" in r.stderr


def test_use_ci_judges_the_pessimistic_end(runs, tmp_path):
    good, _ = runs
    s = json.loads((good / "summary.json").read_text())["controllers"]["simple-pd"]["impact_velocity"]
    bound = (s["median"] + s["median_ci95"][1]) / 2  # between the point and the CI's upper end
    t = thresholds(tmp_path, f'[simple-pd]\n"impact_velocity.median" = {{ max = {bound} }}\n')
    assert cli("check", str(good), "--thresholds", str(t)).returncode == 0
    assert cli("check", str(good), "--thresholds", str(t), "--use-ci").returncode == 1
    t2 = thresholds(tmp_path, f'[simple-pd]\n"impact_velocity.median" = {{ max = {bound}, use_ci = true }}\n', "t2.toml")
    assert cli("check", str(good), "--thresholds", str(t2)).returncode == 1


def test_github_format(runs, tmp_path):
    good, _ = runs
    t = thresholds(tmp_path, '[simple-pd]\n"impact_velocity.median" = { max = 0.001 }\n')
    r = cli("check", str(good), "--thresholds", str(t), "--format", "github")
    assert r.returncode == 1
    assert r.stdout.startswith("::error title=dockbench check fail::simple-pd impact_velocity.median max 0.001")


def _check_json(run):
    """The run's check.json bytes, or None: a refused check must leave it as it was."""
    p = run / "check.json"
    return p.read_bytes() if p.exists() else None


@pytest.mark.parametrize("text,message", [
    ("[simple-pdd]\nsuccess_rate = { min = 0.5 }\n",
     "controller 'simple-pdd' is not in this run; the run has simple-pd (did you mean 'simple-pd'?)"),
    ("[simple-pd]\nsucess_rate = { min = 0.5 }\n", "unknown metric 'sucess_rate' in [simple-pd]"),
    ("[simple-pd]\nsuccess_rate = { minimum = 0.5 }\n", "unknown key 'minimum' in [simple-pd].success_rate"),
    ("[simple-pd]\nsuccess_rate = { min = 'high' }\n", "[simple-pd].success_rate.min must be a finite number, got 'high'"),
    ("[simple-pd]\nsuccess_rate = 0.5\n", "[simple-pd].success_rate must be a table like { max = 0.4 }"),
    ("[simple-pd]\nsuccess_rate = { min = 1.9 }\n", "[simple-pd].success_rate.min must be in [0, 1] (the values "
     "success_rate can take), got 1.9"),
    ('[simple-pd]\n"impact_velocity.p95" = { max = -0.1 }\n', "impact_velocity.p95.max must be >= 0"),
    ('[simple-pd]\n"uav_velocity.median" = { max = -0.5 }\n', "uav_velocity.median.max must be >= 0"),
    ("[simple-pd.conditions.ss9]\nsuccess_rate = { min = 0.5 }\n", "unknown condition 'ss9' in [simple-pd.conditions]"),
    ("[simple-pd]\n\"inference_us.p99\" = { max = 1, use_ci = true }\n", "use_ci needs a metric with a 95 % CI"),
    ("[simple-pd\n", "is not valid TOML"),
    ("", "has no bounds"),
    ("[simple-pd]\n[simple-pd.conditions.ss3]\n", "[simple-pd.conditions.ss3] has no bounds"),
    ("[simple-pd]\n", "[simple-pd] has no bounds"),
    ("[simple-pd.condition.ss3]\nsuccess_rate = { min = 0.5 }\n", "[simple-pd].condition is not a metric; per sea "
     "state bounds go in [simple-pd.conditions.SEA_STATE] (did you mean 'conditions'?)"),
    ('[simple-pd]\n"impact_velocity.p95" = { min = 0.4 }\n', "[simple-pd].impact_velocity.p95 has only a min, "
     "but a lower impact_velocity.p95 is better, so no regression could fail it; write max = ..."),
    ("[simple-pd.conditions.ss3]\nsuccess_rate = { max = 0.9 }\n", "[simple-pd.conditions.ss3].success_rate has "
     "only a max, but a higher success_rate is better"),
])
def test_bad_threshold_files_exit_2(runs, tmp_path, text, message):
    good, _ = runs
    before = _check_json(good)
    t = thresholds(tmp_path, text)
    r = cli("check", str(good), "--thresholds", str(t))
    assert r.returncode == 2
    assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1
    after = _check_json(good)
    assert before == after


def test_bad_cli_input(runs, tmp_path):
    good, _ = runs
    assert "needs --thresholds FILE and/or --baseline DIR" in cli("check", str(good)).stderr
    r = cli("check", str(tmp_path), "--thresholds", "x.toml")
    assert r.returncode == 2 and "not a dockbench run directory" in r.stderr
    r = cli("check", str(good), "--baseline", str(good), "--tolerance", "ten")
    assert r.returncode == 2 and "--tolerance must be a fraction" in r.stderr
    r = cli("check", str(good), "--baseline", str(good), "--tolerance", "-5%")  # a value, not an option
    assert r.returncode == 2 and "--tolerance must be in [0, 1000%], got '-5%'" in r.stderr
    r = cli("check", str(good), "--baseline", str(good), "--tolerance", "")  # not the default
    assert r.returncode == 2 and "--tolerance must be a fraction" in r.stderr


def test_run_with_check_gates_in_one_command(tmp_path):
    t = thresholds(tmp_path, '[simple-pd]\n"impact_velocity.median" = { max = 0.001 }\n')
    r = cli("run", "--suite", "smoke", "--controllers", f"{UC}:SimplePD", "--episodes", "2",
            "--workers", "0", "--out", str(tmp_path / "r"), "--no-report", "--check", str(t))
    assert r.returncode == 1 and "FAIL" in r.stdout
    assert json.loads((tmp_path / "r" / "check.json").read_text())["passed"] is False


def test_written_thresholds_pass_their_run_and_catch_a_degraded_one(runs, tmp_path):
    good, bad = runs
    t = tmp_path / "gate.toml"
    assert cli("check", str(good), "--write-thresholds", str(t)).returncode == 0
    text = t.read_text()
    assert "[simple-pd]" in text and '"impact_velocity.p95"' in text and "[simple-pd.conditions.ss3]" in text
    assert cli("check", str(good), "--thresholds", str(t)).returncode == 0
    # the same gate, pointed at the degraded controller's run
    degraded = tmp_path / "degraded.toml"
    degraded.write_text(text.replace("simple-pd", "degraded-pd"))
    r = cli("check", str(bad), "--thresholds", str(degraded))
    assert r.returncode == 1 and "FAIL" in r.stdout


def _summary(**controllers):
    return {"controllers": {cid: {"episodes": 10, "success_rate": s, "impact_velocity": {"median": m, "p95": m},
                                  "time_to_land": {"median": 5.0}, "inference_us": {"p50": 10.0}}
                            for cid, (s, m) in controllers.items()}}


def test_baseline_compares_every_regression_metric_even_for_controllers_a_threshold_file_names():
    """A threshold file that gates only inference time must not switch off the baseline's
    success-rate comparison for that controller."""
    from dockbench.check import compare_to_baseline

    base, cur = _summary(lqr=(1.0, 0.2)), _summary(lqr=(0.5, 0.2))
    res = compare_to_baseline(cur, base, 0.1, metrics={"lqr": ["inference_us.p50"]})
    verdicts = {r.metric: r.verdict for r in res}
    assert verdicts["success_rate"] == "fail" and verdicts["impact_velocity.median"] == "pass"
    assert "inference_us.p50" in verdicts  # the file's extra metric is compared as well


def test_baseline_controller_missing_from_the_run_fails_the_gate():
    from dockbench.check import compare_to_baseline

    res = compare_to_baseline(_summary(pid=(1.0, 0.2)), _summary(pid=(1.0, 0.2), lqr=(1.0, 0.2)), 0.1)
    missing = [r for r in res if r.controller == "lqr"]
    assert [r.verdict for r in missing] == ["fail"] and "not in this run" in missing[0].note
    assert all(r.verdict == "pass" for r in res if r.controller == "pid")


@pytest.mark.parametrize("text,value", [("10%", 0.1), ("0.1", 0.1), ("1", 1.0), ("250%", 2.5), ("0", 0.0)])
def test_tolerance_forms(text, value):
    from dockbench.check import parse_tolerance

    assert parse_tolerance(text) == pytest.approx(value)


def test_a_bare_tolerance_above_one_is_refused_not_read_as_1000_percent(runs):
    good, _ = runs
    r = cli("check", str(good), "--baseline", str(good), "--tolerance", "10")
    assert r.returncode == 2 and "bare number is a fraction in [0, 1]" in r.stderr and "10%" in r.stderr
    r = cli("check", str(good), "--write-thresholds", "x.toml", "--margin", "5")
    assert r.returncode == 2 and r.stderr.startswith("dockbench: error: --margin")


def test_written_bounds_round_away_from_the_run(runs, tmp_path):
    """4-digit bounds are rounded down for a min and up for a max, so a run passes the file
    written from it even with no margin (2/3 must not become 0.6667)."""
    import shutil

    from dockbench.check import _round4

    assert _round4(2 / 3, "ROUND_FLOOR") == "0.6666" and _round4(2 / 3, "ROUND_CEILING") == "0.6667"
    assert float(_round4(0.123456, "ROUND_CEILING")) >= 0.123456
    good, _ = runs
    run = tmp_path / "third"
    shutil.copytree(good, run)
    doc = json.loads((run / "summary.json").read_text())
    for group in [*doc["controllers"].values(), *(g for c in doc["conditions"].values() for g in c.values())]:
        group["success_rate"] = 2 / 3
    (run / "summary.json").write_text(json.dumps(doc))
    t = tmp_path / "exact.toml"
    assert cli("check", str(run), "--write-thresholds", str(t), "--margin", "0%").returncode == 0
    assert "min = 0.6666" in t.read_text()
    r = cli("check", str(run), "--thresholds", str(t))
    assert r.returncode == 0, r.stdout


def test_a_baseline_of_other_suite_settings_is_compared_with_a_note(runs, tmp_path):
    good, _ = runs
    other = tmp_path / "seed5"
    r = cli("run", "--suite", "smoke", "--controllers", f"{UC}:SimplePD", "--out", str(other), "--seed", "5",
            "--workers", "0", "--no-report", "--episodes", "6")
    assert r.returncode == 0, r.stderr
    r = cli("check", str(good), "--baseline", str(other), "--tolerance", "1000%", "--format", "json")
    notes = [c["note"] for c in json.loads(r.stdout)["checks"]]
    assert notes and all("baseline ran other suite settings" in n for n in notes)
    r = cli("check", str(good), "--baseline", str(good), "--format", "json")
    assert not any("other suite settings" in c["note"] for c in json.loads(r.stdout)["checks"])


def test_a_band_and_an_episode_count_are_bounds_in_either_direction(runs, tmp_path):
    good, _ = runs
    t = thresholds(tmp_path, '[simple-pd]\n"time_to_land.median" = { min = 0.0, max = 1000 }\n'
                             'episodes = { min = 1 }\n')
    r = cli("check", str(good), "--thresholds", str(t))
    assert r.returncode == 0 and "3 passed, 0 failed" in r.stdout, r.stdout + r.stderr


def test_the_baseline_gate_does_not_reward_failing_the_hard_scenarios():
    """Review finding: with the tolerance on the success rate itself, 19 new timeouts of 200
    (0.99 -> 0.905) passed a 10 % gate while the impact statistics, over landed episodes
    only, improved. Success is judged by its failure share, pooled and per sea state, and a
    drop must also be significant (so one new failure does not fail a clean baseline)."""
    from dockbench.check import compare_to_baseline

    def summary(rate, n=200, **conds):
        s = _summary(lqr=(rate, 0.2))
        s["controllers"]["lqr"]["episodes"] = n
        s["conditions"] = {c: {"lqr": {"success_rate": r, "episodes": m}} for c, (r, m) in conds.items()}
        return s

    def success(cur, base, tol, paired=None):
        return {r.condition: r for r in compare_to_baseline(cur, base, tol, paired=paired)
                if r.metric == "success_rate"}

    base, cur = summary(0.99), summary(0.905)
    cur["controllers"]["lqr"]["impact_velocity"] = {"median": 0.15, "p95": 0.15}
    verdicts = {r.metric: r.verdict for r in compare_to_baseline(cur, base, 0.1)}
    assert verdicts == {"success_rate": "fail", "impact_velocity.median": "pass", "impact_velocity.p95": "pass",
                        "time_to_land.median": "pass"}
    assert "Fisher mid-p" in success(cur, base, 0.1)[None].note
    # within the tolerance: a failure share of 0.1 may grow to 0.2 with 100 % (no rounding at the limit)
    assert success(summary(0.8), summary(0.9), 1.0)[None].verdict == "pass"
    assert success(summary(0.7), summary(0.9), 1.0)[None].verdict == "fail"  # 60 vs 20 failures of 200
    # beyond it but one failure of 200 where the baseline had none: not significant, passes, says so
    r = success(summary(0.995), summary(1.0), 0.5)[None]
    assert r.verdict == "pass" and "not significant" in r.note
    # paired outcomes: McNemar on the discordant scenarios (5 newly failed, none newly succeeded)
    paired = {"lqr": {"wilcoxon_p": 1.0, "success": {None: (5, 0)}}}
    r = success(summary(0.975), summary(1.0), 0.1, paired)[None]
    assert r.verdict == "fail" and "McNemar mid-p = 0.0156" in r.note
    paired["lqr"]["success"][None] = (3, 0)  # mid-p 0.0625
    assert success(summary(0.985), summary(1.0), 0.1, paired)[None].verdict == "pass"
    # review finding: a smoke sea state going from 4/4 to 0/4 (exact p 0.0625) must fail
    base, cur = summary(1.0, 8, ss3=(1.0, 4), ss5=(1.0, 4)), summary(0.5, 8, ss3=(1.0, 4), ss5=(0.0, 4))
    paired = {"lqr": {"wilcoxon_p": 1.0, "success": {None: (4, 0), "ss3": (0, 0), "ss5": (4, 0)}}}
    got = {c: r.verdict for c, r in success(cur, base, 0.1, paired).items()}
    assert got == {None: "fail", "ss3": "pass", "ss5": "fail"}
    assert {c: r.verdict for c, r in success(cur, base, 0.1).items()} == got  # Fisher agrees
    # per sea state: a significant drop in one sea state fails there even when the pooled share passes
    base, cur = summary(0.9, ss2=(0.8, 100), ss5=(1.0, 100)), summary(0.9, ss2=(0.9, 100), ss5=(0.9, 100))
    assert {c: r.verdict for c, r in success(cur, base, 0.1).items()} == {None: "pass", "ss2": "pass", "ss5": "fail"}
    # a sea state of the baseline that the run lacks fails
    lost = [r for r in compare_to_baseline(summary(0.9, ss2=(0.9, 100)), base, 0.1) if r.condition == "ss5"]
    assert [(r.metric, r.verdict) for r in lost] == [("episodes", "fail")] and "not in this run" in lost[0].note


def test_a_p95_without_an_upper_end_fails_an_explicit_use_ci_and_is_judged_on_its_point_under_use_ci():
    """Fewer than 72 landings cannot bound a p95 from above (order statistics): a bound that
    asks for that end fails and says why, rather than judging a collapsed or bootstrap end."""
    from dockbench.check import Bound, _ci_in, evaluate

    summary = {"controllers": {"lqr": {"impact_velocity": {"p95": 0.3, "p95_ci95": [0.2, None]}}},
               "conditions": {}}
    (r,) = evaluate(summary, [Bound("lqr", None, "impact_velocity.p95", "max", 0.5, use_ci=True)])
    assert r.verdict == "fail" and "no upper end" in r.note
    assert not _ci_in(summary, Bound("lqr", None, "impact_velocity.p95", "max", 0.5))
    assert _ci_in(summary, Bound("lqr", None, "impact_velocity.p95", "min", 0.1))
    (r,) = evaluate(summary, [Bound("lqr", None, "impact_velocity.p95", "min", 0.1, use_ci=True)])
    assert r.verdict == "pass"


def test_a_missing_latency_value_is_not_blamed_on_landings():
    from dockbench.check import Bound, evaluate

    summary = {"controllers": {}, "conditions": {"ss3": {"lqr": {"inference_us": {"p99": None},
                                                                 "impact_velocity": {"median": None}}}}}
    lat, imp = evaluate(summary, [Bound("lqr", "ss3", "inference_us.p99", "max", 100.0),
                                  Bound("lqr", "ss3", "impact_velocity.median", "max", 0.4)])
    assert lat.verdict == imp.verdict == "fail"
    assert "no latency measurement" in lat.note and "no episode landed" in imp.note


@pytest.mark.parametrize("args,message", [
    (["--write-thresholds", "T", "--use-ci"], "leave out --use-ci"),
    (["--write-thresholds", "T", "--format", "json"], "leave out --format"),
    (["--write-thresholds", "T", "--tolerance", "5%"], "leave out --tolerance"),
    (["--write-thresholds", "T", "--compare-latency"], "leave out --compare-latency"),
    (["--thresholds", "T", "--compare-latency"], "--compare-latency compares decision times with --baseline"),
    (["--thresholds", "T", "--margin", "10%"], "--margin is the slack of --write-thresholds"),
    (["--thresholds", "T", "--tolerance", "5%"], "--tolerance is the allowed regression against --baseline"),
    (["--write-thresholds", "T", "--thresholds", ""], "leave out --thresholds"),
])
def test_options_that_would_be_ignored_are_refused(runs, tmp_path, args, message):
    good, _ = runs
    t = thresholds(tmp_path, '[simple-pd]\nsuccess_rate = { min = 0.1 }\n')
    before = _check_json(good)
    r = cli("check", str(good), *[str(t) if a == "T" else a for a in args])
    assert r.returncode == 2 and message in r.stderr, r.stderr
    assert _check_json(good) == before
    assert t.read_text() == '[simple-pd]\nsuccess_rate = { min = 0.1 }\n'  # not overwritten


def test_a_summary_of_an_earlier_statistics_version_is_rebuilt_not_judged(runs, tmp_path):
    """An old summary.json carries bootstrap intervals; the gate judges today's statistics,
    rebuilt from the store, and says so. The report does the same."""
    import shutil

    good, _ = runs
    old = tmp_path / "old"
    shutil.copytree(good, old)
    doc = json.loads((old / "summary.json").read_text())
    del doc["statistics"]
    doc["controllers"]["simple-pd"]["impact_velocity"]["median_ci95"] = [0.0, 0.0]  # what the old file says
    (old / "summary.json").write_text(json.dumps(doc))
    t = thresholds(tmp_path, '[simple-pd]\n"impact_velocity.median" = { max = 0.001, use_ci = true }\n')
    r = cli("check", str(old), "--thresholds", str(t))
    assert r.returncode == 1 and "earlier version of the statistics" in r.stderr, r.stdout + r.stderr
    from dockbench.reports.rundata import load_run

    run = load_run(old)
    assert "earlier version of the statistics" in run.summary_source
    assert run.summary["controllers"]["simple-pd"]["impact_velocity"]["median_ci95"] != [0.0, 0.0]


def test_written_latency_bounds_gate_the_median_and_suggest_the_tail(runs, tmp_path):
    """The median decision is gated at 10x but never below 100 us; the pooled p99, which a
    couple of stalls move ~20x on a loaded VM, is only suggested (commented out) at 10x but
    never below 1 ms. The file the run passes still parses, and its p50 gate can fail."""
    import shutil

    from dockbench.check import check_run, suggest_thresholds

    good, _ = runs
    run = tmp_path / "latency"
    shutil.copytree(good, run)
    doc = json.loads((run / "summary.json").read_text())
    (cid,) = doc["controllers"]
    for (p50, p99), (b50, b99) in (((40.0, 250.0), ("400", "2500")), ((6.1, 16.2), ("100", "1000"))):
        doc["controllers"][cid]["inference_us"].update(p50=p50, p99=p99)
        (run / "summary.json").write_text(json.dumps(doc))
        text = suggest_thresholds(run)
        assert f'"inference_us.p50" = {{ max = {b50} }}' in text
        assert f'# "inference_us.p99" = {{ max = {b99} }}' in text
        assert not any(line.startswith('"inference_us.p99"') for line in text.splitlines())
        (tmp_path / "t.toml").write_text(text)
        results, out = check_run(run, thresholds=str(tmp_path / "t.toml"))
        assert out["passed"] and any(r.metric == "inference_us.p50" for r in results)
    doc["controllers"][cid]["inference_us"]["p50"] = 101.0  # over the 100 us bound written above
    (run / "summary.json").write_text(json.dumps(doc))
    results, out = check_run(run, thresholds=str(tmp_path / "t.toml"))
    assert not out["passed"] and [r.metric for r in results if r.verdict == "fail"] == ["inference_us.p50"]


def test_a_threshold_files_median_bound_adds_no_baseline_comparison_unless_asked(runs, tmp_path):
    """Naming inference_us.p50 in a threshold file is an absolute bound; comparing decision
    times with the baseline (relative, noisy between runs) is --compare-latency's."""
    import shutil

    from dockbench.check import check_run

    good, _ = runs
    run = tmp_path / "slower"
    shutil.copytree(good, run)
    doc = json.loads((run / "summary.json").read_text())
    (cid,) = doc["controllers"]
    doc["controllers"][cid]["inference_us"]["p50"] *= 3.0  # 3x slower than the baseline, within 10x
    (run / "summary.json").write_text(json.dumps(doc))
    t = thresholds(tmp_path, f'[{cid}]\n"inference_us.p50" = {{ max = 1000000 }}\n')

    def latency(**kw):
        results, out = check_run(run, thresholds=str(t), baseline=str(good), **kw)
        return [(r.source, r.verdict) for r in results if r.metric == "inference_us.p50"], out["passed"]

    assert latency() == ([("thresholds", "pass")], True)
    assert latency(compare_latency=True) == ([("thresholds", "pass"), ("baseline", "fail")], False)
    r = cli("check", str(run), "--baseline", str(good), "--compare-latency")
    assert r.returncode == 1 and "inference_us.p50" in r.stdout, r.stdout + r.stderr
    assert cli("check", str(run), "--baseline", str(good)).returncode == 0
