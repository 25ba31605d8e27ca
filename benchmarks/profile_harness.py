"""Where the harness spends its time: cProfile of ``run_items`` in-process on offshore scenarios.

    python benchmarks/profile_harness.py [--controller lqr] [--episodes 200] [--top 25]

Runs the controller on ``episodes`` evaluation scenarios per offshore sea state through
``dockbench.harness.run_items(..., workers=0)`` (batched when the controller has
``act_batch``), after a small warm-up so imports do not count, and prints us/step and the
functions with the most internal time.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time

from dockbench.harness import WorkItem, run_items
from dockbench.registry import resolve_controller
from dockbench.scenarios import scenario_keys
from dockbench.suites import load_suite


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", default="lqr")
    ap.add_argument("--episodes", type=int, default=200, help="per sea state")
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--sort", default="tottime", help="pstats sort key (tottime, cumulative)")
    args = ap.parse_args()
    suite = load_suite("offshore")
    keys = scenario_keys(suite, episodes=args.episodes)
    specs = [resolve_controller(args.controller)]
    items = [WorkItem(0, k, False) for k in keys]
    run_items(suite, specs, items[:8], lambda r: None, workers=0, batch_size=256)  # warm-up
    out = []
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    run_items(suite, specs, items, out.append, workers=0, batch_size=256)
    prof.disable()
    elapsed = time.perf_counter() - t0
    steps = sum(r.steps for r in out)
    print(f"{args.controller}: {len(out)} episodes, {steps} steps, {elapsed:.2f} s, "
          f"{1e6 * elapsed / steps:.2f} us/step (profiled)")
    pstats.Stats(prof).sort_stats(args.sort).print_stats(args.top)


if __name__ == "__main__":
    main()
