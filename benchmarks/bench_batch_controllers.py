"""Batched vs one-episode evaluation of the baselines with ``act_batch``: time per episode-step.

    python benchmarks/bench_batch_controllers.py [--episodes 400] [--single 100]
        [--controllers pid,lqr,kf-lqr] [--condition ss4]

Builds ``--episodes`` offshore scenarios (spread evenly over the sea states, or all of one
with ``--condition``, as a harness batch of consecutive items usually is; building them is
not timed), then per controller (built through the registry, as the harness builds it):

* batched: one ``dockbench.batch.run_batch`` over all of them (what a harness batch does,
  including the shadow ``act()`` that samples per-decision latency), timed twice: "cold" with
  a fresh controller, then (the main column) again with the same instance, as the harness
  keeps one controller per process -- kf-lqr's memoized covariance track is then built;
* one-episode: ``dockbench.episode.run_episode`` in a loop over the first ``--single`` of
  them (spread over the sea states too; the per-step cost does not need all of them).

Prints, per episode-step, the wall time of each path (simulation + controller) and the
controller's own share (time inside ``reset_batch``/``act_batch`` vs ``reset``/``act``), with
the ratios, and checks that the batched rows of the looped scenarios agree with the
one-episode rows (success and steps exactly). Numbers on a shared 2-core machine move with
its load.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small matrices: threads only cost
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dockbench.batch import run_batch  # noqa: E402
from dockbench.episode import run_episode  # noqa: E402
from dockbench.registry import build_controller, resolve_controller  # noqa: E402
from dockbench.scenarios import make_scenario  # noqa: E402
from dockbench.suites import load_suite  # noqa: E402


class Timed:
    """Accumulates the wall time of the wrapped bound method."""

    def __init__(self, fn):
        self.fn, self.s = fn, 0.0

    def __call__(self, *a):
        t = time.perf_counter()
        try:
            return self.fn(*a)
        finally:
            self.s += time.perf_counter() - t


def timed(controller, *methods: str) -> list[Timed]:
    out = []
    for m in methods:
        w = Timed(getattr(controller, m))
        setattr(controller, m, w)
        out.append(w)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=400, help="scenarios in the batch")
    ap.add_argument("--single", type=int, default=100, help="scenarios in the one-episode loop")
    ap.add_argument("--controllers", default="pid,lqr,kf-lqr")
    ap.add_argument("--condition", default=None, help="one sea state only (default: all, interleaved)")
    args = ap.parse_args()
    suite = load_suite("offshore")
    conds = [args.condition] if args.condition else [c.name for c in suite.conditions]
    per = -(-args.episodes // len(conds))
    # interleaved over conditions, so any prefix is spread over the sea states
    scs = [make_scenario(suite, c, i) for i in range(per) for c in conds][:args.episodes]
    single_scs = scs[:min(args.single, len(scs))]
    print(f"offshore {'+'.join(conds)}, {len(scs)} scenarios batched / {len(single_scs)} looped; "
          f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}")
    print(f"{'':<10} {'------ whole step (sim + controller), us/step ------':>53}  "
          f"{'---- controller only, us/step ----':>34}")
    print(f"{'controller':<10} {'batched':>9} {'(cold)':>9} {'one-episode':>12} {'ratio':>8}    "
          f"{'batched':>9} {'one-episode':>12} {'ratio':>8}  {'steps':>7} {'rows agree':>10}")
    for cid in args.controllers.split(","):
        spec = resolve_controller(cid.strip())

        def make(spec=spec):
            return build_controller(spec)

        # cold: a fresh controller's first batch (imports aside: a 2-episode batch runs first)
        run_batch(scs[:2], make(), controller_id=spec.id, controller_factory=make)
        controller = make()
        t = time.perf_counter()
        cold = run_batch(scs, controller, controller_id=spec.id, controller_factory=make)
        t_cold = time.perf_counter() - t
        # warm: the same instance again, as the harness keeps one controller per process
        # (its designs and kf-lqr's memoized covariance track already built)
        parts_b = timed(controller, "reset_batch", "act_batch")
        t = time.perf_counter()
        rows = run_batch(scs, controller, controller_id=spec.id, controller_factory=make)
        t_batch = time.perf_counter() - t
        steps_batch = sum(r.steps for r in rows)
        assert [r.comparable() for r in rows] == [r.comparable() for r in cold]

        controller = make()  # warmed alike: one episode per sea state before the timing
        for sc in scs[:len(conds)]:
            run_episode(sc, controller, controller_id=spec.id)
        parts_s = timed(controller, "reset", "act")
        t = time.perf_counter()
        single = [run_episode(sc, controller, controller_id=spec.id) for sc in single_scs]
        t_single = time.perf_counter() - t
        steps_single = sum(r.steps for r in single)

        agree = all(a.success == b.success and a.steps == b.steps for a, b in zip(rows, single))
        us_b, us_s = 1e6 * t_batch / steps_batch, 1e6 * t_single / steps_single
        c_b = 1e6 * sum(p.s for p in parts_b) / steps_batch
        c_s = 1e6 * sum(p.s for p in parts_s) / steps_single
        us_cold = 1e6 * t_cold / steps_batch
        print(f"{spec.id:<10} {us_b:>9.2f} {us_cold:>9.2f} {us_s:>12.2f} {us_s / us_b:>7.1f}x    "
              f"{c_b:>9.2f} {c_s:>12.2f} {c_s / c_b:>7.1f}x  {steps_batch:>7d} {str(agree):>10}")


if __name__ == "__main__":
    main()
