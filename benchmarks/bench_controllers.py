"""Per-decision cost of each baseline's act(): p50 / p99 / max in microseconds.

Runs each baseline (built through the registry, as the harness builds it) on a few offshore
scenarios per sea state and times every act() call with ``time.perf_counter_ns`` (as
``run_episode`` does), pooling all decisions. The targets of issue 3 (p50): pid, lqr
<= 20 us; kf-lqr <= 100 us; mpc, kf-mpc <= 1 ms; the oracle may be slower. Numbers on a
shared 2-core machine move with its load: run it idle, and read p50 rather than max.

    python benchmarks/bench_controllers.py [--episodes 3] [--controllers pid,lqr]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small matrices: threads only cost

import numpy as np  # noqa: E402

from dockbench.episode import run_episode  # noqa: E402
from dockbench.registry import build_controller, resolve_controller  # noqa: E402
from dockbench.scenarios import make_scenario  # noqa: E402
from dockbench.suites import load_suite  # noqa: E402

BASELINES = ("pid", "lqr", "mpc", "kf-lqr", "kf-mpc", "oracle-mpc")
TARGET_US = {"pid": 20, "lqr": 20, "kf-lqr": 100, "mpc": 1000, "kf-mpc": 1000}


class _Timed:
    def __init__(self, inner):
        self.inner, self.name = inner, inner.name
        self.ns: list[int] = []

    def reset(self, spec):
        self.inner.reset(spec)

    def act(self, obs):
        t0 = time.perf_counter_ns()
        u = self.inner.act(obs)
        self.ns.append(time.perf_counter_ns() - t0)
        return u

    def episode_info(self):
        info = getattr(self.inner, "episode_info", None)
        return info() if info else {}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", default="offshore")
    ap.add_argument("--episodes", type=int, default=3, help="scenarios per condition")
    ap.add_argument("--controllers", default=",".join(BASELINES))
    args = ap.parse_args(argv)
    suite = load_suite(args.suite)
    scenarios = [make_scenario(suite, c.name, i) for c in suite.conditions for i in range(args.episodes)]
    print(f"act() per decision, {len(scenarios)} {args.suite} scenarios, load {os.getloadavg()[0]:.1f}")
    print(f"{'controller':<12}{'decisions':>10}{'p50 us':>10}{'p99 us':>10}{'max us':>10}{'target p50':>12}")
    for cid in args.controllers.split(","):
        spec = resolve_controller(cid)
        timed = _Timed(build_controller(spec))
        run_episode(scenarios[0], timed, controller_id=spec.id, privileged=spec.privileged)  # warm-up
        timed.ns.clear()
        for sc in scenarios:
            run_episode(sc, timed, controller_id=spec.id, privileged=spec.privileged)
        us = np.asarray(timed.ns) / 1e3
        target = TARGET_US.get(cid)
        print(f"{cid:<12}{us.size:>10d}{np.percentile(us, 50):>10.1f}{np.percentile(us, 99):>10.1f}"
              f"{us.max():>10.0f}{'<= ' + str(target) if target else '(bound)':>12}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
