"""``dockbench check``: regression gating of a run against thresholds and/or a baseline run.

Owns: the threshold-file schema (TOML), judging a summary against it (point estimate, or
the pessimistic end of the 95 % CI so a gate does not flap on noise), relative regression
against an earlier run, and the outputs (text table, JSON, GitHub annotations, JUnit XML,
``DIR/check.json`` for the report). Does not own: statistics (read from summary.json).

Threshold file::

    [lqr]                                   # a controller id
    success_rate = { min = 0.95 }
    "impact_velocity.median" = { max = 0.30, use_ci = true }
    "inference_us.p99" = { max = 200 }

    [lqr.conditions.ss5]                    # optional per-condition bounds
    success_rate = { min = 0.90 }
"""

from __future__ import annotations

import decimal
import json
import math
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from dockbench.config import closest, describe_value, unknown_key_message
from dockbench.errors import ConfigError
from dockbench.escape import github_data, github_property, terminal, toml_key, xml_chars
from dockbench.summary import METRIC_PATHS, MIN_CI_MEASUREMENTS

__all__ = ["Bound", "CheckResult", "load_thresholds", "evaluate", "compare_to_baseline",
           "format_text", "format_github", "write_junit", "REGRESSION_METRICS"]

HIGHER_IS_BETTER = {"success_rate", "landed_rate"}
REGRESSION_METRICS = ("success_rate", "impact_velocity.median", "impact_velocity.p95", "time_to_land.median")
"""The metrics every controller is compared on against a baseline run (:func:`compare_to_baseline`)."""
_CI_KEY = {"success_rate": "success_ci95", "inference_us.p50": "p50_ci95"}


@dataclass(frozen=True)
class Bound:
    """One bound from a threshold file."""

    controller: str
    """The controller id it applies to."""
    condition: str | None
    """The sea state it applies to; None for the controller's pooled statistics."""
    metric: str
    """The metric path (``"success_rate"``, ``"impact_velocity.median"``, ...)."""
    kind: str
    """"min" or "max"."""
    bound: float
    """The limit, in the metric's units."""
    use_ci: bool = False
    """Judge the pessimistic end of the 95 % CI instead of the point value."""


@dataclass
class CheckResult:
    """The verdict on one bound, from a threshold file or from a baseline run."""

    controller: str
    """The controller id."""
    condition: str | None
    """The sea state; None for the pooled statistics."""
    metric: str
    """The metric path (``"episodes"`` for a controller or sea state missing from this run)."""
    kind: str
    """"min" or "max"."""
    bound: float
    """The limit judged against, in the metric's units (from a baseline: derived from its value
    and the tolerance)."""
    value: float | None
    """The run's value; None where it has none."""
    ci95: list[float] | None
    """The value's 95 % CI ``[lo, hi]``, or None."""
    use_ci: bool
    """The pessimistic CI end, not the value, was judged."""
    verdict: str
    """"pass" or "fail"."""
    note: str = ""
    """Why it failed without a value, or the baseline and test details."""
    source: str = "thresholds"
    """"thresholds" (a bound from the file) or "baseline" (relative regression)."""

    @property
    def judged(self) -> float | None:
        """The number compared with the bound: the value, or its pessimistic CI end.

        Returns:
            The CI's upper end for a max (lower for a min) with ``use_ci`` and a CI, else the
                value (None if there is none).
        """
        if self.use_ci and self.ci95:
            return self.ci95[1] if self.kind == "max" else self.ci95[0]
        return self.value

    def describe(self) -> str:
        """What was required, as a sentence: ``"METRIC VALUE must be <= BOUND (NOTE)"``.

        Returns:
            The one-line description (not escaped: callers escape for their output).
        """
        what = f"{self.metric} {'CI end ' if self.use_ci else ''}{_fmt(self.judged)}"
        rel = ">=" if self.kind == "min" else "<="
        return f"{what} must be {rel} {self.bound:.4g}" + (f" ({self.note})" if self.note else "")

    @property
    def name(self) -> str:
        """The check's name: ``"CONTROLLER[CONDITION] METRIC KIND BOUND"``.

        Returns:
            The name (not escaped), as the JUnit testcase and GitHub annotation use it.
        """
        where = f"[{self.condition}]" if self.condition else ""
        return f"{self.controller}{where} {self.metric} {self.kind} {self.bound:g}"


def _metric_value(group: dict[str, Any], metric: str) -> tuple[float | None, list[float] | None]:
    if "." in metric:
        head, stat = metric.split(".", 1)
        block = group.get(head) or {}
        value = block.get(stat)
        ci = block.get(_CI_KEY.get(metric, f"{stat}_ci95").split(".")[-1])
        return value, ci
    return group.get(metric), group.get(_CI_KEY.get(metric, ""))


def _domain(metric: str) -> tuple[float, float]:
    """The values a metric can take: rates in [0, 1], everything else >= 0 (counts, times,
    magnitudes -- the summary's uav_velocity is the UAV's speed at touchdown, |v|)."""
    if metric in ("success_rate", "landed_rate"):
        return 0.0, 1.0
    return 0.0, math.inf


def _has_ci(metric: str) -> bool:
    return metric in _CI_KEY or (metric.split(".", 1)[0] in ("impact_velocity", "time_to_land",
                                                              "uav_velocity", "control_effort"))


def _lower_is_better(metric: str) -> bool:
    """Every metric but the rates (and the episode count, which has no better direction)."""
    return metric not in HIGHER_IS_BETTER and metric != "episodes"


def _parse_bounds(where: str, table: dict[str, Any], controller: str, condition: str | None) -> list[Bound]:
    out = []
    for metric, rule in table.items():
        if metric == "conditions" and condition is None:
            continue
        if metric not in METRIC_PATHS:
            if condition is None and isinstance(rule, dict) and closest(metric, ["conditions"]) \
                    and all(isinstance(v, dict) for v in rule.values()):  # [pid.condition.ss3]
                raise ConfigError(f"{where}.{metric} is not a metric; per sea state bounds go in "
                                  f"{where[:-1]}.conditions.SEA_STATE] (did you mean 'conditions'?)")
            raise ConfigError(unknown_key_message(metric, where, METRIC_PATHS).replace("unknown key", "unknown metric"))
        if not isinstance(rule, dict):
            raise ConfigError(f"{where}.{metric} must be a table like {{ max = 0.4 }}, got {describe_value(rule)}")
        for key in rule:
            if key not in ("min", "max", "use_ci"):
                raise ConfigError(unknown_key_message(key, f"{where}.{metric}", ("min", "max", "use_ci")))
        use_ci = rule.get("use_ci", False)
        if not isinstance(use_ci, bool):
            raise ConfigError(f"{where}.{metric}.use_ci must be true or false, got {describe_value(use_ci)}")
        if use_ci and not _has_ci(metric):
            raise ConfigError(f"{where}.{metric}: use_ci needs a metric with a 95 % CI; {metric} has none")
        kinds = [k for k in ("min", "max") if k in rule]
        if not kinds:
            raise ConfigError(f"{where}.{metric} needs min = ... or max = ...")
        if kinds == ["min"] and _lower_is_better(metric) or kinds == ["max"] and metric in HIGHER_IS_BETTER:
            better, want = ("lower", "max") if kinds == ["min"] else ("higher", "min")
            raise ConfigError(f"{where}.{metric} has only a {kinds[0]}, but a {better} {metric} is better, so "
                              f"no regression could fail it; write {want} = ... (or give both min and max "
                              "for a band)")
        for kind in kinds:
            v = rule[kind]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not _finite(v):
                raise ConfigError(f"{where}.{metric}.{kind} must be a finite number, got {describe_value(v)}")
            lo, hi = _domain(metric)
            if not lo <= v <= hi:
                rule_txt = f"in [{lo:g}, {hi:g}]" if hi < math.inf else f">= {lo:g}"
                raise ConfigError(f"{where}.{metric}.{kind} must be {rule_txt} (the values {metric} can "
                                  f"take), got {describe_value(v)}")
            out.append(Bound(controller, condition, metric, kind, float(v), use_ci))
    return out


def _finite(v: float) -> bool:
    """A finite float, or an int a float can hold (a 400-digit one cannot)."""
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def load_thresholds(path: str | Path, summary: dict[str, Any]) -> list[Bound]:
    """Parse and validate a threshold file against the run it will judge.

    Args:
        path: The threshold file (TOML; schema in the module docstring).
        summary: The run's summary (``dockbench.rundir.read_summary``): its controllers and
            conditions are the only ones a bound may name.

    Returns:
        Every bound, controller by controller, pooled bounds before per-condition ones.

    Raises:
        ConfigError: the file cannot be read or parsed (``dockbench.safeio.load_toml``), has
            no bounds, names a controller or condition not in the run or an unknown metric,
            has a table with no bounds, a bound that is not a finite number in the metric's
            range, a one-sided bound no regression could fail, or ``use_ci`` on a metric
            without a CI.
    """
    from dockbench.safeio import load_toml

    p = Path(path)
    data = load_toml(p, what="thresholds file")
    if not data:
        raise ConfigError(f"thresholds file {p} has no bounds")
    controllers = summary["controllers"]
    bounds: list[Bound] = []
    for cid, table in data.items():
        if cid not in controllers:
            hint = closest(cid, controllers)
            extra = f" (did you mean {hint!r}?)" if hint else ""
            raise ConfigError(f"{p}: controller {describe_value(cid)} is not in this run; the run has "
                              f"{', '.join(controllers)}{extra}")
        if not isinstance(table, dict):
            raise ConfigError(f"{p}: [{cid}] must be a table of metric bounds")
        own = _parse_bounds(f"[{cid}]", table, cid, None)
        conditions = table.get("conditions", {})
        if not isinstance(conditions, dict):
            raise ConfigError(f"{p}: [{cid}.conditions] must be a table of condition tables")
        for cond, ctable in conditions.items():
            if cond not in summary["conditions"]:
                raise ConfigError(unknown_key_message(cond, f"[{cid}.conditions]", summary["conditions"])
                                  .replace("unknown key", "unknown condition"))
            if not isinstance(ctable, dict):
                raise ConfigError(f"{p}: [{cid}.conditions.{cond}] must be a table of metric bounds")
            if not ctable:  # a gate that checks nothing must not pass as one that checked
                raise ConfigError(f"{p}: [{cid}.conditions.{cond}] has no bounds; add one (e.g. "
                                  "success_rate = { min = 0.9 }) or remove the table")
            own += _parse_bounds(f"[{cid}.conditions.{cond}]", ctable, cid, cond)
        if not own:
            raise ConfigError(f"{p}: [{cid}] has no bounds; add one (e.g. success_rate = {{ min = 0.9 }}) "
                              "or remove the table")
        bounds += own
    return bounds


def _group_of(summary: dict[str, Any], b: Bound) -> dict[str, Any] | None:
    """The statistics a bound judges: its controller's, pooled or in its condition."""
    groups = summary["controllers"] if b.condition is None else summary["conditions"].get(b.condition, {})
    return groups.get(b.controller)


def _ci_in(summary: dict[str, Any], b: Bound) -> bool:
    """Whether the run has the end of ``b``'s interval that judging it needs (the upper for a
    max): a p95 from fewer than 72 landings has no upper end."""
    group = _group_of(summary, b)
    ci = _metric_value(group, b.metric)[1] if group is not None else None
    return bool(ci) and (ci[1] if b.kind == "max" else ci[0]) is not None


def _judge(bound: Bound, value: float | None, ci: list[float] | None) -> tuple[str, str]:
    if value is None:
        if bound.metric.startswith("inference_us"):
            return "fail", ("no value: no latency measurement in this group (a batch of episodes is timed "
                            "along one episode, maybe another sea state's); gate the pooled value")
        return "fail", "no value (no episode landed)"
    if bound.use_ci and not ci:
        if bound.metric.startswith("inference_us"):
            return "fail", (f"no confidence interval: fewer than {MIN_CI_MEASUREMENTS} latency measurements (a "
                            "batch of episodes is timed once); gate the point value, or run more batches")
        return "fail", ("no confidence interval (too few landings: a median's needs 6, a mean's or IQM's 20, "
                        "a p95's lower end 2)")
    # the pessimistic end: the upper end must respect a max, the lower end a min
    judged = (ci[1] if bound.kind == "max" else ci[0]) if bound.use_ci else value
    if judged is None:  # a quantile's end that order statistics cannot give from so few values
        return "fail", (f"the 95 % CI has no {'upper' if bound.kind == 'max' else 'lower'} end: too few "
                        "landings to bound it (a p95's upper end needs 72); gate the point value")
    ok = judged <= bound.bound if bound.kind == "max" else judged >= bound.bound
    return ("pass" if ok else "fail"), ""


def evaluate(summary: dict[str, Any], bounds: list[Bound]) -> list[CheckResult]:
    """Judge each bound against the run's summary.

    A bound fails when the run has no value for it (no episode landed, no latency measured),
    when ``use_ci`` is set and the needed CI end is missing, or when its controller has no
    episodes in its condition.

    Args:
        summary: The run's summary.
        bounds: The bounds, as :func:`load_thresholds` returns them.

    Returns:
        One result per bound, in order.
    """
    out = []
    for b in bounds:
        group = _group_of(summary, b)
        if group is None:
            out.append(CheckResult(b.controller, b.condition, b.metric, b.kind, b.bound, None, None,
                                   b.use_ci, "fail", "controller has no episodes in this condition"))
            continue
        value, ci = _metric_value(group, b.metric)
        verdict, note = _judge(b, value, ci)
        out.append(CheckResult(b.controller, b.condition, b.metric, b.kind, b.bound, value, ci,
                               b.use_ci, verdict, note))
    return out


def parse_tolerance(text: str, field: str = "--tolerance") -> float:
    """A relative slack: a percentage in [0, 1000%] ("10%") or a fraction in [0, 1] ("0.1").

    A bare number above 1 is refused rather than read as a fraction: "--tolerance 10" would
    otherwise mean 1000 % and pass any regression."""
    t = text.strip()
    try:
        v = float(t[:-1]) / 100 if t.endswith("%") else float(t)
    except ValueError:
        raise ConfigError(f"{field} must be a fraction (0.1) or percentage (10%), got {text!r}") from None
    if t.endswith("%") and not 0 <= v <= 10:
        raise ConfigError(f"{field} must be in [0, 1000%], got {text!r}")
    if not t.endswith("%") and not 0 <= v <= 1:
        raise ConfigError(f"{field} as a bare number is a fraction in [0, 1] (0.1 = 10%), got {text!r}; "
                          f"write {t}% for a percentage")
    return v


def compare_to_baseline(current: dict[str, Any], baseline: dict[str, Any], tolerance: float,
                        metrics: dict[str, list[str]] | None = None,
                        paired: dict[str, dict[str, Any]] | None = None) -> list[CheckResult]:
    """Fail where ``current`` is worse than ``baseline`` by more than ``tolerance`` (relative).

    Every controller of both runs is compared on :data:`REGRESSION_METRICS`; ``metrics`` maps
    controller -> further metric paths (``inference_us.p50`` with ``check_run(compare_latency=True)``).
    A controller of the baseline that this run lacks fails: a gate must not pass because a
    controller stopped being run. ``paired`` may carry a paired test per controller (noted only).

    Success is compared as its failure share, pooled and per sea state: it fails when the
    share of failed episodes grew by more than ``tolerance`` relative to the baseline's *and*
    the drop in success is significant (one-sided, 5 %, mid-p): McNemar's exact test on the
    scenarios both ran when ``paired`` carries their outcomes (same suite settings), else
    Fisher's exact test on the counts. A relative tolerance on the success rate itself would
    let 10 % mean ten points of new failures, and the landing statistics, over landed
    episodes only, improve when the hardest scenarios stop landing: a controller must not
    pass the gate by failing them instead. The test keeps the gate from failing on a new
    failure or two, which a baseline without failures would otherwise allow none of. A sea
    state of the baseline that this run lacks fails.

    Args:
        current: The summary of the run being judged.
        baseline: The summary of the earlier run.
        tolerance: Relative slack, a fraction >= 0 (as :func:`parse_tolerance` gives).
        metrics: Further metric paths per controller id, beyond :data:`REGRESSION_METRICS`.
        paired: Per controller id, paired results between the runs: ``"wilcoxon_p"`` (noted
            on impact-velocity rows) and ``"success"``, the discordant counts per sea state
            (None: pooled) for McNemar's test.

    Returns:
        The results (``source = "baseline"``): missing controllers first, then per common
            controller its metrics and its per-sea-state success.

    Raises:
        ConfigError: the two runs have no controller in common.
    """
    common = [c for c in current["controllers"] if c in baseline["controllers"]]
    if not common:
        raise ConfigError("--baseline: the two runs have no controller in common")
    out = [CheckResult(cid, None, "episodes", "min", float(baseline["controllers"][cid].get("episodes", 0)),
                       None, None, False, "fail", "in the baseline but not in this run", source="baseline")
           for cid in baseline["controllers"] if cid not in current["controllers"]]
    for cid in common:
        extra = [m for m in (metrics or {}).get(cid, ()) if m not in REGRESSION_METRICS]
        for metric in REGRESSION_METRICS + tuple(extra):
            v, _ = _metric_value(current["controllers"][cid], metric)
            ref, _ = _metric_value(baseline["controllers"][cid], metric)
            if ref is None:
                continue
            if metric in _SHARES:
                out.append(_success_result(cid, None, current["controllers"][cid], baseline["controllers"][cid],
                                           tolerance, (paired or {}).get(cid, {}).get("success", {}).get(None)))
                continue
            if metric in HIGHER_IS_BETTER:
                limit, kind = ref * (1 - tolerance), "min"
            else:
                limit, kind = ref * (1 + tolerance), "max"
            ok = v is not None and (v >= limit if kind == "min" else v <= limit)
            note = f"baseline {ref:.4g}, tolerance {100 * tolerance:g}%"
            if paired and cid in paired and metric.startswith("impact_velocity"):
                note += f", paired Wilcoxon p = {paired[cid]['wilcoxon_p']:.3g}"
            out.append(CheckResult(cid, None, metric, kind, limit, v, None, False,
                                   "pass" if ok else "fail", note, source="baseline"))
        for cond, ref_groups in baseline.get("conditions", {}).items():
            if cid not in ref_groups:
                continue
            group = current.get("conditions", {}).get(cond, {}).get(cid)
            if group is None:
                out.append(CheckResult(cid, cond, "episodes", "min", float(ref_groups[cid].get("episodes", 0)),
                                       None, None, False, "fail", "sea state in the baseline but not in this run",
                                       source="baseline"))
                continue
            out.append(_success_result(cid, cond, group, ref_groups[cid], tolerance,
                                       (paired or {}).get(cid, {}).get("success", {}).get(cond)))
    return out


_SHARES = {"success_rate": "failure share"}
SIGNIFICANCE = 0.05
"""One-sided level at which a drop in success counts as a regression (with the tolerance)."""


def _success_result(cid: str, cond: str | None, group: dict[str, Any], ref_group: dict[str, Any],
                    tolerance: float, discordant: tuple[int, int] | None) -> CheckResult:
    """Success against the baseline: a regression when the failure share 1 - v exceeds
    (1 - ref)(1 + tolerance) and the drop is significant. ``discordant``: (scenarios the
    baseline succeeded on and this run failed, the other way round), for McNemar's test."""
    from scipy import stats as sps

    v, ref = group.get("success_rate"), ref_group["success_rate"]
    allowed = (1.0 - ref) * (1.0 + tolerance)
    grew = v is None or 1.0 - v > allowed * (1.0 + 1e-12) + 1e-12  # rates of counts: no rounding fails
    # mid-p versions of both exact tests (Fagerland, Lydersen & Laake 2013): the exact p of a
    # few discordant scenarios cannot go below 0.05 (4 of 4 newly failed: 0.0625), so a sea
    # state going from 4/4 to 0/4 would pass; the mid-p keeps the level close to nominal
    if discordant is not None:
        worse, better = discordant
        m = worse + better
        p = (float(sps.binomtest(worse, m, 0.5, alternative="greater").pvalue)
             - 0.5 * float(sps.binom.pmf(worse, m, 0.5))) if worse else 1.0
        test = f"McNemar mid-p = {p:.3g} ({worse} scenarios newly failed, {better} newly succeeded)"
    else:
        n, n_ref = int(group.get("episodes", 0)), int(ref_group.get("episodes", 0))
        k, k_ref = round((v or 0.0) * n), round(ref * n_ref)
        if n and n_ref:  # the run's successes among all: hypergeometric under no difference
            exact = float(sps.fisher_exact([[k, n - k], [k_ref, n_ref - k_ref]], alternative="less").pvalue)
            p = exact - 0.5 * float(sps.hypergeom.pmf(k, n + n_ref, k + k_ref, n))
        else:
            p = 1.0
        test = f"Fisher mid-p = {p:.3g}"
    ok = not (grew and p < SIGNIFICANCE)
    share = f"failure share {1.0 - ref:.4g} may grow by {100 * tolerance:g}%" if ref < 1.0 else "no failure"
    note = f"baseline {ref:.4g} ({share}); {test}" + ("" if ok or not grew else ": a significant drop")
    if grew and ok:
        note += ": beyond the tolerance, not significant"
    return CheckResult(cid, cond, "success_rate", "min", max(0.0, 1.0 - allowed), v, None, False,
                       "pass" if ok else "fail", note, source="baseline")


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.4g}"


def format_text(results: list[CheckResult]) -> str:
    """The table printed on a terminal: one row per result, failures first, and a count.

    Every cell goes through :func:`dockbench.escape.terminal` (ids and names come from a run
    directory, which is data): no control character reaches the terminal, no cell spans lines.

    Args:
        results: The results to show.

    Returns:
        The table and a final ``"N passed, M failed"`` line, joined by newlines.
    """
    rows = sorted(results, key=lambda r: (r.verdict == "pass", r.controller, r.condition or "", r.metric))
    head = ("verdict", "controller", "condition", "metric", "value", "95% CI", "bound")
    table = [head] + [tuple(terminal(c) for c in (
        r.verdict.upper(), r.controller, r.condition or "all", r.metric, _fmt(r.value),
        f"[{_fmt(r.ci95[0])}, {_fmt(r.ci95[1])}]" if r.ci95 else "-",
        f"{'>=' if r.kind == 'min' else '<='} {r.bound:.4g}"
        + (" (CI end)" if r.use_ci else "") + (f"  {r.note}" if r.note else "")))
                      for r in rows]
    widths = [max(len(row[i]) for row in table) for i in range(len(head) - 1)]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row[:-1], widths)) + "  " + row[-1] for row in table]
    failed = sum(r.verdict == "fail" for r in results)
    lines.append(f"{len(results) - failed} passed, {failed} failed")
    return "\n".join(lines)


def format_github(results: list[CheckResult]) -> str:
    """One GitHub workflow command per result (``::error`` for a failure, ``::notice`` for a
    pass), the title and message escaped as GitHub's spec says (``dockbench.escape``): a name
    holding a newline and ``::error ...`` stays inside its own annotation.

    Args:
        results: The results to annotate.

    Returns:
        The workflow commands, one per line, in the order of ``results``.
    """
    lines = []
    for r in results:
        level = "error" if r.verdict == "fail" else "notice"
        lines.append(f"::{level} title={github_property(f'dockbench check {r.verdict}')}::"
                     f"{github_data(f'{r.name}: {r.describe()}')}")
    return "\n".join(lines)


def write_junit(results: list[CheckResult], path: str | Path) -> None:
    """JUnit XML, one testcase per result, written atomically; characters XML 1.0 cannot
    carry (controls, lone surrogates) are replaced by their escapes (:func:`xml_chars`), so
    the file parses whatever the names hold.

    Args:
        results: The results, one testcase each (a failure element for each ``"fail"``).
        path: The XML file to create or replace.

    Raises:
        RunDirectoryError: the file cannot be written.
    """
    from dockbench.rundir import atomic_write_bytes

    suite = ET.Element("testsuite", name="dockbench check", tests=str(len(results)),
                       failures=str(sum(r.verdict == "fail" for r in results)))
    for r in results:
        case = ET.SubElement(suite, "testcase", classname=xml_chars(f"dockbench.{r.controller}"),
                             name=xml_chars(r.name))
        if r.verdict == "fail":
            f = ET.SubElement(case, "failure", message=xml_chars(r.describe()))
            f.text = xml_chars(f"value {_fmt(r.value)}, 95% CI {r.ci95}, bound {r.kind} {r.bound:g}")
    root = ET.Element("testsuites")
    root.append(suite)
    atomic_write_bytes(path, ET.tostring(root, encoding="utf-8", xml_declaration=True))


def check_document(results: list[CheckResult], thresholds_file: str | None, baseline: str | None) -> dict:
    return {"thresholds_file": thresholds_file, "baseline": baseline,
            "passed": all(r.verdict == "pass" for r in results),
            "checks": [asdict(r) for r in results]}


def dumps(doc: dict) -> str:
    return json.dumps(doc, indent=2)


def _load_summary(run_dir: Path) -> dict[str, Any]:
    from dockbench.rundir import read_manifest, read_summary

    manifest = read_manifest(run_dir)
    p = run_dir / "summary.json"
    summary = read_summary(run_dir)
    from dockbench.summary import STATISTICS_VERSION, build_summary

    if summary.get("statistics") != STATISTICS_VERSION:  # judged on today's statistics, never old intervals
        from dockbench.store import ResultStore

        print(terminal(f"dockbench: note: {p} was made by an earlier version of the statistics; judging a "
                       "summary rebuilt from the store (dockbench run --out DIR --resume rewrites the file)"),
              file=sys.stderr)
        with ResultStore(run_dir / "results.sqlite", readonly=True) as store:
            summary = build_summary(store, manifest, reference=summary.get("reference"))
    summary["_manifest"] = manifest
    return summary


def check_run(run_dir: str | Path, *, thresholds: str | None = None, baseline: str | None = None,
              tolerance: str = "10%", use_ci: bool = False,
              compare_latency: bool = False) -> tuple[list[CheckResult], dict]:
    """Judge a run directory; write ``DIR/check.json``; return (results, document).

    Against a baseline the landing metrics are compared; ``compare_latency`` adds every
    controller's median decision time (``inference_us.p50``), a relative comparison of two
    timings that moves with the machine and its load. A threshold file's latency bounds are
    absolute bounds only: they do not add a comparison with the baseline.
    """
    from dockbench.rundir import suite_fingerprint, write_json

    if thresholds is None and baseline is None:
        raise ConfigError("dockbench check needs --thresholds FILE and/or --baseline DIR")
    if compare_latency and baseline is None:
        raise ConfigError("--compare-latency compares decision times with --baseline DIR_B; give a baseline "
                          "or leave it out")
    run_dir = Path(run_dir)
    summary = _load_summary(run_dir)
    tol = parse_tolerance(tolerance)
    results: list[CheckResult] = []
    metrics: dict[str, list[str]] | None = None  # compared with the baseline beyond REGRESSION_METRICS
    if thresholds is not None:
        bounds = load_thresholds(thresholds, summary)
        if use_ci:  # every bound whose interval end this run has (one batch's timing has none)
            bounds = [Bound(b.controller, b.condition, b.metric, b.kind, b.bound,
                            b.use_ci or (_has_ci(b.metric) and _ci_in(summary, b)))
                      for b in bounds]
        results += evaluate(summary, bounds)
    if compare_latency:
        metrics = {cid: ["inference_us.p50"] for cid in summary["controllers"]}
    if baseline is not None:
        base = _load_summary(Path(baseline))
        same = (suite_fingerprint(summary["_manifest"]["suite"]) == suite_fingerprint(base["_manifest"]["suite"]))
        if base.get("suite") != summary.get("suite"):
            raise ConfigError(f"--baseline {baseline} ran suite {base.get('suite')!r}, this run "
                              f"{summary.get('suite')!r}; compare runs of the same suite")
        paired = _paired_between(run_dir, Path(baseline)) if same else None
        found = compare_to_baseline(summary, base, tol, metrics or None, paired)
        if not same:  # other seed, episodes or settings: other scenarios, so say so on every line
            for r in found:
                r.note += ("; " if r.note else "") + "baseline ran other suite settings (seed, episodes, ...)"
        results += found
    doc = check_document(results, str(thresholds) if thresholds else None, str(baseline) if baseline else None)
    write_json(run_dir / "check.json", doc)
    return results, doc


def _paired_between(run_a: Path, run_b: Path) -> dict[str, dict[str, Any]]:
    """Per controller over the scenarios both runs share: Wilcoxon on impact velocity, and the
    success outcomes' discordant counts (a failed where b succeeded, the other way round),
    pooled (key None) and per sea state, for McNemar's test."""
    from dockbench.stats import paired_wilcoxon
    from dockbench.store import ResultStore

    def values(run):
        with ResultStore(run / "results.sqlite", readonly=True) as s:
            out: dict[str, dict] = {}
            for r in s.episodes():
                v = r["impact_velocity_mps"] if r["landed"] and r["impact_velocity_mps"] is not None else math.inf
                out.setdefault(r["controller"], {})[(r["condition"], r["scenario"])] = (v, bool(r["success"]))
            return out

    a, b = values(run_a), values(run_b)
    out = {}
    for cid in set(a) & set(b):
        keys = sorted(set(a[cid]) & set(b[cid]))
        _, p, n = paired_wilcoxon([a[cid][k][0] for k in keys], [b[cid][k][0] for k in keys])
        success: dict[str | None, tuple[int, int]] = {}
        for cond in [None, *sorted({k[0] for k in keys})]:
            sel = [k for k in keys if cond is None or k[0] == cond]
            success[cond] = (sum(1 for k in sel if b[cid][k][1] and not a[cid][k][1]),
                             sum(1 for k in sel if a[cid][k][1] and not b[cid][k][1]))
        out[cid] = {"wilcoxon_p": p, "n": n, "success": success}
    return out


MEDIAN_FLOOR_US = 100.0
"""Least median (p50) bound :func:`suggest_thresholds` writes, in us."""
TAIL_FLOOR_US = 1000.0
"""Least p99 bound :func:`suggest_thresholds` suggests (commented out), in us: 2 % of the
default 50 ms control period."""


def suggest_thresholds(run_dir: str | Path, *, margin: str = "5%", inference_factor: float = 10.0) -> str:
    """A threshold file that the run itself passes, with ``margin`` of slack on landing quality
    and ``inference_factor`` x on inference time (timing is the noisy part of a CI machine).

    Pooled per controller: success rate (min), impact velocity median and p95 and time to land
    median (max), the median decision time p50 (max); per sea state: success rate (min).
    Meant to be reviewed and committed as a regression gate: a later run that lands worse, or
    decides ten times slower, fails it.

    The p50 gets ``inference_factor`` x but at least :data:`MEDIAN_FLOOR_US`. The tail (p99)
    is written as a commented-out line (x ``inference_factor``, at least
    :data:`TAIL_FLOOR_US`) for the user to enable: a batched controller's pooled p99 rests on
    one or two timed episodes (~100-200 decisions: their second-largest), so a couple of
    scheduler or page-fault stalls move it ~20x on a loaded VM (a 16 us p99 measured 276 in a
    CI run, a 28 us median's p99 ~3 ms with two workers and the driver on 2 cores).

    Raises:
        ConfigError: ``margin`` is not a tolerance.
        RunDirectoryError: the run directory is not a finished run, or names a controller or
            sea state that no TOML file can hold (a lone surrogate).
    """
    tol = parse_tolerance(margin, "--margin")
    return thresholds_toml(_load_summary(Path(run_dir)), str(run_dir), margin=tol,
                           inference_factor=inference_factor)


def thresholds_toml(summary: dict[str, Any], source: str, *, margin: float = 0.05,
                    inference_factor: float = 10.0) -> str:
    """The text of :func:`suggest_thresholds` for a loaded ``summary`` (of run ``source``).

    Every table key (a controller id, a sea state's name) is written by
    :func:`dockbench.escape.toml_key`, so any name reads back as itself: ``[pid.conditions."ss.3"]``,
    not ``[pid.conditions.ss.3]`` (a table ``3`` in a table ``ss``).

    Args:
        summary: a summary as ``_load_summary`` returns it.
        source: the run directory, named in the file's first comment.
        margin: slack on landing quality, a fraction.
        inference_factor: factor on the median decision time.

    Raises:
        RunDirectoryError: a controller or sea state name holds a lone surrogate.
    """
    from dockbench.errors import RunDirectoryError

    tol = margin

    def key(name: str, what: str) -> str:
        try:
            return toml_key(name)
        except ValueError:
            raise RunDirectoryError(f"{source}: summary.json names {what} {name!r}, which no TOML file can "
                                    "hold (a lone surrogate); the run directory is damaged") from None

    lines = [terminal(f"# dockbench thresholds from {source} (suite {summary['suite']!r}, seed {summary.get('seed')});"),
             f"# landing-quality bounds have {100 * tol:g}% slack, inference time {inference_factor:g}x.",
             "# Regenerate with: dockbench check RUN --write-thresholds FILE", ""]

    def lower(v: float) -> str:  # 4 significant digits, rounded so the run itself still passes
        return _round4(v, decimal.ROUND_FLOOR)

    def upper(v: float) -> str:
        return _round4(v, decimal.ROUND_CEILING)

    for cid, g in summary["controllers"].items():
        ckey = key(cid, "the controller")
        lines.append(f"[{ckey}]")
        lines.append(f"success_rate = {{ min = {lower(max(0.0, g['success_rate'] * (1 - tol)))} }}")
        for metric in ("impact_velocity.median", "impact_velocity.p95", "time_to_land.median"):
            v, _ = _metric_value(g, metric)
            if v is not None:
                lines.append(f'"{metric}" = {{ max = {upper(v * (1 + tol) + 1e-3)} }}')
        p50, p99 = g["inference_us"].get("p50"), g["inference_us"].get("p99")
        if p50 is not None:
            lines.append(f'"inference_us.p50" = {{ max = {upper(max(p50 * inference_factor, MEDIAN_FLOOR_US))} }}')
        if p99 is not None:
            lines.append(f'# "inference_us.p99" = {{ max = {upper(max(p99 * inference_factor, TAIL_FLOOR_US))} }}'
                         "  # the tail: stalls on a busy machine move it several-fold")
        for cond, groups in summary["conditions"].items():
            if cid in groups:
                lines.append(f"\n[{ckey}.conditions.{key(cond, 'the sea state')}]")
                lines.append(f"success_rate = {{ min = {lower(max(0.0, groups[cid]['success_rate'] * (1 - tol)))} }}")
        lines.append("")
    return "\n".join(lines)


def _round4(v: float, rounding: str) -> str:
    """``v`` to 4 significant digits, rounded toward ``rounding`` (never across ``v``)."""
    d = decimal.Context(prec=4, rounding=rounding).create_decimal(decimal.Decimal(v))
    return f"{float(d):.4g}"
