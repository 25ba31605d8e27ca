"""Load: a run of many episodes of the cheap controllers, with the memory it takes.

    python benchmarks/bench_load.py [--episodes 5000] [--controllers pid,lqr,kf-lqr]

Runs ``dockbench run --suite smoke --episodes N`` (2 sea states -> 2N episodes per
controller) in a subprocess and samples the resident memory of the driver and of its
worker processes every 0.5 s (from /proc): prints episodes/s and the peak RSS of each, and
the RSS of the driver at 25 / 50 / 75 / 100 % of the run (steady memory = no growth).
"""

from __future__ import annotations

import argparse
import os
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def rss_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except (FileNotFoundError, ProcessLookupError):
        pass
    return 0.0


def children(pid: int) -> list[int]:
    out = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                if int((p / "stat").read_text().split(") ")[1].split()[1]) == pid:
                    out.append(int(p.name))
            except (FileNotFoundError, IndexError, ValueError):
                continue
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=5000, help="per sea state (smoke has 2)")
    ap.add_argument("--controllers", default="pid,lqr,kf-lqr")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "dockbench.cli", "run", "--suite", "smoke", "--controllers", args.controllers,
               "--episodes", str(args.episodes), "--out", str(out), "--no-report", "--no-progress"]
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        peak_driver, peak_worker, trace = 0.0, 0.0, []
        total = 2 * args.episodes * len(args.controllers.split(","))
        while proc.poll() is None:
            d = rss_mb(proc.pid)
            peak_driver = max(peak_driver, d)
            tree = children(proc.pid)
            tree += [g for c in tree for g in children(c)]
            peak_worker = max([peak_worker] + [rss_mb(c) for c in tree])
            done = 0
            if (out / "results.sqlite").exists():
                try:
                    with sqlite3.connect(out / "results.sqlite", timeout=0.2) as db:
                        done = db.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]
                except sqlite3.OperationalError:
                    pass
            trace.append((done / total, d))
            time.sleep(0.5)
        dt = time.perf_counter() - t0
        if proc.returncode:
            print(proc.stderr.read())
            raise SystemExit(proc.returncode)
    print(f"{total} episodes ({args.controllers}, smoke suite) in {dt:.1f} s = {total / dt:.0f} episodes/s, "
          f"{os.cpu_count()} CPUs")
    print(f"peak RSS: driver {peak_driver:.0f} MB, largest worker {peak_worker:.0f} MB")
    for q in (0.25, 0.5, 0.75, 1.0):
        near = [d for f, d in trace if f >= q - 0.05]
        print(f"driver RSS at {int(q * 100):3d} % of the episodes: {near[0] if near else float('nan'):.0f} MB")


if __name__ == "__main__":
    main()
