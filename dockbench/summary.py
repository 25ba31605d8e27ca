"""summary.json: the statistics of a run, derived from its store alone.

Owns: grouping episodes per controller and per condition, the statistics of each group
(``dockbench.stats``), paired comparisons against a reference controller, and the JSON
contract that reports and ``dockbench check`` rely on::

    {"suite": str, "seed": int, "reference": ID, "statistics": STATISTICS_VERSION,
     "controllers": {ID: GROUP}, "conditions": {CONDITION: {ID: GROUP}},
     "paired": {"all": {ID: {"wilcoxon_p", "holm_p", "direction" (+1: ID lands softer than the
                             reference by the test's signed ranks), "poi", "poi_ci95", "n",
                             "n_differing", "median_difference_mps"}}}}
    GROUP = {"privileged": bool, "episodes": int, "success_rate": float,
             "success_ci95": [lo, hi], "landed_rate": float, "failures": {reason: n},
             "impact_velocity": STATS, "time_to_land": STATS, "uav_velocity": STATS,
             "control_effort": STATS,
             "inference_us": {"p50", "p50_ci95", "p99", "max", "measurements", "decisions"},
             "solver_fallbacks": int}
    STATS = {"n", "median", "mean", "iqm", "p95", "ci95" (of the median), "<stat>_ci95"}
    an interval is [lo, hi], or null where the sample gives none, and an end the sample
    cannot give is null ([lo, null]: a p95 from fewer than 72 values has no upper end)

Impact velocity, time to land and touchdown velocities are over *landed* episodes (they do
not exist otherwise); the success rate and the paired tests count every episode. Paired comparisons are pooled
over sea states (probability of improvement averages per-sea-state estimates); reports
break them down per sea state from the store. Bootstrap
seeds derive from the suite seed, so rebuilding a summary gives identical intervals. Does
not own: reading files other than the store and manifest, or presentation.
"""

from __future__ import annotations

import math
import zlib
from collections import Counter, defaultdict
from typing import Any

import numpy as np

from dockbench import stats
from dockbench.store import ResultStore

__all__ = ["build_summary", "group_stats", "check_summary", "METRIC_PATHS", "STATISTICS_VERSION"]

STATISTICS_VERSION = 2
"""How the statistics are computed; a summary.json with another (or none) is stale, and
reports and ``dockbench check`` rebuild it from the store. 2: order-statistic intervals for
medians and p95s, Holm with the privileged bound apart (1, unmarked: bootstrap intervals)."""

_METRICS = {
    "impact_velocity": "impact_velocity_mps",
    "time_to_land": "time_to_land_s",
    "uav_velocity": "uav_velocity_mps",
    "control_effort": "control_effort_mps2",
}

METRIC_PATHS = (
    ["success_rate", "landed_rate", "episodes", "solver_fallbacks"]
    + [f"{m}.{s}" for m in _METRICS for s in ("median", "mean", "iqm", "p95")]
    + ["inference_us.p50", "inference_us.p99", "inference_us.max"]
)
"""Scalar metric paths a threshold file may name (dotted keys of a GROUP)."""


def _seed(base: int, *parts: str) -> int:
    return (base + zlib.crc32("/".join(parts).encode())) % (2**32)


def group_stats(rows: list[dict[str, Any]], *, privileged: bool, seed: int,
                timings: dict[tuple[str, int], np.ndarray] | None = None) -> dict[str, Any]:
    """Statistics of one group of episode rows (one controller, one or all conditions).

    ``timings`` holds this controller's per-decision latencies by (condition, scenario), for
    the rows that measured them; see :func:`inference_stats`.

    Args:
        rows: The group's episode rows (``ResultStore.episodes``).
        privileged: The controller is a privileged bound (recorded in the group).
        seed: Seed of the bootstrap intervals (each metric uses ``seed + i``).
        timings: Per-decision latencies (us) by (condition, scenario); None for none.

    Returns:
        The GROUP of the module docstring's schema: ``privileged``, ``episodes``,
            ``success_rate`` with its Wilson ``success_ci95``, ``landed_rate``, ``failures``
            (count per reason), ``solver_fallbacks``, the :func:`dockbench.stats.describe`
            of impact velocity (m/s), time to land (s) and UAV speed (m/s) over landed
            episodes and of control effort (m/s^2) over all, and ``inference_us``.
    """
    n = len(rows)
    succ = sum(1 for r in rows if r["success"])
    out: dict[str, Any] = {
        "privileged": privileged,
        "episodes": n,
        "success_rate": succ / n if n else 0.0,
        "success_ci95": list(stats.wilson_interval(succ, n)),
        "landed_rate": sum(1 for r in rows if r["landed"]) / n if n else 0.0,
        "failures": dict(sorted(Counter(r["failure_reason"] for r in rows if r["failure_reason"]).items())),
        "solver_fallbacks": int(sum(r["solver_fallbacks"] or 0 for r in rows)),
    }
    for i, (name, col) in enumerate(_METRICS.items()):
        values = [abs(r[col]) if name == "uav_velocity" else r[col]
                  for r in rows if r["landed"] or name == "control_effort"]
        out[name] = stats.describe([v for v in values if v is not None], seed=seed + i)
    out["inference_us"] = inference_stats(rows, timings or {})
    return out


_NO_TIMING = {"p50": None, "p50_ci95": None, "p99": None, "max": None, "measurements": 0, "decisions": 0}


def inference_stats(rows: list[dict[str, Any]], timings: dict[tuple[str, int], np.ndarray]) -> dict[str, Any]:
    """Per-decision latency of a group of one controller's rows.

    ``timings`` maps (condition, scenario) to the samples of this controller's timed episodes.

    Each timed episode is one measurement -- a batch's episodes share the one its shadow
    controller made, so only the episode that owns samples in ``timings`` counts:
    ``p50`` is the median over measurements of their median decision (its CI is over
    measurements, not copies); ``p99`` and ``max`` pool every timed decision of the group.
    ``measurements`` and ``decisions`` say how much went in (a CI needs
    ``MIN_CI_MEASUREMENTS``); a
    group without a measurement of its own (a sea state whose batch was timed along an episode
    of another) has none. A store without samples (written
    before they were kept) falls back to the rows' columns: the median of the per-episode
    p99s, over every row.
    """
    owned = [(r, timings[(r["condition"], r["scenario"])]) for r in rows
             if (r["condition"], r["scenario"]) in timings]
    if timings and not owned:  # e.g. a sea state whose batch was timed along another's episode
        return dict(_NO_TIMING)
    if owned:
        p50s = np.array([float(np.median(us)) for _, us in owned])
        pooled = np.concatenate([us for _, us in owned]).astype(float)
        return {"p50": float(np.median(p50s)), "p50_ci95": _median_ci(p50s),
                "p99": float(np.percentile(pooled, 99)), "max": float(pooled.max()),
                "measurements": len(owned), "decisions": int(pooled.size)}
    p50s = np.array([r["inference_us_p50"] for r in rows if r["inference_us_p50"] is not None])
    if not p50s.size:
        return dict(_NO_TIMING)
    return {"p50": float(np.median(p50s)), "p50_ci95": _median_ci(p50s),
            "p99": float(np.percentile([r["inference_us_p99"] for r in rows
                                        if r["inference_us_p99"] is not None], 50)),
            "max": float(max(r["inference_us_max"] for r in rows if r["inference_us_max"] is not None)),
            "measurements": int(p50s.size), "decisions": None}


_COUNT_MAX = 2**63 - 1


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _interval(v: Any) -> bool:
    return isinstance(v, list) and len(v) == 2 and all(x is None or _number(x) for x in v)


_KINDS: dict[str, Any] = {
    "a number": _number,
    "a number or null": lambda v: v is None or _number(v),
    "a rate in [0, 1]": lambda v: _number(v) and 0 <= v <= 1,
    "a count (an integer >= 0)": lambda v: type(v) is int and 0 <= v <= _COUNT_MAX,
    "a count or null": lambda v: v is None or type(v) is int and 0 <= v <= _COUNT_MAX,
    "true or false": lambda v: isinstance(v, bool),
    "a string": lambda v: isinstance(v, str),
    "a string or null": lambda v: v is None or isinstance(v, str),
    "an interval [lo, hi] or null": lambda v: v is None or _interval(v),
    "an interval [lo, hi]": _interval,
}
_STATS = {"n": "a count (an integer >= 0)", "ci95": "an interval [lo, hi] or null",
          **{k: "a number or null" for k in ("median", "mean", "iqm", "p95")},
          **{f"{k}_ci95": "an interval [lo, hi] or null" for k in ("median", "mean", "iqm", "p95")}}
_INFERENCE = {"p50": "a number or null", "p99": "a number or null", "max": "a number or null",
              "p50_ci95": "an interval [lo, hi] or null", "measurements": "a count (an integer >= 0)",
              "decisions": "a count or null"}
_GROUP = {"privileged": "true or false", "episodes": "a count (an integer >= 0)",
          "success_rate": "a rate in [0, 1]", "success_ci95": "an interval [lo, hi]",
          "landed_rate": "a rate in [0, 1]", "failures": {}, "solver_fallbacks": "a count (an integer >= 0)",
          **{m: _STATS for m in _METRICS}, "inference_us": _INFERENCE}
"""A GROUP of the module docstring: every key required; in a STATS or inference table the
keys are optional (a reader takes a missing one as null) except inference_us p50 and p99."""
_REQUIRED_INFERENCE = ("p50", "p99")
_TOP = {"suite": "a string", "seed": "a count (an integer >= 0)", "reference": "a string or null",
        "statistics": "a count (an integer >= 0)"}


def check_summary(doc: Any, where: str) -> dict[str, Any]:
    """``doc`` if it has the shape and types readers rely on (the module docstring's schema:
    controllers and conditions of GROUPs, their STATS, the paired table), else
    RunDirectoryError naming the key and what it must be: a damaged file is one clear error,
    not a traceback in whichever reader meets it first.

    Args:
        doc: the parsed summary.json.
        where: the file, for the message.

    Returns:
        ``doc``, unchanged.

    Raises:
        RunDirectoryError: a key is missing or of the wrong type.
    """
    from dockbench.errors import RunDirectoryError

    def bad(what: str) -> RunDirectoryError:
        return RunDirectoryError(f"{where} is not a dockbench summary ({what}); the run directory "
                                 "is damaged")

    def table(name: str, t: Any, schema: dict[str, Any], required: Any) -> None:
        if not isinstance(t, dict):
            raise bad(f"{name} is not a statistics table")
        for key in required:
            if key not in t:
                raise bad(f"{name or 'the summary'} has no {key!r}")
        for key, v in t.items():
            kind, path = schema.get(key), f"{name}.{key}" if name else key
            if isinstance(kind, dict):
                if kind:
                    table(path, v, kind, _REQUIRED_INFERENCE if kind is _INFERENCE else ())
                elif not (isinstance(v, dict) and all(_KINDS["a count (an integer >= 0)"](n) for n in v.values())):
                    raise bad(f"{path} must be a table of counts")
            elif kind is not None and not _KINDS[kind](v):
                raise bad(f"{path} must be {kind}, got {type(v).__name__}")

    if not isinstance(doc, dict) or not isinstance(doc.get("controllers"), dict):
        raise bad("no 'controllers' table")
    table("", {k: doc[k] for k in _TOP if k in doc}, _TOP, ("suite",))
    conditions = doc.get("conditions")
    if not isinstance(conditions, dict) or not all(isinstance(v, dict) for v in conditions.values()):
        raise bad("'conditions' must map sea states to tables of controllers")
    groups = [(f"controllers.{c}", g) for c, g in doc["controllers"].items()]
    groups += [(f"conditions.{k}.{c}", g) for k, v in conditions.items() for c, g in v.items()]
    for name, g in groups:
        table(name, g, _GROUP, _GROUP)
    paired = doc.get("paired", {})
    pooled = paired.get("all", {}) if isinstance(paired, dict) else None
    if not isinstance(pooled, dict):
        raise bad("'paired' must be a table like {\"all\": {ID: {...}}}")
    for cid, p in pooled.items():
        if not (isinstance(p, dict) and all(v is None or _number(v) or _interval(v) for v in p.values())):
            raise bad(f"paired.all.{cid} must be a table of numbers")
    return doc


MIN_CI_MEASUREMENTS = 6
"""Fewest latency measurements a p50 interval comes from: the interval is the distribution-free
one of order statistics (``scipy.stats.quantile_test``), which covers the median with
probability >= 95 % whatever the distribution of the measurements, and the widest it can be,
the sample's range, covers it with probability 1 - 2 x 0.5^n -- below 95 % for n < 6. (A
bootstrap percentile interval covers less than 95 % at such sizes; a batched controller on
two workers is timed twice.)"""


def _median_ci(values: np.ndarray) -> list[float] | None:
    """Distribution-free 95 % interval of the median of latency measurements (order
    statistics, not resampled); None from fewer than ``MIN_CI_MEASUREMENTS`` (one batch is
    one measurement)."""
    if values.size < MIN_CI_MEASUREMENTS:
        return None
    return stats.quantile_interval(values, 0.5)


def _paired(by_ctrl: dict[str, list[dict]], reference: str, seed: int,
            privileged: set[str] = frozenset()) -> dict[str, Any]:
    """Each controller vs the reference on the scenarios both ran (impact velocity, lower is
    better); Holm corrects the real controllers as one family, the ``privileged`` apart."""
    def values(rows):
        return {(r["condition"], r["scenario"]):
                (r["impact_velocity_mps"] if r["landed"] and r["impact_velocity_mps"] is not None
                 else math.inf) for r in rows}

    ref = values(by_ctrl[reference])
    out: dict[str, Any] = {}
    names = [c for c in by_ctrl if c != reference]
    raw_p = {}
    for cid in names:
        mine = values(by_ctrl[cid])
        common = sorted(set(ref) & set(mine))
        a = [mine[k] for k in common]
        b = [ref[k] for k in common]
        stat, p, used = stats.paired_wilcoxon(a, b) if common else (0.0, 1.0, 0)
        conds = sorted({k[0] for k in common})
        by_task_a = [[mine[k] for k in common if k[0] == c] for c in conds]
        by_task_b = [[ref[k] for k in common if k[0] == c] for c in conds]
        poi = (stats.probability_of_improvement(by_task_a, by_task_b, seed=seed, n_resamples=500)
               if conds else {"poi": None, "ci95": None})
        out[cid] = {"n": len(common), "n_differing": used, "wilcoxon_p": p,
                    "direction": stats.paired_direction(a, b) if common else 0,
                    "poi": poi["poi"], "poi_ci95": poi["ci95"],
                    "median_difference_mps": _median_diff(a, b)}
        raw_p[cid] = p
    for cid, adj in stats.holm_apart(raw_p, set(privileged)).items():
        out[cid]["holm_p"] = adj
    return out


def _median_diff(a: list[float], b: list[float]) -> float | None:
    d = [x - y for x, y in zip(a, b) if math.isfinite(x) and math.isfinite(y)]
    return float(np.median(d)) if d else None


def build_summary(store: ResultStore, manifest: dict[str, Any], *, reference: str | None = None) -> dict[str, Any]:
    """The summary dict of a run (see the module docstring for the schema).

    Args:
        store: The run's results store.
        manifest: The run's manifest (``dockbench.rundir.read_manifest``): its suite, seed and
            controllers (order and privileged flags).
        reference: The controller the paired comparisons are made against; None picks the
            first of kf-mpc, mpc, lqr, pid present, else the first non-privileged one (else
            the first).

    Returns:
        The summary: suite name, seed, statistics version, conditions' metadata, a GROUP per
            controller pooled and per condition, the reference and the paired table (empty
            with a single controller or a reference without episodes).

    Raises:
        RunDirectoryError: the store cannot be read or holds damaged latencies.
    """
    suite = manifest["suite"]
    seed = int(suite["suite"]["seed"])
    privileged = {c["id"]: bool(c.get("privileged")) for c in manifest["controllers"]}
    order = [c["id"] for c in manifest["controllers"]]
    rows = store.episodes()
    timings: dict[str, dict[tuple[str, int], np.ndarray]] = defaultdict(dict)  # per controller
    for (cid, cond, scenario), us in store.decision_times().items():
        timings[cid][(cond, scenario)] = us
    by_ctrl: dict[str, list[dict]] = defaultdict(list)
    by_cond: dict[str, dict[str, list[dict]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        by_ctrl[r["controller"]].append(r)
        by_cond[r["condition"]][r["controller"]].append(r)
    present = [c for c in order if c in by_ctrl] + sorted(set(by_ctrl) - set(order))
    summary: dict[str, Any] = {
        "suite": suite["suite"]["name"], "seed": seed, "statistics": STATISTICS_VERSION,
        "conditions_meta": {c["name"]: {k: c[k] for k in ("hs_m", "tp_s", "gamma", "description")}
                            for c in suite["conditions"]},
        "controllers": {cid: group_stats(by_ctrl[cid], privileged=privileged.get(cid, False),
                                         seed=_seed(seed, cid), timings=timings.get(cid)) for cid in present},
        "conditions": {},
    }
    cond_order = [c["name"] for c in suite["conditions"]]
    for cond in [c for c in cond_order if c in by_cond]:
        summary["conditions"][cond] = {
            cid: group_stats(by_cond[cond][cid], privileged=privileged.get(cid, False),
                             seed=_seed(seed, cid, cond), timings=timings.get(cid))
            for cid in present if cid in by_cond[cond]}
    reference = reference or _default_reference(present, privileged)
    summary["reference"] = reference
    if reference in by_ctrl and len(present) > 1:
        summary["paired"] = {"all": _paired(by_ctrl, reference, _seed(seed, "paired"),
                                            {c for c in present if privileged.get(c)})}
    else:
        summary["paired"] = {}
    return summary


def _default_reference(present: list[str], privileged: dict[str, bool]) -> str | None:
    """The first non-privileged controller in the preference list, else the first present."""
    for cid in ("kf-mpc", "mpc", "lqr", "pid"):
        if cid in present:
            return cid
    for cid in present:
        if not privileged.get(cid):
            return cid
    return present[0] if present else None
