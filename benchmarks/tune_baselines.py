"""Grid-search a baseline's options on the suite's TRAINING scenarios (never the eval split).

The objective is the worst condition's p95 |impact velocity| over the training episodes, with
each failed episode (timeout, hard impact, ...) counted as 1 m/s, so success comes first;
ties (e.g. every point failing somewhere, worst = 1) are broken by the mean over conditions.
Prints every grid point sorted by the objective; the defaults in ``baselines/`` were chosen
from these tables (see each module's docstring).

    python benchmarks/tune_baselines.py pid --episodes 30
    python benchmarks/tune_baselines.py lqr --grid 'deck_accel_noise=[1,3,10]' --grid 'q_rate=[10,40]'

Uses at most ``--workers`` processes (default 2: the machine is shared).
"""

from __future__ import annotations

import argparse
import ast
import itertools
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from eval_baselines import evaluate  # noqa: E402

DEFAULT_GRIDS: dict[str, dict[str, list]] = {  # around each controller's defaults (a test builds every point)
    "pid": {"kp": [4.0, 6.0, 8.0], "kd": [4.0, 6.0, 8.0], "derivative_filter_s": [0.05, 0.1, 0.15]},
    "lqr": {"deck_accel_noise": [1.0, 3.0, 10.0], "q_rate": [10.0, 40.0, 100.0]},
    "mpc": {"deck_accel_noise": [0.3, 1.0, 3.0], "q_rate": [10.0, 20.0, 40.0]},
    "kf-lqr": {"q_rate": [10.0, 40.0, 100.0], "accel_feedforward": [0.0, 0.5, 1.0]},
    "kf-mpc": {"q_rate": [20.0, 60.0, 100.0], "w_terminal": [0.0, 100.0], "closing_speed_mps": [0.13, 0.2]},
}


def objective(per_condition: dict[str, list]) -> tuple[tuple[float, float], dict]:
    """((worst, mean) of the conditions' p95 |v| with failures as 1 m/s, {cond: (success %, p95)})."""
    table = {}
    for cond, results in per_condition.items():
        v = np.array([r.impact_velocity_mps if r.success else 1.0 for r in results])
        table[cond] = (100.0 * np.mean([r.success for r in results]), float(np.percentile(v, 95)))
    p95s = [p for _, p in table.values()]
    return (max(p95s), float(np.mean(p95s))), table


def _job(args):
    cid, opts, episodes = args
    res = evaluate(cid, split="train", episodes=episodes, options=opts)
    return opts, objective(res)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("controller")
    ap.add_argument("--episodes", type=int, default=30, help="training episodes per condition")
    ap.add_argument("--grid", action="append", default=[], help="key=[values] (replaces the default grid)")
    ap.add_argument("--fixed", action="append", default=[], help="key=value held at every point")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    grid = dict(DEFAULT_GRIDS.get(args.controller, {}))
    if args.grid:
        grid = {}
        for item in args.grid:
            k, _, v = item.partition("=")
            grid[k] = list(ast.literal_eval(v))
    fixed = {}
    for item in args.fixed:
        k, _, v = item.partition("=")
        fixed[k] = ast.literal_eval(v)
    keys = list(grid)
    points = [dict(fixed, **dict(zip(keys, vals))) for vals in itertools.product(*grid.values())]
    print(f"{args.controller}: {len(points)} grid points x {args.episodes} training episodes per condition")
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(_job, [(args.controller, p, args.episodes) for p in points]))
    rows.sort(key=lambda r: r[1][0])
    for opts, ((worst, mean), table) in rows:
        cells = "  ".join(f"{c}:{s:5.1f}% {p:.3f}" for c, (s, p) in table.items())
        print(f"worst p95 {worst:.3f} mean {mean:.3f}  {opts}  |  {cells}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
