"""How this machine's speed moves over time: four probes timed side by side, over and over.

    python benchmarks/bench_spells.py [--minutes 5] [--episodes 100]

Every ~2 s: a pure-Python loop (interpreter-bound, like the paper-style loop of
``bench_throughput.py``), 20 000 numpy operations on 512 numbers (call-overhead-bound, like the
batched core's per-step numpy), one multiply over 64 MB (memory-bound), and dockbench's
harness in this process on the offshore suite (``run_items(workers=0)``, LQR batched,
``--episodes`` per sea state). Prints each probe's time per round, then its fastest, 10th
percentile, median and 90th percentile. On the 2-core VM the first, second and fourth move
together, with brief bursts ~1.5-2x faster than their median: a benchmark that takes the
fastest of a few repetitions catches such a burst more easily with short runs than with long
ones (``bench_throughput.py`` prints medians beside its fastest-run figures for that reason).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

from dockbench.harness import plan_work, run_items  # noqa: E402
from dockbench.registry import resolve_controller  # noqa: E402
from dockbench.suites import load_suite  # noqa: E402


def _py_loop() -> int:
    s = 0
    for i in range(300_000):
        s += i * i
    return s


def _timed_ms(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return 1e3 * (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=5.0)
    ap.add_argument("--episodes", type=int, default=100, help="per sea state, for the harness probe")
    args = ap.parse_args()
    suite = load_suite("offshore")
    spec = resolve_controller("lqr")
    items = plan_work(suite, [spec], set(), episodes=args.episodes)
    run_items(suite, [spec], items, lambda r: None, workers=0, batchable={0})  # imports, kernels, caches
    big, small = np.ones(8_000_000), np.ones(512)
    probes = {"python loop": _py_loop,
              "numpy x 20000 (512)": lambda: [small * 1.5 + small for _ in range(20_000)],
              "numpy 64 MB": lambda: big * 1.5,
              f"harness lqr {4 * args.episodes} ep": lambda: run_items(suite, [spec], items, lambda r: None,
                                                                      workers=0, batchable={0})}
    rows: list[list[float]] = []
    print("  ".join(f"{name:>22s}" for name in probes) + "   (ms)")
    end = time.monotonic() + 60.0 * args.minutes
    while time.monotonic() < end:
        rows.append([_timed_ms(fn) for fn in probes.values()])
        print("  ".join(f"{v:22.0f}" for v in rows[-1]), flush=True)
        time.sleep(2.0)
    a = np.array(rows)
    print(f"{len(rows)} rounds")
    for name, col in zip(probes, a.T):
        lo, p10, med, p90 = col.min(), *np.percentile(col, [10, 50, 90])
        print(f"{name:>22s}: fastest {lo:.0f}, p10 {p10:.0f}, median {med:.0f}, p90 {p90:.0f} ms "
              f"(median / fastest {med / lo:.2f})")


if __name__ == "__main__":
    main()
