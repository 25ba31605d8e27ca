"""``dockbench compare DIR_A DIR_B``: the same controllers in two runs, per sea state.

Owns: deciding whether two runs can be paired (same suite and seed: every scenario index is
the same scenario, so each controller's episodes pair up; the episode counts may differ),
the per-(controller, sea state) differences B − A with 95 % CIs and p-values, the text table
and the HTML page. Three cases:

- same suite and seed -> **paired**: Wilcoxon signed-rank on impact velocity (failures rank
  worst), exact McNemar on success, median of per-scenario differences with an order-statistic CI;
- same suite, other seed (or ``--unpaired``) -> **unpaired**, said in a note: Mann-Whitney U,
  Fisher's exact test, difference of medians with a two-sample bootstrap CI;
- different suites -> refused (``ConfigError``, exit 2) unless ``--unpaired``; then sea
  states are matched by name.

p-values are Holm-corrected over every (controller, sea state) row of the table. Does not
own: the statistics' implementations (``dockbench.stats``, SciPy) or reading runs
(``rundata``).
"""

from __future__ import annotations

import json
import math
import zlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dockbench.errors import ConfigError
from dockbench.escape import terminal
from dockbench.reports.analysis import impact_values
from dockbench.reports.rundata import RunData, episode_key, load_run

__all__ = ["Comparison", "compare_runs", "format_comparison", "comparison_document", "pairing_mode"]

POOLED = "all"


@dataclass
class Comparison:
    a: RunData
    b: RunData
    paired: bool
    notes: list[str]
    rows: list[dict[str, Any]] = field(default_factory=list)
    only_a: list[str] = field(default_factory=list)
    only_b: list[str] = field(default_factory=list)


def _scenario_suite(suite: dict[str, Any], *, drop_seed: bool = False) -> dict[str, Any]:
    """The parts of a resolved suite that decide its scenarios (not the episode count or source)."""
    d = json.loads(json.dumps({k: v for k, v in suite.items() if k != "source"}))
    d.get("suite", {}).pop("episodes", None)
    if drop_seed:
        d.get("suite", {}).pop("seed", None)
    return d


def _differences(x: dict[str, Any], y: dict[str, Any], prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(x) | set(y)):
        if x.get(k) == y.get(k):
            continue
        if isinstance(x.get(k), dict) and isinstance(y.get(k), dict):
            out += _differences(x[k], y[k], f"{prefix}{k}.")
        else:
            out.append(f"{prefix}{k}")
    return out


def _facts_agree(a: RunData, b: RunData) -> bool:
    """The stored scenario facts of common scenarios match (else the generator changed)."""
    fa = {(s["condition"], int(s["scenario"])): s for s in a.scenarios}
    for s in b.scenarios:
        other = fa.get((s["condition"], int(s["scenario"])))
        if other is None:
            continue
        for k in ("hs_m", "tp_s", "gamma", "mass_kg", "drag_coeff", "h0_m", "deck_sigma_m"):
            x, y = other.get(k), s.get(k)
            if x is None or y is None:
                continue
            if not math.isclose(float(x), float(y), rel_tol=1e-9, abs_tol=1e-12):
                return False
    return True


def pairing_mode(a: RunData, b: RunData, *, unpaired: bool = False) -> tuple[bool, list[str]]:
    """(paired?, notes). Raises ``ConfigError`` for different suites without ``unpaired``."""
    sa, sb = a.suite, b.suite
    na, nb = a.suite_name, b.suite_name
    same = _scenario_suite(sa) == _scenario_suite(sb)
    same_but_seed = _scenario_suite(sa, drop_seed=True) == _scenario_suite(sb, drop_seed=True)
    if not same and not same_but_seed:
        diff = _differences(_scenario_suite(sa), _scenario_suite(sb))
        shown = ", ".join(diff[:6]) + (f" and {len(diff) - 6} more" if len(diff) > 6 else "")
        if not unpaired:
            raise ConfigError(
                f"the runs used different suites ({na!r} in {a.run_dir}, {nb!r} in {b.run_dir}; "
                f"differing: {shown}): their scenarios are not the same, so they cannot be paired; "
                "pass --unpaired to compare them unpaired (sea states matched by name)")
        return False, [f"Unpaired comparison: the suites differ ({shown}); sea states are matched "
                       "by name and the episodes are independent samples."]
    if unpaired:
        return False, ["Unpaired comparison (--unpaired): episodes treated as independent samples."]
    if not same:
        return False, [f"Unpaired comparison: same suite {na!r} but different seeds "
                       f"({sa['suite'].get('seed')} vs {sb['suite'].get('seed')}), so the scenarios differ."]
    if not _facts_agree(a, b):
        return False, ["Unpaired comparison: same suite and seed, but the stored scenario facts differ "
                       "(the runs were made by dockbench versions that generate scenarios differently)."]
    return True, [f"Paired comparison: same suite {na!r} and seed {sa['suite'].get('seed')}, so scenario "
                  "i is the same scenario in both runs; only scenarios both runs completed are used."]


def _seed(*parts: str) -> int:
    return zlib.crc32("/".join(parts).encode()) % (2**32)


def _finite(v: list[float]) -> list[float]:
    return [x for x in v if math.isfinite(x)]


def _times(rows: list[dict[str, Any]]) -> list[float]:
    return [r["time_to_land_s"] if r.get("landed") and r.get("time_to_land_s") is not None else math.inf
            for r in rows]


def _paired_row(ra: list[dict], rb: list[dict], seed: int) -> dict[str, Any]:
    from scipy import stats as sps

    from dockbench import stats

    ma = {episode_key(r): r for r in ra}
    mb = {episode_key(r): r for r in rb}
    keys = sorted(set(ma) & set(mb))
    pa, pb = [ma[k] for k in keys], [mb[k] for k in keys]
    va, vb = impact_values(pa), impact_values(pb)
    _, p, _ = stats.paired_wilcoxon(vb, va) if keys else (0.0, math.nan, 0)
    dv = [y - x for x, y in zip(va, vb) if math.isfinite(x) and math.isfinite(y)]
    ta, tb = _times(pa), _times(pb)
    dt = [y - x for x, y in zip(ta, tb) if math.isfinite(x) and math.isfinite(y)]
    sa = [bool(r["success"]) for r in pa]
    sb = [bool(r["success"]) for r in pb]
    only_b = sum(1 for x, y in zip(sa, sb) if y and not x)
    only_a = sum(1 for x, y in zip(sa, sb) if x and not y)
    mcnemar = (sps.binomtest(min(only_a, only_b), only_a + only_b, 0.5).pvalue
               if only_a + only_b else 1.0) if keys else math.nan
    di = stats.describe(dv, seed=seed, n_resamples=1000)
    dtt = stats.describe(dt, seed=seed + 1, n_resamples=1000)
    direction = stats.paired_direction(vb, va) if keys else 0  # +1: B softer, by the test's signed ranks
    return {"n_a": len(keys), "n_b": len(keys), "impact_direction": direction,
            "success_a": float(np.mean(sa)) if sa else None, "success_b": float(np.mean(sb)) if sb else None,
            "success_p": float(mcnemar),
            "impact_a": _median(va), "impact_b": _median(vb),
            "impact_diff": di["median"], "impact_diff_ci95": di["median_ci95"], "impact_p": p,
            "time_diff": dtt["median"], "time_diff_ci95": dtt["median_ci95"]}


def _median(v: list[float]) -> float | None:
    f = _finite(v)
    return float(np.median(f)) if f else None


def _median_diff_ci(a: list[float], b: list[float], seed: int) -> tuple[float | None, list[float] | None]:
    """median(b) - median(a) with a two-sample percentile bootstrap 95 % CI (independent samples),
    from ``stats.BCA_MIN_N`` values on each side: below, a bootstrap interval covers well under
    95 % and none is given."""
    from scipy import stats as sps

    from dockbench import stats

    if not a or not b:
        return None, None
    point = float(np.median(b) - np.median(a))
    if min(len(a), len(b)) < stats.BCA_MIN_N:
        return point, None
    res = sps.bootstrap((np.asarray(b), np.asarray(a)),
                        lambda x, y, axis=-1: np.median(x, axis=axis) - np.median(y, axis=axis),
                        n_resamples=1000, method="percentile", vectorized=True,
                        rng=np.random.default_rng(seed))
    lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    return point, [min(lo, point), max(hi, point)]


def _unpaired_row(ra: list[dict], rb: list[dict], seed: int) -> dict[str, Any]:
    from scipy import stats as sps

    from dockbench import stats

    va, vb = impact_values(ra), impact_values(rb)
    pa, pb = (x.tolist() for x in stats.penalized(np.asarray(va, float), np.asarray(vb, float)))  # failures worst
    if pa and pb and len(set(pa + pb)) > 1:
        mw = sps.mannwhitneyu(pb, pa, alternative="two-sided")
        p = float(mw.pvalue)
        share = float(mw.statistic) / (len(pa) * len(pb))  # P(B > A) + P(B = A)/2: B worse
        direction = (share < 0.5) - (share > 0.5)
    else:
        p, direction = 1.0, 0
    sa, sb = sum(bool(r["success"]) for r in ra), sum(bool(r["success"]) for r in rb)
    fisher = float(sps.fisher_exact([[sa, len(ra) - sa], [sb, len(rb) - sb]]).pvalue) if ra and rb else math.nan
    di, di_ci = _median_diff_ci(_finite(va), _finite(vb), seed)
    dt, dt_ci = _median_diff_ci(_finite(_times(ra)), _finite(_times(rb)), seed + 1)
    return {"n_a": len(ra), "n_b": len(rb), "impact_direction": direction,
            "success_a": sa / len(ra) if ra else None,
            "success_b": sb / len(rb) if rb else None, "success_p": fisher,
            "impact_a": _median(va), "impact_b": _median(vb), "impact_diff": di, "impact_diff_ci95": di_ci,
            "impact_p": p, "time_diff": dt, "time_diff_ci95": dt_ci}


def compare_runs(dir_a, dir_b, *, unpaired: bool = False) -> Comparison:
    """Compare every controller both runs have, per common sea state and pooled."""
    from dockbench import stats

    a = load_run(dir_a, summary=False, trajectories=False)
    b = load_run(dir_b, summary=False, trajectories=False)
    paired, notes = pairing_mode(a, b, unpaired=unpaired)
    ids_a, ids_b = a.controller_ids, b.controller_ids
    common = [c for c in ids_a if c in ids_b]
    if not common:
        raise ConfigError(f"no controller is in both runs ({a.run_dir}: {', '.join(ids_a)}; "
                          f"{b.run_dir}: {', '.join(ids_b)}); compare runs of the same controllers")
    conds = [c for c in a.condition_names if c in b.condition_names]
    if not conds:
        raise ConfigError(f"the runs share no sea state ({', '.join(a.condition_names)} vs "
                          f"{', '.join(b.condition_names)})")
    cmp = Comparison(a, b, paired, notes, only_a=[c for c in ids_a if c not in ids_b],
                     only_b=[c for c in ids_b if c not in ids_a])
    row_fn = _paired_row if paired else _unpaired_row
    for cid in common:
        for cond in [*conds, POOLED] if len(conds) > 1 else conds:
            want = set(conds) if cond == POOLED else {cond}
            ra = [r for r in a.by_controller[cid] if r["condition"] in want]
            rb = [r for r in b.by_controller[cid] if r["condition"] in want]
            row = row_fn(ra, rb, _seed(cid, cond))
            cmp.rows.append({"controller": cid, "condition": cond, **row})
    ps = [r["impact_p"] for r in cmp.rows]
    valid = [i for i, p in enumerate(ps) if p is not None and math.isfinite(p)]
    for i, adj in zip(valid, stats.holm([ps[i] for i in valid]) if valid else []):
        cmp.rows[i]["impact_holm_p"] = adj
    if cmp.only_a or cmp.only_b:
        cmp.notes.append("Controllers in one run only (not compared): "
                         + "; ".join(x for x in (f"A: {', '.join(cmp.only_a)}" if cmp.only_a else "",
                                                 f"B: {', '.join(cmp.only_b)}" if cmp.only_b else "") if x))
    return cmp


# -- presentation -------------------------------------------------------------------------------
def _columns(paired: bool) -> list[str]:
    n = "n" if paired else "n A/B"
    return ["controller", "sea state", n, "success % A→B", "p (McNemar)" if paired else "p (Fisher)",
            "impact median m/s A→B", "Δ impact m/s [95% CI]", "p (Wilcoxon)" if paired else "p (Mann-Whitney)",
            "Holm p", "Δ time to land s [95% CI]"]


def _cells(r: dict[str, Any], paired: bool) -> list:
    from dockbench.reports.document import cell, fmt, fmt_ci, fmt_p

    def pct(v):
        return "–" if v is None else f"{100 * v:.1f}"

    holm = r.get("impact_holm_p")
    d = r.get("impact_diff")
    # the direction of the test's penalized comparison (failures worst), not the sign of the
    # landed-only median difference, which can favour the run that fails more often
    direction = r.get("impact_direction", 0)
    tone = "" if holm is None or holm >= 0.05 or not direction else ("good" if direction > 0 else "bad")
    return [cell(r["controller"], r["controller"]), cell(r["condition"], r["condition"]),
            cell(str(r["n_a"]) if paired else f"{r['n_a']}/{r['n_b']}", r["n_a"]),
            cell(f"{pct(r['success_a'])}→{pct(r['success_b'])}",
                 None if r["success_a"] is None or r["success_b"] is None else r["success_b"] - r["success_a"]),
            cell(fmt_p(r.get("success_p")), r.get("success_p")),
            cell(f"{fmt(r['impact_a'])}→{fmt(r['impact_b'])}", r["impact_b"]),
            cell(fmt_ci(d, r.get("impact_diff_ci95")), d, tone),
            cell(fmt_p(r.get("impact_p")), r.get("impact_p")),
            cell(fmt_p(holm), holm, tone),
            cell(fmt_ci(r.get("time_diff"), r.get("time_diff_ci95"), 2), r.get("time_diff"))]


def _run_line(tag: str, run: RunData) -> str:
    s = run.suite.get("suite", {})
    return (f"{tag} = {run.run_dir}  (suite {s.get('name')}, seed {s.get('seed')}, "
            f"{s.get('episodes')} episodes per sea state, {run.manifest.get('created', '?')})")


_LEGEND = ("Differences are B − A: a negative Δ impact means B lands softer. Impact velocity: "
           "failures rank worst in the tests; medians and Δ over landed episodes. Holm: corrected over "
           "all rows. Intervals are 95 %: order statistics of the per-scenario differences (paired; "
           "from 6 differences on, – marking an end too few cannot give), a two-sample bootstrap "
           "(unpaired; from 20 values a side); without enough values only the point is shown.")


def format_comparison(cmp: Comparison) -> str:
    """The text table printed on stdout.

    Each cell and each line above the table goes through :func:`dockbench.escape.terminal`:
    the ids, sea states, paths and dates come from the two run directories, which are data.
    """
    cols = _columns(cmp.paired)
    body = [[terminal(c.text) for c in _cells(r, cmp.paired)] for r in cmp.rows]
    widths = [max(len(h), *(len(r[j]) for r in body)) for j, h in enumerate(cols)]
    lines = [terminal(line) for line in (_run_line("A", cmp.a), _run_line("B", cmp.b), *cmp.notes)] + [""]
    fmt_row = "  ".join(f"{{:<{w}}}" if j < 2 else f"{{:>{w}}}" for j, w in enumerate(widths))
    lines.append(fmt_row.format(*cols).rstrip())
    lines.append("  ".join("-" * w for w in widths))
    lines += [fmt_row.format(*r).rstrip() for r in body]
    lines += ["", _LEGEND]
    return "\n".join(lines) + "\n"


def comparison_document(cmp: Comparison, *, built: str = ""):
    from dockbench.reports.document import Document, KeyValues, Paragraph, Section, Table

    def facts(run: RunData) -> list[tuple[str, str]]:
        s = run.suite.get("suite", {})
        return [("directory", str(run.run_dir)), ("suite", str(s.get("name"))), ("seed", str(s.get("seed"))),
                ("episodes", str(s.get("episodes"))), ("created", str(run.manifest.get("created", "?"))),
                ("git revision", str(run.manifest.get("git_revision") or "unknown")),
                ("command", str(run.manifest.get("command", "?")))]

    mode = "paired" if cmp.paired else "unpaired"
    table = Table(_columns(cmp.paired), [(None, [_cells(r, cmp.paired) for r in cmp.rows])],
                  caption=_LEGEND, key="compare")
    sections = [
        Section("runs", "Runs", [Paragraph("Run A", "note"), KeyValues(facts(cmp.a)),
                                 Paragraph("Run B", "note"), KeyValues(facts(cmp.b))]),
        Section("comparison", f"Comparison ({mode})",
                [*(Paragraph(n, "warn" if not cmp.paired else "note") for n in cmp.notes), table]),
    ]
    return Document(title=f"dockbench compare — {cmp.a.suite_name} vs {cmp.b.suite_name}",
                    subtitle=f"{len({r['controller'] for r in cmp.rows})} controllers, {mode}",
                    sections=sections, built=built,
                    footer=f"by `dockbench compare {cmp.a.run_dir} {cmp.b.run_dir}`")
