"""The batched core: steps/s and memory for large batches, identical rows to the single path.

    python benchmarks/bench_batch.py [--episodes 10000]

Builds N offshore scenarios (ss4), runs a batched PD (tests/fixtures BatchPD) through
``dockbench.batch.run_batch`` and reports: scenario-building time, batched stepping
(episode-steps/s), peak RSS of the process (ru_maxrss), and for a sample of 50 episodes that
the rows equal the one-episode path's.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dockbench.batch import run_batch  # noqa: E402
from dockbench.episode import run_episode  # noqa: E402
from dockbench.scenarios import make_scenario  # noqa: E402
from dockbench.suites import load_suite  # noqa: E402
from tests.fixtures.user_controllers import BatchPD  # noqa: E402


def rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=10000)
    args = ap.parse_args()
    suite = load_suite("offshore")
    base = rss_mb()
    t = time.perf_counter()
    scs = [make_scenario(suite, "ss4", i) for i in range(args.episodes)]
    t_build = time.perf_counter() - t
    print(f"{args.episodes} scenarios built in {t_build:.1f} s; peak RSS {rss_mb():.0f} MB (start {base:.0f} MB)")
    t = time.perf_counter()
    rows = run_batch(scs, BatchPD(), controller_id="pd", controller_factory=BatchPD)
    dt = time.perf_counter() - t
    steps = sum(r.steps for r in rows)
    print(f"batched run: {steps} episode-steps in {dt:.2f} s = {steps / dt / 1e6:.2f} M steps/s "
          f"({1e6 * dt / steps:.2f} us per episode-step); peak RSS {rss_mb():.0f} MB")
    sample = scs[:50]
    single = [run_episode(sc, BatchPD(), controller_id="pd").comparable() for sc in sample]
    same = single == [r.comparable() for r in rows[:50]]
    print(f"first 50 rows identical to the one-episode path: {same}")
    print(f"success {sum(r.success for r in rows) / len(rows):.1%}")


if __name__ == "__main__":
    main()
