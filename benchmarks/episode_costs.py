"""Where a batched episode's time goes: wall time of the pieces of ``run_items`` per episode.

    python benchmarks/episode_costs.py [--controller lqr] [--episodes 200] [--repeat 3]

Runs the controller on ``episodes`` offshore evaluation scenarios per sea state in this
process (``run_items(workers=0)``, batched when the controller has ``act_batch``), with
timers around the pieces: building the scenarios, setting up the batch (plants, deck
bank), sampling the deck, the touchdown search, and the batch's steps (which contain the
deck blocks after the first and the searches). The fastest of ``--repeat`` runs is printed
as us per episode and per step; what the pieces leave is the controller, the shadow
latency measurement and the results. The cyclic garbage collector's time (``gc.callbacks``)
is a piece too, wherever it falls. (cProfile, ``profile_harness.py``, names the
functions, but its overhead distorts a loop of small numpy calls.)
"""

from __future__ import annotations

import argparse
import collections
import gc
import time

from dockbench import batch, dynamics, harness, waves
from dockbench.harness import WorkItem, run_items
from dockbench.registry import build_controller, resolve_controller
from dockbench.scenarios import scenario_keys
from dockbench.suites import load_suite

PIECES = [(harness, "make_scenarios", "scenarios (make_scenarios)"),
          (batch.BatchLandingSim, "__init__", "batch set-up (plants, deck bank)"),
          (waves.DeckBatch, "on_grid", "deck sampling (DeckBatch.on_grid)"),
          (dynamics.ExactPlant, "locate", "touchdown search (ExactPlant.locate)"),
          (dynamics.ExactPlant, "state_at", "touchdown state (ExactPlant.state_at)"),
          (batch.BatchLandingSim, "step", "batch steps, searches included")]


def _timed(fn, label, acc):
    def wrapper(*args, **kwargs):
        t = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            acc[label] += time.perf_counter() - t
    return wrapper


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", default="lqr")
    ap.add_argument("--episodes", type=int, default=200, help="per sea state")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--batch-size", type=int, default=None,
                    help="episodes per batch (default: the harness's, up to harness.MAX_BATCH)")
    args = ap.parse_args()
    suite = load_suite("offshore")
    specs = [resolve_controller(args.controller)]
    items = [WorkItem(0, k, False) for k in scenario_keys(suite, episodes=args.episodes)]
    batchable = {0} if callable(getattr(build_controller(specs[0]), "act_batch", None)) else set()
    kw = {"workers": 0, "batch_size": args.batch_size, "batchable": batchable}
    run_items(suite, specs, items[:8], lambda r: None, **kw)  # imports and first-use caches
    acc: collections.Counter = collections.Counter()
    cls = type(build_controller(specs[0]))
    pieces = PIECES + ([(cls, "reset_batch", "controller reset_batch"), (cls, "act_batch", "controller act_batch"),
                        (cls, "act", "shadow act (latency samples)")] if batchable else
                       [(cls, "reset", "controller reset"), (cls, "act", "controller act")])
    pieces.append((batch, "finish_result", "episode rows (finish_result)"))
    for owner, name, label in pieces:
        setattr(owner, name, _timed(getattr(owner, name), label, acc))
    gc_label = "garbage collection (gc.callbacks)"
    gc_start = [0.0]

    def gc_timer(phase, info):
        if phase == "start":
            gc_start[0] = time.perf_counter()
        else:
            acc[gc_label] += time.perf_counter() - gc_start[0]

    gc.callbacks.append(gc_timer)
    pieces.append((None, None, gc_label))
    best = None
    for _ in range(args.repeat):
        acc.clear()
        out: list = []
        t0 = time.perf_counter()
        run_items(suite, specs, items, out.append, **kw)
        total = time.perf_counter() - t0
        if best is None or total < best[0]:
            best = (total, dict(acc), len(out), sum(r.steps for r in out))
    total, timed, episodes, steps = best
    print(f"{args.controller}: {episodes} episodes, {steps} steps ({steps / episodes:.0f} per episode); "
          f"fastest of {args.repeat}: {1e6 * total / episodes:.0f} us per episode, {1e6 * total / steps:.2f} us per step")
    for _, _, label in pieces:
        v = timed.get(label, 0.0)
        print(f"  {label:40s} {1e6 * v / episodes:7.0f} us/episode {1e6 * v / steps:6.2f} us/step")


if __name__ == "__main__":
    main()
