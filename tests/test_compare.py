"""`dockbench compare`: paired on the same suite and seed, unpaired with a note otherwise,
refusing different suites unless --unpaired; checked against hand-worked cases."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from scipy import stats as sps

from dockbench.cli import main
from dockbench.reports.compare import compare_runs
from dockbench.reports.synthetic import SyntheticController, make_synthetic_run
from dockbench.store import ResultStore

BASE = (SyntheticController("pid", 0.3, 5.0, 0.1), SyntheticController("lqr", 0.25, 5.0, 0.0))


def _softer(scale: float = 0.7):
    return tuple(dataclasses.replace(c, impact_scale_mps=c.impact_scale_mps * scale) if c.id == "pid" else c
                 for c in BASE)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("cmp")
    kw = {"suite": "smoke", "trajectories": 0, "summary": False}
    return {
        "a": make_synthetic_run(root / "a", controllers=BASE, episodes=20, **kw),
        "same": make_synthetic_run(root / "same", controllers=BASE, episodes=20, **kw),
        "softer": make_synthetic_run(root / "softer", controllers=_softer(), episodes=20, **kw),
        "short": make_synthetic_run(root / "short", controllers=_softer(), episodes=8, **kw),
        "seed": make_synthetic_run(root / "seed", controllers=BASE, episodes=20, seed=99, outcome_seed=3, **kw),
        "suite": make_synthetic_run(root / "suite", controllers=BASE, episodes=3, suite="offshore",
                                    trajectories=0, summary=False),
    }


def _row(cmp, cid, cond):
    return next(r for r in cmp.rows if r["controller"] == cid and r["condition"] == cond)


def _impacts(run_dir, cid, cond):
    with ResultStore(run_dir / "results.sqlite", readonly=True) as s:
        rows = [r for r in s.episodes(cid) if r["condition"] == cond]
    return {r["scenario"]: (r["impact_velocity_mps"] if r["landed"] else np.inf) for r in rows}


def test_identical_runs_show_no_difference(runs):
    cmp = compare_runs(runs["a"], runs["same"])
    assert cmp.paired
    for r in cmp.rows:
        assert r["impact_diff"] == 0.0 and r["impact_diff_ci95"] == [0.0, 0.0]
        assert r["impact_p"] == 1.0 and r["success_p"] == 1.0 and r["time_diff"] == 0.0


def test_paired_differences_match_a_hand_computation(runs):
    cmp = compare_runs(runs["a"], runs["softer"])
    assert cmp.paired and "Paired comparison: same suite 'smoke' and seed 7" in cmp.notes[0]
    a, b = _impacts(runs["a"], "pid", "ss5"), _impacts(runs["softer"], "pid", "ss5")
    assert sorted(a) == sorted(b) == list(range(20))
    landed = [k for k in a if np.isfinite(a[k])]
    # the same outcome draws with impacts scaled by 0.7: every difference is -0.3 v_A
    d = [b[k] - a[k] for k in landed]
    np.testing.assert_allclose(d, [-0.3 * a[k] for k in landed], rtol=1e-12)
    r = _row(cmp, "pid", "ss5")
    assert r["n_a"] == 20
    assert r["impact_diff"] == pytest.approx(float(np.median(d)))
    lo, hi = r["impact_diff_ci95"]
    assert lo <= r["impact_diff"] <= hi < 0
    # every landed pair differs in one direction; both-failed pairs (both +inf) tie and are
    # dropped before the test (so scipy uses the exact distribution); failures rank worst
    big = 1e9
    pairs = [(min(b[k], big), min(a[k], big)) for k in sorted(a)]
    pairs = [(x, y) for x, y in pairs if x != y]
    want = sps.wilcoxon([x for x, _ in pairs], [y for _, y in pairs]).pvalue
    assert r["impact_p"] == pytest.approx(want)
    n = len(pairs)
    assert want == pytest.approx(2 * 0.5**n)  # all n differences one way: exact two-sided p
    assert r["impact_holm_p"] >= r["impact_p"]
    assert _row(cmp, "lqr", "ss5")["impact_diff"] == 0.0  # lqr is the same in both runs


def test_holm_correction_over_all_rows(runs):
    cmp = compare_runs(runs["a"], runs["softer"])
    from dockbench import stats

    ps = [r["impact_p"] for r in cmp.rows]
    assert [r["impact_holm_p"] for r in cmp.rows] == pytest.approx(stats.holm(ps))
    assert {r["condition"] for r in cmp.rows} == {"ss3", "ss5", "all"}


def test_paired_on_common_scenarios_when_episode_counts_differ(runs):
    cmp = compare_runs(runs["a"], runs["short"])
    assert cmp.paired
    assert _row(cmp, "pid", "ss3")["n_a"] == 8 and _row(cmp, "pid", "all")["n_a"] == 16


def test_other_seed_is_unpaired_with_a_note(runs):
    cmp = compare_runs(runs["a"], runs["seed"])
    assert not cmp.paired
    assert cmp.notes[0] == ("Unpaired comparison: same suite 'smoke' but different seeds (7 vs 99), "
                            "so the scenarios differ.")
    r = _row(cmp, "lqr", "ss3")
    a = list(_impacts(runs["a"], "lqr", "ss3").values())
    b = list(_impacts(runs["seed"], "lqr", "ss3").values())
    assert r["n_a"] == r["n_b"] == 20
    assert r["impact_p"] == pytest.approx(sps.mannwhitneyu(b, a, alternative="two-sided").pvalue)
    assert r["impact_diff"] == pytest.approx(np.median(b) - np.median(a))


def test_cli_paired_text_table(runs, capsys):
    assert main(["compare", str(runs["a"]), str(runs["softer"])]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"A = {runs['a']}  (suite smoke, seed 7, 20 episodes")
    assert "p (Wilcoxon)" in out and "p (McNemar)" in out and "Holm p" in out
    assert re.search(r"^pid\s+ss5\s+20\s", out, re.M)
    assert "Differences are B − A" in out


def test_cli_refuses_different_suites_unless_unpaired(runs, capsys):
    assert main(["compare", str(runs["a"]), str(runs["suite"])]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("dockbench: error: the runs used different suites ('smoke' in ")
    assert "pass --unpaired" in err and "\n" not in err
    assert main(["compare", str(runs["a"]), str(runs["suite"]), "--unpaired"]) == 0
    out = capsys.readouterr().out
    assert "Unpaired comparison: the suites differ" in out and "p (Mann-Whitney)" in out
    assert re.search(r"^pid\s+ss5\s+20/3\s", out, re.M)  # sea states matched by name
    assert not re.search(r"^pid\s+ss2\s", out, re.M)


def test_cli_unpaired_flag_on_the_same_suite(runs, capsys):
    assert main(["compare", str(runs["a"]), str(runs["softer"]), "--unpaired"]) == 0
    assert "Unpaired comparison (--unpaired)" in capsys.readouterr().out


def test_cli_html_output_is_escaped(tmp_path, capsys):
    evil = "<script>alert(1)</script>"
    ctrl = (SyntheticController(evil, 0.3),)
    a = make_synthetic_run(tmp_path / "a", suite="smoke", episodes=3, trajectories=0, controllers=ctrl,
                           command=f"dockbench run {evil}")
    b = make_synthetic_run(tmp_path / "b", suite="smoke", episodes=3, trajectories=0, controllers=ctrl,
                           outcome_seed=5)
    out = tmp_path / "cmp.html"
    assert main(["compare", str(a), str(b), "--html", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    html = out.read_text()
    assert evil not in html and "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    assert html.count("<script") == 1 and "Comparison (paired)" in html


def test_cli_errors(runs, tmp_path, capsys):
    other = make_synthetic_run(tmp_path / "o", suite="smoke", episodes=2, trajectories=0,
                               controllers=(SyntheticController("mpc"),))
    assert main(["compare", str(runs["a"]), str(other)]) == 2
    assert "no controller is in both runs" in capsys.readouterr().err
    assert main(["compare", str(runs["a"]), str(tmp_path / "missing")]) == 2
    assert "run directory not found" in capsys.readouterr().err
    assert main(["compare", str(runs["a"]), str(runs["same"]), "--html", str(tmp_path / "no" / "x.html")]) == 2
    assert "--html must name a file in an existing directory" in capsys.readouterr().err


def _episodes(impacts):
    """Rows of one sea state: a float lands at that impact velocity, None fails."""
    return [{"condition": "ss3", "scenario": i, "landed": v is not None, "success": v is not None,
             "impact_velocity_mps": v, "time_to_land_s": 5.0 if v is not None else None}
            for i, v in enumerate(impacts)]


@pytest.mark.parametrize("paired", [True, False])
def test_a_run_that_fails_more_is_not_shown_as_significantly_better(paired):
    """B fails 20 of 30 scenarios and lands 0.01 m/s softer on the rest: the test (failures
    rank worst) is significant, and its direction is 'worse' although the landed-only median
    difference is negative."""
    from dockbench.reports.compare import _cells, _paired_row, _unpaired_row

    a = _episodes([0.30] * 30)
    b = _episodes([0.29] * 10 + [None] * 20)
    r = (_paired_row if paired else _unpaired_row)(a, b, 0)
    assert r["impact_diff"] < 0 and r["impact_p"] < 0.05 and r["impact_direction"] == -1
    r.update(controller="pid", condition="ss3", impact_holm_p=r["impact_p"])
    tones = {c.tone for c in _cells(r, paired)} - {""}
    assert tones == {"bad"}
    # and the other way round: the run that fails less is the better one
    r = (_paired_row if paired else _unpaired_row)(b, a, 0)
    r.update(controller="pid", condition="ss3", impact_holm_p=r["impact_p"])
    assert r["impact_direction"] == 1 and {c.tone for c in _cells(r, paired)} - {""} == {"good"}


def test_report_paired_table_takes_its_direction_from_poi():
    from dockbench.reports.content import _paired_rows

    res = {"pid": {"n": 30, "wilcoxon_p": 2.5e-4, "holm_p": 2.5e-4, "median_difference_mps": -0.01,
                   "median_difference_ci95": [-0.02, 0.0], "poi": 0.17, "poi_ci95": [0.1, 0.25]}}
    (row,) = _paired_rows(res, "all", ["pid"])
    assert {c.tone for c in row} - {""} == {"bad"}
    res["pid"]["poi"] = 0.83
    (row,) = _paired_rows(res, "all", ["pid"])
    assert {c.tone for c in row} - {""} == {"good"}


def test_the_direction_is_the_tests_own_when_poi_and_wins_disagree():
    """A lands 30/30 at 0.30 m/s; B lands 16 at 0.29 and fails 14. B wins more scenarios and
    its PoI is above 1/2, but the signed-rank test is significant because of B's failures:
    B is the worse one."""
    from dockbench import stats
    from dockbench.reports.compare import _cells, _paired_row
    from dockbench.reports.content import _paired_rows

    a = _episodes([0.30] * 30)
    b = _episodes([0.29] * 16 + [None] * 14)
    r = _paired_row(a, b, 0)
    assert r["impact_p"] < 0.05 and r["impact_direction"] == -1
    r.update(controller="pid", condition="ss3", impact_holm_p=r["impact_p"])
    assert {c.tone for c in _cells(r, True)} - {""} == {"bad"}
    va = [0.30] * 30
    vb = [0.29] * 16 + [float("inf")] * 14
    assert stats.paired_direction(vb, va) == -1 and stats.paired_direction(va, vb) == 1
    assert stats.paired_direction(va, va) == 0
    res = {"pid": {"n": 30, "wilcoxon_p": 0.04, "holm_p": 0.04, "direction": -1, "poi": 0.53,
                   "median_difference_mps": -0.01}}
    (row,) = _paired_rows(res, "all", ["pid"])
    assert {c.tone for c in row} - {""} == {"bad"}


def test_a_sea_states_paired_row_is_coloured_by_the_tests_direction():
    """Softer on 45 of 50 scenarios by 1 cm, harder on 5 by 1 m/s: the signed-rank test finds
    the controller significantly softer, while the unpaired probability of improvement is
    below 1/2. The per-sea-state row must be coloured by the test (it used to fall back to
    the PoI and call the softer controller worse)."""
    from dockbench.reports.analysis import paired_row
    from dockbench.reports.content import _paired_rows

    b = list(np.random.default_rng(3).uniform(0.1, 0.5, 50))
    a = [x - 0.01 for x in b[:45]] + [x + 1.0 for x in b[45:]]
    row = paired_row(a, b, seed=0, cond="ss3", cid="pid", n_resamples=500)
    assert row["wilcoxon_p"] < 1e-3 and row["poi"] < 0.5 and row["direction"] == 1
    row["holm_p"] = row["wilcoxon_p"]
    (cells,) = _paired_rows({"pid": row}, "ss3", ["pid"])
    assert {c.tone for c in cells} - {""} == {"good"}


def test_holm_families_in_the_summary_and_the_report_leave_the_oracle_apart(tmp_path):
    from dockbench import stats
    from dockbench.reports import analysis
    from dockbench.reports.rundata import load_run

    ctrls = (SyntheticController("lqr", 0.3, 5.0, 0.0), SyntheticController("pid", 0.32, 5.0, 0.0),
             SyntheticController("mpc", 0.22, 5.0, 0.0),
             SyntheticController("oracle-mpc", 0.05, 5.0, 0.0, privileged=True, kind="oracle"))
    run = load_run(make_synthetic_run(tmp_path / "r", suite="smoke", episodes=10, trajectories=0,
                                      controllers=ctrls))
    assert run.summary["reference"] == "mpc"
    for res in [run.summary["paired"]["all"], *analysis.paired_by_condition(run, n_resamples=100).values()]:
        real = [c for c in ("lqr", "pid") if c in res]
        assert [res[c]["holm_p"] for c in real] == pytest.approx(stats.holm([res[c]["wilcoxon_p"] for c in real]))
        assert res["oracle-mpc"]["holm_p"] == pytest.approx(res["oracle-mpc"]["wilcoxon_p"])


def test_an_unpaired_median_difference_gets_a_bootstrap_interval_only_from_20_values_a_side():
    from dockbench.reports.compare import _median_diff_ci

    rng = np.random.default_rng(0)
    a, b = list(rng.gamma(4, 0.06, 25)), list(rng.gamma(4, 0.05, 25))
    point, ci = _median_diff_ci(a[:5], b[:5], seed=0)
    assert point == pytest.approx(np.median(b[:5]) - np.median(a[:5])) and ci is None
    point, ci = _median_diff_ci(a, b, seed=0)
    assert ci[0] <= point <= ci[1]
