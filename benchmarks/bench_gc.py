"""What Python's cyclic garbage collector costs a run, with and without sparing the objects
that exist when it starts (``dockbench.harness._collector_spared``).

    python benchmarks/bench_gc.py [--controller lqr] [--small 20] [--large 400] [--repeat 5]

Each measurement is a fresh process (a worker's situation: the imports' ~200 000 objects
and nothing else), which runs the controller's offshore episodes in-process once to warm up
(2 per sea state), then ``--small`` and ``--large`` episodes per sea state, either through
``run_items`` (the collector spared: what dockbench does) or through the same tasks with the
collector left as it is (``harness._run_tasks``, which ``run_items`` wraps). ``gc.callbacks``
times every collection by generation. The repetitions alternate the two ways; printed are
the medians of the marginal cost per step, (T_large - T_small) / (steps_large - steps_small),
of the time spent in full (generation 2) collections during the two timed runs, and of the
number of objects the collector tracks when they start.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys

CHILD = r"""
import gc, json, os, sys, time
os.environ.setdefault("OMP_NUM_THREADS", "1")
from dockbench import harness
from dockbench.harness import make_tasks, plan_work, run_items
from dockbench.registry import build_controller, resolve_controller
from dockbench.suites import load_suite

cid, spared, small, large = sys.argv[1], sys.argv[2] == "1", int(sys.argv[3]), int(sys.argv[4])
suite = load_suite("offshore")
spec = resolve_controller(cid)
batchable = {0} if callable(getattr(build_controller(spec), "act_batch", None)) else set()
spent = {0: 0.0, 1: 0.0, 2: 0.0}
start = [0.0]

def timer(phase, info):
    if phase == "start":
        start[0] = time.perf_counter()
    else:
        spent[info["generation"]] += time.perf_counter() - start[0]

def run(n):
    items = plan_work(suite, [spec], set(), episodes=n)
    rows = []
    t0 = time.perf_counter()
    if spared:
        run_items(suite, [spec], items, rows.append, workers=0, batchable=batchable)
    else:
        tasks = make_tasks(items, workers=0, batchable=batchable)
        harness._run_tasks(suite, [spec], items, tasks, rows.append, 0, False)
    return time.perf_counter() - t0, sum(r.steps for r in rows)

run(2)
tracked = len(gc.get_objects())
gc.callbacks.append(timer)
(ts, ss), (tl, sl) = run(small), run(large)
print(json.dumps({"marginal_us": 1e6 * (tl - ts) / (sl - ss), "full_gc_ms": 1e3 * spent[2], "tracked": tracked,
                  "young_gc_ms": 1e3 * (spent[0] + spent[1])}))
"""


def measure(cid: str, spared: bool, small: int, large: int) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, cid, "1" if spared else "0", str(small), str(large)],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--controller", default="lqr")
    ap.add_argument("--small", type=int, default=20, help="episodes per sea state, small run")
    ap.add_argument("--large", type=int, default=400, help="episodes per sea state, large run")
    ap.add_argument("--repeat", type=int, default=5, help="fresh processes per way (alternated)")
    args = ap.parse_args()
    runs: dict[bool, list[dict]] = {True: [], False: []}
    for _ in range(args.repeat):
        for spared in (False, True):
            runs[spared].append(measure(args.controller, spared, args.small, args.large))
    print(f"{args.controller}: offshore, runs of {args.small} and {args.large} episodes per sea state in a fresh "
          f"process; medians of {args.repeat}")
    print(f"{'':28}{'marginal us/step':>18}{'full collections ms':>22}{'young ms':>10}")
    for spared, label in ((False, "collector as it is"), (True, "objects at start spared")):
        r = runs[spared]
        med = {k: statistics.median(x[k] for x in r) for k in r[0]}
        print(f"{label:28}{med['marginal_us']:18.2f}{med['full_gc_ms']:22.1f}{med['young_gc_ms']:10.1f}")
    print(f"objects the collector tracks after the warm-up run: {statistics.median(x['tracked'] for x in runs[False]):.0f}")


if __name__ == "__main__":
    main()
