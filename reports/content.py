"""What a run report says, section by section, as a :class:`~dockbench.reports.document.Document`.

Owns: the report's sections (header and sea states, leaderboard, per-sea-state tables,
failures, figures, paired comparisons, thresholds, training curves, provenance, how to
read it) and their wording. The HTML and PDF renderers draw this one document, so both carry
the same content. Does not own: statistics (``summary.json``, ``analysis``), drawing
(``plots``) or file formats.
"""

from __future__ import annotations

import json
from collections import Counter
from typing import Any

from dockbench.ranking import leaderboard_order
from dockbench.reports import analysis
from dockbench.reports.document import (
    Document,
    FigureBlock,
    KeyValues,
    Paragraph,
    Section,
    Table,
    cell,
    fmt,
    fmt_ci,
    fmt_p,
    fmt_pct_ci,
)
from dockbench.reports.rundata import RunData, episode_key

__all__ = ["build_document", "leaderboard_order", "LEADERBOARD_COLUMNS", "METRIC_NAMES"]

LEADERBOARD_COLUMNS = ["controller", "kind", "episodes", "success % [95% CI]",
                       "impact velocity median m/s [95% CI]", "impact velocity p95 m/s [95% CI]",
                       "time to land median s [95% CI]", "inference p50 µs", "inference p99 µs",
                       "failures"]
METRIC_NAMES = ("success rate", "impact velocity", "time to land", "inference")
"""Metric names every report mentions (the PDF test looks for each)."""


def _failures_text(g: dict[str, Any]) -> str:
    f = g.get("failures") or {}
    return ", ".join(f"{k} {v}" for k, v in f.items()) if f else "none"


def _metric_cells(g: dict[str, Any]) -> list:
    sr = g.get("success_rate")
    iv, tl = g.get("impact_velocity") or {}, g.get("time_to_land") or {}
    inf = g.get("inference_us") or {}
    return [
        cell(g.get("episodes"), g.get("episodes")),
        cell(fmt_pct_ci(sr, g.get("success_ci95")), sr),
        cell(fmt_ci(iv.get("median"), iv.get("median_ci95")), iv.get("median")),
        cell(fmt_ci(iv.get("p95"), iv.get("p95_ci95")), iv.get("p95")),
        cell(fmt_ci(tl.get("median"), tl.get("median_ci95"), 2), tl.get("median")),
        cell(fmt(inf.get("p50"), 1), inf.get("p50")),
        cell(fmt(inf.get("p99"), 1), inf.get("p99")),
        cell(_failures_text(g), sum((g.get("failures") or {}).values())),
    ]


def _ranking_table(run: RunData, groups: dict[str, dict[str, Any]], *, key: str, caption: str) -> Table:
    order = leaderboard_order(groups, run.controller_ids)
    ranked, bound = [], []
    for cid in order:
        row = [cell(cid, cid), cell(run.controller_meta(cid).get("kind", ""), run.controller_meta(cid).get("kind", "")),
               *_metric_cells(groups[cid])]
        (bound if groups[cid].get("privileged") else ranked).append(row)
    tgroups: list[tuple[str | None, list]] = [(None, ranked)]
    if bound:
        tgroups.append(("privileged bound (sees the future deck; not ranked)", bound))
    return Table(LEADERBOARD_COLUMNS, tgroups, caption=caption, key=key,
                 text_columns=(len(LEADERBOARD_COLUMNS) - 1,))


def _header(run: RunData, doc_built: str) -> Section:
    m = run.manifest
    s = run.suite.get("suite", {})
    plat = m.get("platform") or {}
    machine = ", ".join(str(x) for x in (
        f"{plat.get('system', '?')} {plat.get('release', '')}".strip(), plat.get("machine"),
        f"{plat.get('cpu_count')} CPUs" if plat.get("cpu_count") else None,
        f"Python {plat.get('python')}" if plat.get("python") else None) if x)
    items = [("suite", f"{s.get('name', '?')} — {s.get('description', '')}".rstrip(" —")),
             ("episodes", f"{s.get('episodes', '?')} per sea state and controller, suite seed {s.get('seed', '?')}"),
             ("run date", str(m.get("created", "?"))),
             ("dockbench", str(m.get("dockbench_version", "?"))),
             ("machine", machine or "?"),
             ("command", str(m.get("command", "?"))),
             ("report built", doc_built)]
    sec = Section("header", "Run", [KeyValues(items)])
    planned = (s.get("episodes") or 0) * len(run.conditions)
    short = [(c["id"], len(run.by_controller.get(c["id"], []))) for c in m.get("controllers", [])
             if len(run.by_controller.get(c["id"], [])) < planned]
    if planned and short:
        sec.blocks.append(Paragraph(
            "Incomplete run: " + ", ".join(f"{cid} has {n} of {planned} episodes" for cid, n in short)
            + ". Its statistics are over the stored episodes only, so its rows describe other scenarios "
              "than the complete controllers' (resume with dockbench run --out DIR --resume).", "warn"))
    counts = Counter((r["condition"], r["controller"]) for r in run.episodes)
    per_ctrl = {c["name"]: max((n for (cond, _), n in counts.items() if cond == c["name"]), default=0)
                for c in run.conditions}
    rows = [[cell(c["name"], c["name"]), cell(c.get("description", "")),
             cell(fmt(c.get("hs_m"), 2), c.get("hs_m")), cell(fmt(c.get("tp_s"), 2), c.get("tp_s")),
             cell(fmt(c.get("gamma"), 2), c.get("gamma")), cell(per_ctrl[c["name"]], per_ctrl[c["name"]])]
            for c in run.conditions]
    sec.blocks.append(Table(["sea state", "description", "Hs m", "Tp s", "γ", "episodes per controller"],
                            [(None, rows)], caption="Sea states (JONSWAP, DNV-RP-C205 form).",
                            key="seastates"))
    wave = _example_wave(run)
    if wave is not None:
        sec.blocks.append(wave)
    return sec


def _example_wave(run: RunData) -> FigureBlock | None:
    """The roughest sea state's deck record (seed = suite seed) with its spectrum."""
    conds = [c for c in run.conditions if isinstance(c.get("hs_m"), (int, float)) and c["hs_m"] > 0
             and isinstance(c.get("tp_s"), (int, float)) and c["tp_s"] > 0]
    if not conds:
        return None
    c = max(conds, key=lambda c: c["hs_m"])
    seed = int(run.suite.get("suite", {}).get("seed", 0))

    memo: list[Any] = []

    def draw(fig):
        from dockbench.reports.plots import draw_wave
        from dockbench.seastate import synthesize_record

        if not memo:  # drawn for HTML and again for PDF: synthesize once
            memo.append(synthesize_record(float(c["hs_m"]), float(c["tp_s"]), float(c.get("gamma") or 3.3),
                                          seed=seed, duration_s=1200.0, dt_s=0.1))
        draw_wave(fig, memo[0])

    return FigureBlock("wave", draw, (7.2, 2.6),
                       caption=f"An example deck record of sea state {c['name']} (first 120 s of a "
                               f"1200 s synthesis, seed {seed}) and its spectrum: the JONSWAP target "
                               "against the record's Welch estimate.",
                       alt=f"deck heave record and spectrum for {c['name']}")


def _leaderboard(run: RunData) -> Section:
    limit = run.impact_limit_mps
    crit = (f"success = landed with |impact velocity| ≤ {limit:g} m/s within {run.time_limit_s or '?'} s"
            if limit is not None else "success as defined by the suite")
    return Section("leaderboard", "Leaderboard", [
        _ranking_table(run, run.summary["controllers"], key="leaderboard",
                       caption=f"All sea states pooled; {crit}. Impact velocity and time to land are over "
                               "landed episodes; intervals are 95 % (Wilson for rates, order statistics for "
                               "medians and p95s; – marks an end too few landings cannot give)."),
    ])


def _per_sea_state(run: RunData) -> Section:
    sec = Section("seastates", "Per sea state")
    meta = {c["name"]: c for c in run.conditions}
    for cond, groups in run.summary.get("conditions", {}).items():
        c = meta.get(cond, {})
        sec.blocks.append(_ranking_table(
            run, groups, key=f"cond-{cond}",
            caption=f"{cond}: Hs {fmt(c.get('hs_m'), 2)} m, Tp {fmt(c.get('tp_s'), 2)} s, "
                    f"γ {fmt(c.get('gamma'), 2)} — {c.get('description', '')}".rstrip(" —")))
    return sec


def _failures(run: RunData) -> Section:
    rows = []
    for cid in run.controller_ids:
        reasons: Counter = Counter()
        example: dict[str, str] = {}
        for r in run.by_controller.get(cid, []):
            if r.get("failure_reason"):
                reasons[r["failure_reason"]] += 1
                if r.get("error") and r["failure_reason"] not in example:
                    example[r["failure_reason"]] = f"{r['condition']}#{r['scenario']}: {r['error']}"
        for reason, n in sorted(reasons.items()):
            rows.append([cell(cid, cid), cell(reason, reason), cell(n, n), cell(example.get(reason, ""))])
    blocks: list = []
    if rows:
        blocks.append(Table(["controller", "reason", "episodes", "first error message"], [(None, rows)],
                            caption="Episodes that did not succeed, by reason (hard_impact: landed "
                                    "too fast; timeout: not down within the time limit).",
                            key="failures"))
    else:
        blocks.append(Paragraph("Every episode succeeded.", "pass"))
    return Section("failures", "Failures", blocks)


def _figures(run: RunData) -> list[Section]:
    from dockbench.reports import plots

    order = leaderboard_order(run.summary["controllers"], run.controller_ids)
    colors = plots.colors_for(run.controller_ids)
    privileged = {c for c in order if run.privileged(c)}
    conds = run.condition_names
    totals = {cid: len(run.by_controller.get(cid, [])) for cid in order}
    h_rows = max(2.0, 0.32 * len(order) + 0.9)
    seed = int(run.summary.get("seed", 0))

    def values(col: str) -> dict[str, dict[str, list[float]]]:
        out: dict[str, dict[str, list[float]]] = {}
        for cid in order:
            for r in run.by_controller.get(cid, []):
                if r.get("landed") and r.get(col) is not None:
                    out.setdefault(cid, {}).setdefault(r["condition"], []).append(abs(r[col]))
        return out

    limit = run.impact_limit_mps
    dist = Section("distributions", "Distributions", [
        FigureBlock("impact", lambda fig: plots.draw_distribution(
            fig, order=order, values=values("impact_velocity_mps"), totals=totals, conditions=conds,
            xlabel="impact velocity |ż − ż_w| at touchdown [m/s]", limit=limit,
            limit_label="success limit" if limit is not None else "", seed=seed),
            (7.2, h_rows), caption="Impact velocity of every landed episode (box: quartiles, whiskers "
                                   "1.5 IQR; points coloured by sea state; y labels: landed/total).",
            alt="impact velocity distribution per controller"),
        FigureBlock("time", lambda fig: plots.draw_distribution(
            fig, order=order, values=values("time_to_land_s"), totals=totals, conditions=conds,
            xlabel="time to land [s]", limit=run.time_limit_s, limit_label="time limit", seed=seed + 1),
            (7.2, h_rows), caption="Time to land of every landed episode.",
            alt="time to land distribution per controller"),
    ])
    success = Section("success", "Success rate vs sea state", [FigureBlock(
        "success", lambda fig: plots.draw_success_vs_sea_state(
            fig, order=order, conditions=run.conditions, groups=run.summary.get("conditions", {}),
            colors=colors, privileged=privileged),
        (7.2, 3.0), caption="Success rate per sea state with Wilson 95 % intervals.",
        alt="success rate per sea state")])
    inference = Section("inference", "Inference time", [FigureBlock(
        "inference", lambda fig: plots.draw_inference(
            fig, order=order, groups=run.summary["controllers"], colors=colors),
        (7.2, h_rows), caption="Compute time of one act() call: p50, the median over timed episodes of "
                               "each one's median decision; p99 over every timed decision pooled; max, "
                               "the largest single decision. Log scale.",
        alt="inference time per controller")])
    taus, curves = analysis.profile_curves(run)
    profiles = Section("profiles", "Performance profiles", [FigureBlock(
        "profiles", lambda fig: plots.draw_profiles(
            fig, taus=taus, curves={c: curves[c] for c in order if c in curves}, colors=colors,
            privileged=privileged, limit=limit),
        (7.2, 3.0), caption="Share of all episodes (failures never count) with |impact velocity| ≤ τ; "
                            "higher and further left is better. Dashed: the success limit.",
        alt="performance profiles")])
    pts, front = analysis.pareto_points(run)
    pareto_blocks: list = []
    if pts:
        pareto_blocks.append(FigureBlock(
            "pareto", lambda fig: plots.draw_pareto(fig, points=pts, front=front, colors=colors),
            (7.2, 3.2), caption="Median impact velocity against median time to land (95 % CIs): "
                                "a controller can buy a softer touchdown with a slower descent. "
                                "★: not dominated by another (non-privileged) controller on both.",
            alt="Pareto view of impact velocity against time to land"))
        pareto_blocks.append(Paragraph("Pareto front: " + (", ".join(front) if front else "none") + ".", "note"))
    else:
        pareto_blocks.append(Paragraph("No controller landed: nothing to trade off.", "note"))
    pareto = Section("pareto", "Trade-off: impact velocity vs time to land", pareto_blocks)
    return [dist, success, inference, profiles, pareto, _trajectories(run, colors)]


def _trajectories(run: RunData, colors: dict[str, Any]) -> Section:
    from dockbench.reports import plots

    key = analysis.common_trajectory(run)
    sec = Section("trajectories", "Trajectories on one common scenario")
    if key is None:
        sec.blocks.append(Paragraph("No trajectories were stored (run with --trajectories N > 0).", "note"))
        return sec
    cond, idx = key
    trajs = {cid: run.trajectories[(cid, cond, idx)] for cid in run.controller_ids
             if (cid, cond, idx) in run.trajectories}
    rows = {cid: r for cid in trajs for r in run.by_controller.get(cid, []) if episode_key(r) == key}
    touch = {cid: (r.get("time_to_land_s") if r.get("landed") else None) for cid, r in rows.items()}
    missing = [c for c in run.controller_ids if c not in trajs]
    sc = next((s for s in run.scenarios if s["condition"] == cond and int(s["scenario"]) == idx), {})
    sec.blocks.append(FigureBlock(
        "trajectories", lambda fig: plots.draw_trajectories(fig, trajectories=trajs, touchdowns=touch,
                                                            colors=colors),
        (7.2, 4.2), caption=f"Scenario {cond} #{idx} (initial height {fmt(sc.get('h0_m'), 2)} m above the deck, "
                            f"mass {fmt(sc.get('mass_kg'), 3)} kg): every controller faced this same deck "
                            "motion. Top: altitude and deck heave; bottom: thrust command.",
        alt=f"trajectories of every controller on scenario {cond} {idx}"))
    rows_t = []
    for cid in trajs:
        r = rows.get(cid, {})
        outcome = "success" if r.get("success") else (r.get("failure_reason") or "?")
        rows_t.append([cell(cid, cid), cell(outcome, outcome, "good" if r.get("success") else "bad"),
                       cell(fmt(r.get("time_to_land_s"), 2), r.get("time_to_land_s")),
                       cell(fmt(r.get("impact_velocity_mps"), 3), r.get("impact_velocity_mps"))])
    sec.blocks.append(Table(["controller", "outcome", "touchdown s", "impact velocity m/s"],
                            [(None, rows_t)], caption="Touchdown on this scenario.", key="trajectory-outcomes"))
    if missing:
        sec.blocks.append(Paragraph("No stored trajectory for: " + ", ".join(missing) + ".", "note"))
    return sec


def _paired_rows(res: dict[str, dict[str, Any]], cond: str, order: list[str]) -> list:
    rows = []
    for cid in [c for c in order if c in res]:
        p = res[cid]
        holm = p.get("holm_p")
        d = p.get("median_difference_mps")
        poi = p.get("poi")
        # the direction of the significant difference comes from the test itself (its signed
        # ranks, failures worst), not the median over scenarios both landed, which can favour a
        # controller that fails more often
        if p.get("direction") is not None:  # the test's own signed ranks
            direction = p["direction"]
        elif poi is not None:  # summaries written before "direction" was recorded
            direction = (poi > 0.5) - (poi < 0.5)
        else:
            direction = (d is not None and d < 0) - (d is not None and d > 0)
        tone = "" if holm is None or holm >= 0.05 or not direction else ("good" if direction > 0 else "bad")
        rows.append([
            cell(cid, cid), cell(cond, cond), cell(p.get("n"), p.get("n")),
            cell(fmt_ci(d, p.get("median_difference_ci95")), d, tone),
            cell(fmt_p(p.get("wilcoxon_p")), p.get("wilcoxon_p")),
            cell(fmt_p(holm), holm, tone),
            cell(fmt_ci(p.get("poi"), p.get("poi_ci95"), 2), p.get("poi")),
        ])
    return rows


def _paired(run: RunData) -> Section:
    ref = run.summary.get("reference")
    pooled = (run.summary.get("paired") or {}).get("all") or {}
    sec = Section("paired", "Paired comparison")
    if not pooled:
        sec.blocks.append(Paragraph("Paired comparisons need at least two controllers.", "note"))
        return sec
    per = analysis.paired_by_condition(run)
    order = leaderboard_order(run.summary["controllers"], run.controller_ids)
    cis = analysis.pooled_differences(run)
    pooled = {cid: {**p, **cis.get(cid, {})} for cid, p in pooled.items()}
    rows = _paired_rows(pooled, "all", order)
    for cond in run.condition_names:
        rows += _paired_rows(per.get(cond, {}), cond, order)
    sec.blocks.append(Paragraph(
        f"Each controller against the reference {ref} on the scenarios both ran (common random "
        "numbers), on impact velocity with failures ranked worst. Difference: median of the "
        "per-scenario differences (controller − reference, both landed; negative = softer). "
        "p: Wilcoxon signed-rank, two-sided; Holm: corrected over the controllers (pooled, and "
        "within each sea state; the privileged bound in a family of its own). P(improvement): probability that an episode of the controller "
        "drawn at random lands softer than one of the reference drawn independently (rliable's "
        "unpaired statistic, ties counting ½; it ignores the pairing, the test uses it), 0.5 = no "
        "difference; a significant row is coloured by the test's direction."))
    sec.blocks.append(Table(["controller", "sea state", "n", "median difference m/s [95% CI]", "p",
                             "Holm p", "P(improvement) [95% CI]"], [(None, rows)],
                            caption=f"Paired comparisons against {ref}.", key="paired"))
    return sec


def _thresholds(run: RunData) -> Section | None:
    if run.check is None and run.check_error is None:
        return None
    sec = Section("thresholds", "Threshold check")
    if run.check is None:
        sec.blocks.append(Paragraph(f"check.json could not be read: {run.check_error}", "warn"))
        return sec
    c = run.check
    passed = bool(c.get("passed"))
    against = [f"thresholds from {c['thresholds_file']}" if c.get("thresholds_file") else "",
               f"regression against the baseline run {c['baseline']}" if c.get("baseline") else ""]
    sec.blocks.append(Paragraph(f"{'PASSED' if passed else 'FAILED'}: "
                                + ("; ".join(a for a in against if a) or "checks"),
                                "pass" if passed else "fail"))
    rows = []
    for ch in c.get("checks", []):
        if not isinstance(ch, dict):
            continue
        verdict = str(ch.get("verdict", "?"))
        value = ch.get("value")
        rows.append([cell(ch.get("controller", ""), str(ch.get("controller", ""))),
                     cell(ch.get("condition") or "all", ch.get("condition") or "all"),
                     cell(ch.get("metric", ""), str(ch.get("metric", ""))),
                     cell(fmt_ci(value, ch.get("ci95")) if isinstance(value, (int, float)) else str(value),
                          value if isinstance(value, (int, float)) else None),
                     cell(ch.get("kind", ""), str(ch.get("kind", ""))),
                     cell(fmt(ch.get("bound")) if isinstance(ch.get("bound"), (int, float)) else str(ch.get("bound")),
                          ch.get("bound") if isinstance(ch.get("bound"), (int, float)) else None),
                     cell("yes" if ch.get("use_ci") else "no"),
                     cell(verdict, verdict, "good" if verdict == "pass" else "bad"),
                     cell(" ".join(str(x) for x in (ch.get("source") or "", ch.get("note") or "") if x))])
    sec.blocks.append(Table(["controller", "sea state", "metric", "value [95% CI]", "kind", "bound",
                             "judged on CI", "verdict", "note"], [(None, rows)],
                            caption="`dockbench check` results (check.json).", key="checks"))
    return sec


def _training(run: RunData) -> Section | None:
    from dockbench.reports import plots

    curves = analysis.training_curves(run)
    if not curves:
        return None
    colors = plots.colors_for(run.controller_ids)
    return Section("training", "Training curves", [FigureBlock(
        "training", lambda fig: plots.draw_training(fig, curves=curves, colors=colors), (7.2, 2.6),
        caption="Training curves carried by the agents' policy metadata: " + ", ".join(curves) + ".",
        alt="training curves")])


def _provenance(run: RunData) -> Section:
    m = run.manifest
    items = [("manifest created", str(m.get("created", "?"))), ("command", str(m.get("command", "?"))),
             ("git revision", str(m.get("git_revision") or "unknown")),
             ("workers / backend", f"{m.get('workers', '?')} / {m.get('backend', '?')}"),
             ("suite source", str(run.suite.get("source", "?"))),
             ("statistics", run.summary_source), ("reference controller", str(run.summary.get("reference")))]
    for r in m.get("resumed") or []:
        if isinstance(r, dict):
            items.append(("resumed", f"{r.get('at', '?')} ({r.get('workers', '?')} workers, {r.get('backend', '?')})"))
    plat = m.get("platform") or {}
    items += [(f"platform.{k}", "unknown" if v in (None, "") else str(v)) for k, v in plat.items()]
    items += [(f"version {k}", str(v) if v is not None else "not installed")
              for k, v in (m.get("versions") or {}).items()]
    ctrl_rows = []
    for c in m.get("controllers", []):
        opts = json.dumps(c.get("options") or {}, sort_keys=True)
        cfg = c.get("config") or {}
        cfg_txt = json.dumps(_strip_curves(cfg), sort_keys=True) if cfg else ""
        ctrl_rows.append([cell(c.get("id", "")), cell(c.get("kind", "")), cell(c.get("target", "")),
                          cell("yes" if c.get("privileged") else "no"), cell(c.get("summary", "")),
                          cell(opts if opts != "{}" else ""), cell(_clip(cfg_txt, 400))])
    return Section("provenance", "Provenance", [
        KeyValues(items, mono=False),
        Table(["id", "kind", "target", "privileged", "summary", "options", "config"], [(None, ctrl_rows)],
              caption="Controllers as recorded in manifest.json.", sortable=False, key="controllers"),
        KeyValues(_flatten_suite(run.suite), mono=True),
    ])


def _strip_curves(cfg: dict[str, Any]) -> dict[str, Any]:
    if isinstance(cfg.get("training"), dict) and "curves" in cfg["training"]:
        return {**cfg, "training": {**cfg["training"], "curves": "(plotted above)"}}
    return cfg


def _clip(s: str, n: int) -> str:
    return s if len(s) <= n else s[: n - 1] + "…"


def _flatten_suite(suite: dict[str, Any]) -> list[tuple[str, str]]:
    out = []
    for sec, val in suite.items():
        if sec == "conditions":
            continue
        if isinstance(val, dict):
            out += [(f"suite.{sec}.{k}", json.dumps(v) if not isinstance(v, str) else v) for k, v in val.items()]
        else:
            out.append((f"suite.{sec}", str(val)))
    return out


_HOW_TO_READ = [
    "Every controller ran the same scenarios: each scenario fixes the sea state, the wave "
    "phases, the initial height, the drawn mass and drag and the sensor noise, so differences "
    "between controllers are not luck of the draw, and comparisons are paired.",
    "Success rate counts every episode; its interval is Wilson's 95 % score interval. Impact "
    "velocity (relative closing speed at the first contact) and time to land exist only for "
    "landed episodes, so read them together with the success rate: a controller that rarely "
    "lands can show a soft median.",
    "Intervals in brackets are 95 % confidence intervals. Rates: Wilson's. Medians and 95th "
    "percentiles (and the median paired difference): distribution-free intervals of order "
    "statistics, which hold their coverage at any sample size without resampling; an end that "
    "too few landings cannot give is shown as – (a median needs 6 values, a p95's upper end 72). "
    "P(improvement): a seeded bootstrap, so rebuilding the report gives the same numbers. "
    "Overlapping intervals do not prove equality; the paired table is the sharper test.",
    "The privileged bound (oracle) sees the exact future deck motion, which no real controller "
    "can; it shows what is achievable, not a competitor, and is never ranked.",
    "Performance profiles show the whole distribution: the curve's height at τ is the share of "
    "episodes that landed at most that hard. The Pareto view shows the trade-off between a soft "
    "and a fast landing.",
    "Inference time is the wall-clock time of one act() call on this machine (see the header); "
    "compare it with the control period, not across machines.",
]


def build_document(run: RunData, *, built: str = "") -> Document:
    s = run.suite.get("suite", {})
    sections = [_header(run, built), _leaderboard(run), _per_sea_state(run), _failures(run),
                *_figures(run), _paired(run)]
    sections += [x for x in (_thresholds(run), _training(run)) if x is not None]
    sections += [_provenance(run),
                 Section("howto", "How to read this report", [Paragraph(t) for t in _HOW_TO_READ])]
    n = len(run.episodes)
    return Document(title=f"dockbench report — {s.get('name', '?')}",
                    subtitle=f"{len(run.controller_ids)} controllers × {len(run.conditions)} sea states, "
                             f"{n} episodes", sections=sections, built=built)
