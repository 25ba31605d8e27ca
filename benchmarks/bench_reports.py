"""Time to build both reports of an offshore-sized run (target: at most ~15 s on this machine).

    python benchmarks/bench_reports.py                 # synthetic offshore run, 10 controllers
    python benchmarks/bench_reports.py --run-dir DIR   # an existing run directory
    python benchmarks/bench_reports.py --repeat 3 --profile

Without ``--run-dir`` it first writes (untimed) a synthetic run directory shaped like
``dockbench run --suite offshore`` with the ten built-in controllers: 4 sea states x 50
episodes x 10 controllers, 3 stored trajectories per sea state and controller, agents with
training curves (``dockbench.reports.synthetic``). Then, in a fresh process per repetition
(so imports are counted, as in ``dockbench report``), it times ``build_reports`` and the
phases inside it: reading the run, composing the document (incl. the per-sea-state paired
statistics), HTML and PDF rendering.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
from dockbench.reports.content import build_document
from dockbench.reports.html import render_html
from dockbench.reports.pdf import render_pdf
from dockbench.reports.rundata import load_run
from dockbench.rundir import atomic_write_bytes, atomic_write_text
t1 = time.perf_counter()
run = load_run(sys.argv[1])
t2 = time.perf_counter()
doc = build_document(run, built="bench")
t3 = time.perf_counter()
atomic_write_text(run.run_dir / "report.html", render_html(doc))
t4 = time.perf_counter()
atomic_write_bytes(run.run_dir / "report.pdf", render_pdf(doc))
t5 = time.perf_counter()
print(json.dumps({"imports": t1 - t0, "read": t2 - t1, "document": t3 - t2, "html": t4 - t3,
                  "pdf": t5 - t4, "total": t5 - t0, "episodes": len(run.episodes),
                  "controllers": len(run.controller_ids), "summary": run.summary_source}))
"""


def _synthetic(root: Path) -> Path:
    from dockbench.reports.synthetic import make_synthetic_run

    t = time.perf_counter()
    out = make_synthetic_run(root / "offshore-synthetic", suite="offshore")
    print(f"synthetic offshore run written in {time.perf_counter() - t:.1f} s: {out}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run-dir", type=Path, help="an existing run directory (default: a synthetic offshore run)")
    ap.add_argument("--repeat", type=int, default=1, help="repetitions (fresh process each)")
    ap.add_argument("--profile", action="store_true", help="print a cProfile of one in-process build")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = args.run_dir or _synthetic(Path(tmp))
        totals = []
        for i in range(args.repeat):
            t = time.perf_counter()
            out = subprocess.run([sys.executable, "-c", _CHILD, str(run_dir)], capture_output=True, text=True,
                                 check=True)
            wall = time.perf_counter() - t
            r = json.loads(out.stdout.strip().splitlines()[-1])
            totals.append(wall)
            print(f"[{i + 1}] both reports in {wall:.2f} s wall ({r['episodes']} episodes, "
                  f"{r['controllers']} controllers; statistics: {r['summary']}): imports {r['imports']:.2f} s, "
                  f"read {r['read']:.2f} s, document {r['document']:.2f} s, html {r['html']:.2f} s, "
                  f"pdf {r['pdf']:.2f} s")
        print(f"report build time: best {min(totals):.2f} s, worst {max(totals):.2f} s "
              f"(target <= ~15 s); sizes: html {(run_dir / 'report.html').stat().st_size / 1e3:.0f} kB, "
              f"pdf {(run_dir / 'report.pdf').stat().st_size / 1e3:.0f} kB")
        if args.profile:
            import cProfile
            import pstats

            from dockbench.reports import build_reports

            prof = cProfile.Profile()
            prof.runcall(build_reports, run_dir)
            pstats.Stats(prof).sort_stats("cumulative").print_stats(30)


if __name__ == "__main__":
    main()
