"""Evaluate baseline controllers on a suite's scenarios and print one table.

Per controller and condition: success %, median and p95 |impact velocity| (landed episodes),
median time to land, median of the episodes' act() p50 (us), solver fallbacks. Episodes run
through ``dockbench.episode.run_episode`` exactly as the harness runs them, on the suite's
common scenarios (``make_scenario``), in one process.

    python benchmarks/eval_baselines.py                          # offshore, eval split, 50/cond
    python benchmarks/eval_baselines.py --split train --episodes 30 --controllers kf-mpc
    python benchmarks/eval_baselines.py --controllers pid --set kp=5 --set kd=4   # options

``--split train`` is what tuning uses; the README/report numbers come from ``--split eval``.
"""

from __future__ import annotations

import argparse
import ast
import json
import sys
import time

import numpy as np

from dockbench.episode import run_episode
from dockbench.registry import ControllerSpec, build_controller, resolve_controller
from dockbench.scenarios import make_scenario
from dockbench.suites import load_suite

BASELINES = ("pid", "lqr", "mpc", "kf-lqr", "kf-mpc", "oracle-mpc")


def evaluate(controller_id: str, suite_name: str = "offshore", *, split: str = "eval",
             episodes: int = 50, conditions: list[str] | None = None,
             options: dict | None = None, start: int = 0) -> dict[str, list]:
    """Run ``episodes`` scenarios per condition; return the EpisodeResults per condition."""
    suite = load_suite(suite_name)
    base = resolve_controller(controller_id)
    spec = ControllerSpec(base.id, base.target, tuple(sorted((options or {}).items())),
                          base.privileged)
    controller = build_controller(spec)
    out: dict[str, list] = {}
    for cond in conditions or [c.name for c in suite.conditions]:
        out[cond] = [run_episode(make_scenario(suite, cond, i, split), controller,
                                 controller_id=spec.id, privileged=spec.privileged)
                     for i in range(start, start + episodes)]
    return out


def summarize(results: list) -> dict[str, float]:
    """Success %, impact median/p95/max, time-to-land median, act p50, fallbacks."""
    landed = [r for r in results if r.landed]
    v = np.array([r.impact_velocity_mps for r in landed]) if landed else np.array([np.nan])
    ttl = np.array([r.time_to_land_s for r in landed]) if landed else np.array([np.nan])
    p50 = np.array([r.inference_us_p50 for r in results if r.inference_us_p50 is not None])
    return {"n": len(results), "success_pct": 100.0 * np.mean([r.success for r in results]),
            "impact_p50": float(np.median(v)), "impact_p95": float(np.percentile(v, 95)),
            "impact_max": float(np.max(v)), "ttl_p50": float(np.median(ttl)),
            "act_us_p50": float(np.median(p50)) if p50.size else float("nan"),
            "fallbacks": int(sum(r.solver_fallbacks for r in results)),
            "failures": sorted({r.failure_reason for r in results if r.failure_reason})}


def _parse_sets(items: list[str]) -> dict:
    opts = {}
    for item in items:
        key, _, text = item.partition("=")
        try:
            opts[key.strip()] = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            opts[key.strip()] = text
    return opts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", default="offshore")
    ap.add_argument("--split", default="eval", choices=("eval", "train"))
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--start", type=int, default=0, help="first scenario index")
    ap.add_argument("--controllers", default=",".join(BASELINES))
    ap.add_argument("--conditions", default=None, help="comma-separated (default: all)")
    ap.add_argument("--set", action="append", default=[], help="controller option key=value")
    ap.add_argument("--json", default=None, help="also write the summaries to this file")
    args = ap.parse_args(argv)
    conds = args.conditions.split(",") if args.conditions else None
    opts = _parse_sets(args.set)
    print(f"suite {args.suite}, split {args.split}, {args.episodes} episodes per condition"
          + (f", options {opts}" if opts else ""))
    header = (f"{'controller':<11}{'cond':<6}{'success%':>9}{'|v| p50':>9}{'|v| p95':>9}"
              f"{'|v| max':>9}{'t_land p50':>11}{'act p50 us':>11}{'fallbk':>7}  failures")
    print(header)
    summaries = {}
    for cid in args.controllers.split(","):
        t0 = time.perf_counter()
        res = evaluate(cid, args.suite, split=args.split, episodes=args.episodes,
                       conditions=conds, options=opts, start=args.start)
        for cond, rs in res.items():
            s = summarize(rs)
            summaries[f"{cid}/{cond}"] = s
            print(f"{cid:<11}{cond:<6}{s['success_pct']:>9.1f}{s['impact_p50']:>9.3f}"
                  f"{s['impact_p95']:>9.3f}{s['impact_max']:>9.3f}{s['ttl_p50']:>11.2f}"
                  f"{s['act_us_p50']:>11.1f}{s['fallbacks']:>7d}  {','.join(s['failures'])}")
        print(f"  ({cid}: {time.perf_counter() - t0:.1f} s wall)", file=sys.stderr)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(summaries, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
