"""Episodes/s of the local process pool vs Ray, scaling with workers, and Ray's per-task cost.

    python benchmarks/bench_backends.py [--episodes 40]

Runs a cheap controller (a PD that needs no solver, so backend overhead shows) on the smoke
suite's scenarios through ``dockbench.harness.run_items`` (local) and
``dockbench.raybackend.run_items_ray`` (a local Ray instance), excluding start-up: each
backend is started and warmed before the clock starts for Ray; the local pool's process
start-up is reported separately. Per-task overhead = (time with 1 episode per task - time
with 64 per task) / (number of extra tasks).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dockbench.harness import WorkItem, run_items  # noqa: E402
from dockbench.registry import ControllerSpec  # noqa: E402
from dockbench.scenarios import scenario_keys  # noqa: E402
from dockbench.suites import load_suite  # noqa: E402

SPEC = ControllerSpec("simple-pd", "tests.fixtures.user_controllers:SimplePD")


def items(suite, n):
    keys = scenario_keys(suite, episodes=n)
    return [WorkItem(0, k) for k in keys]


def timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=40, help="episodes per condition (2 conditions)")
    args = ap.parse_args()
    suite = load_suite("smoke")
    work = items(suite, args.episodes)
    n = len(work)
    print(f"{n} episodes of a PD controller on the smoke suite; {os.cpu_count()} CPUs")
    sink = [].append
    t0 = timed(lambda: run_items(suite, [SPEC], work, sink, workers=0))
    print(f"in process          : {n / t0:8.1f} episodes/s")
    for w in (1, 2):
        t = timed(lambda w=w: run_items(suite, [SPEC], work, sink, workers=w))
        print(f"local pool, {w} worker: {n / t:8.1f} episodes/s (includes ~1 s process start-up)")
    try:
        import ray
    except ImportError:
        print("ray not installed: skipping the Ray rows")
        return
    from dockbench.raybackend import run_items_ray

    env = {"PYTHONPATH": os.pathsep.join(p for p in sys.path if p), "OMP_NUM_THREADS": "1"}
    for w in (1, 2):
        ray.init(num_cpus=w, include_dashboard=False, log_to_driver=False, runtime_env={"env_vars": env})
        run_items_ray(suite, [SPEC], work[:4], sink, workers=w, batch_size=2)  # warm the workers
        rows = []
        for batch in (1, 4, 16, 64):
            t = timed(lambda b=batch, w=w: run_items_ray(suite, [SPEC], work, sink, workers=w, batch_size=b))
            rows.append((batch, t))
            print(f"ray, {w} CPU, batch {batch:3d}: {n / t:8.1f} episodes/s")
        (b1, t1), (b64, t64) = rows[0], rows[-1]
        extra_tasks = n / b1 - n / b64
        print(f"ray, {w} CPU: per-task overhead ~ {1e3 * (t1 - t64) / extra_tasks:.2f} ms")
        ray.shutdown()


if __name__ == "__main__":
    main()
