"""Marginal cost per control step: a paper-style loop vs dockbench's harness, side by side.

    python benchmarks/bench_throughput.py [--controllers ppo,lqr] [--small 10] [--large 40]

(a) The paper-style loop, written here: for each scenario, every control step integrates the
    plant with ``scipy.integrate.solve_ivp(method="LSODA")`` with a terminal touchdown event
    (as the seed paper and its released code do), and the decision is a torch forward of a
    32-32-16 tanh MLP (for a learned policy) or a numpy LQR law (for LQR).
(b) dockbench's harness: ``dockbench.harness.run_items`` with one worker process (like the
    loop: one process computing), the controller batched when it has ``act_batch`` -- what
    ``dockbench run`` does between validating the input and writing the summary -- and the
    same in this process (``workers=0``), which this machine times with less noise;
(c) the whole ``dockbench run --suite offshore --controllers ID --workers 1`` as a user runs
    it, reports off: (b) plus the SQLite store and the bootstrap statistics of summary.json,
    which grow with the number of episodes and so do not cancel.

Each controller's section runs in a process of its own, as users' separate ``dockbench run``s
do, so nothing one section leaves behind (torch in the driver, its imports, its memory, the
fork server) can weigh on the next: at ``6ad6eb5``, both in one process, the LQR worker line
once came out at 22-32x, and LQR alone right after at 64-71x (whether the PPO section was the
cause is not established).

Both run the offshore suite's scenarios, at two sizes (episodes per condition); the marginal
cost per step is (T_large - T_small) / (steps_large - steps_small), so start-up (imports,
process start, scenario building that does not scale) cancels. Every timed run is repeated
``--repeat`` times, the repetitions interleaved (each round times every side at both sizes,
so the VM's slow and fast spells fall on all sides alike), and the fastest taken, on all
sides alike. Their ratio is printed, what does not scale (the small run's time less its steps
at the marginal cost) with the spread of the small run's time over the repetitions -- on a
noisy machine a start-up that moves by as much as the large run's marginal part makes the
ratio noisy -- and the steps/s of the batched core alone (BatchLandingSim with a constant command).

The fastest of the repetitions favours the side whose runs are short, and a start-up that
happens to be fast in the small run: on the 2-core VM the speed has brief bursts well above its
usual (``python benchmarks/bench_spells.py``: over 3-5 minutes a pure-Python loop's fastest round
took half its median time, a 400-episode in-process LQR run's fastest 0.63-0.83 of its median),
which a 0.4 s dockbench run can fall into and a 20 s paper-style run only averages over. So
each line also prints the marginal cost and ratio from the *median* run of each size
(``medians``): the ratio of the sides' usual speeds. A median run of one size can still come
from another round than the median run of the other (a fast small run and a slow large run make
a dear marginal cost), so each line is also paired by round: in each round, each side's marginal
cost from its two runs of that round (adjacent in time) and the ratio of the sides' costs of
that round (minutes apart), with the median and the range of those ratios over the rounds.
"""

from __future__ import annotations

import argparse
import os
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

os.environ.setdefault("OMP_NUM_THREADS", "1")

from dockbench.scenarios import make_scenario, scenario_keys  # noqa: E402
from dockbench.suites import load_suite  # noqa: E402


def _paper_episode(sc, decide) -> int:
    """One episode the seed paper's way; returns the number of control steps."""
    d = sc.suite.dynamics
    p = sc.plant
    dt, u_lo, u_hi = d.dt_s, d.u_min_mps2, d.u_max_mps2
    deck = sc.deck
    x = np.array([sc.z0_m, sc.vz0_mps])
    t = 0.0
    for k in range(sc.suite.max_steps):
        h = x[0] - deck.position(t)
        u = min(max(decide(h, x[1], t), u_lo), u_hi)

        def rhs(_t, y, u=u):
            return [y[1], p.thrust_gain * u - p.g_mps2 - p.c_v * y[1] - p.c_z * y[0]]

        def contact(tt, y, t0=t):
            return y[0] - deck.position(t0 + tt)

        contact.terminal, contact.direction = True, -1
        sol = solve_ivp(rhs, (0.0, dt), x, method="LSODA", events=contact)
        x = sol.y[:, -1]
        t += dt
        if sol.t_events[0].size:
            return k + 1
    return sc.suite.max_steps


def _mlp_policy(seed: int = 0):
    import torch

    torch.set_num_threads(1)
    torch.manual_seed(seed)
    net = torch.nn.Sequential(torch.nn.Linear(2, 32), torch.nn.Tanh(), torch.nn.Linear(32, 32), torch.nn.Tanh(),
                              torch.nn.Linear(32, 16), torch.nn.Tanh(), torch.nn.Linear(16, 3))
    levels = np.array([10.81, 9.81, 8.81])
    pd = np.array([-0.8, -1.6])  # a stand-in policy that lands: the torch forward is what is timed

    def decide(h, v, t):
        with torch.no_grad():
            net(torch.tensor([[h, v]], dtype=torch.float32))
        return 9.81 + float(pd @ [h - 0.3, v + 0.3]) if h > 0 else levels[1]

    return decide


def _lqr_policy():
    k = np.array([20.0, 8.9])

    def decide(h, v, t):
        return 9.81 - float(k @ [h - max(3.0 - 0.5 * t, 0.0), v + 0.5])

    return decide


def paper_loop(suite, n: int, kind: str) -> tuple[float, int]:
    keys = scenario_keys(suite, episodes=n)
    decide = _mlp_policy() if kind == "mlp" else _lqr_policy()
    t0 = time.perf_counter()
    steps = 0
    for key in keys:
        steps += _paper_episode(make_scenario(suite, key.condition, key.index), decide)
    return time.perf_counter() - t0, steps


def dockbench_run(cid: str, n: int) -> tuple[float, int]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "dockbench.cli", "run", "--suite", "offshore", "--controllers", cid,
               "--episodes", str(n), "--workers", "1", "--out", str(out), "--no-report", "--no-progress"]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        dt = time.perf_counter() - t0
        with sqlite3.connect(out / "results.sqlite") as db:
            steps = db.execute("SELECT SUM(steps) FROM episodes").fetchone()[0]
    return dt, int(steps)


def dockbench_harness(cid: str, n: int, workers: int = 1) -> tuple[float, int]:
    from dockbench.harness import plan_work, run_items
    from dockbench.registry import build_controller, resolve_controller

    suite = load_suite("offshore")
    spec = resolve_controller(cid)
    batchable = {0} if callable(getattr(build_controller(spec), "act_batch", None)) else set()
    items = plan_work(suite, [spec], set(), episodes=n)
    rows: list = []
    t0 = time.perf_counter()
    run_items(suite, [spec], items, rows.append, workers=workers, batchable=batchable)
    return time.perf_counter() - t0, sum(r.steps for r in rows)


def batched_core_rate(suite, n: int = 2000) -> float:
    from dockbench.batch import BatchLandingSim

    scs = [make_scenario(suite, "ss4", i) for i in range(n)]
    sim = BatchLandingSim(scs)
    obs = sim.reset()
    steps = 0
    t0 = time.perf_counter()
    while obs is not None:
        u = 9.81 - 3.0 * (obs.height_m - 0.3) - 4.0 * (obs.velocity_mps + 0.3)
        steps += obs.index.size
        obs = sim.step(u)
    return steps / (time.perf_counter() - t0)


def marginal(a: tuple[float, int], b: tuple[float, int]) -> float:
    return (b[0] - a[0]) / max(1, b[1] - a[1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--controllers", default="ppo,lqr", help="dockbench ids to time (learned policy, LQR)")
    ap.add_argument("--small", type=int, default=20, help="episodes per condition, small run")
    ap.add_argument("--large", type=int, default=200, help="episodes per condition, large run")
    ap.add_argument("--repeat", type=int, default=3,
                    help="repetitions of every timed run, the paper-style loop's too (fastest, median and per-round figures over them)")
    ap.add_argument("--section", action="store_true", help=argparse.SUPPRESS)  # one controller, in a child
    args = ap.parse_args()
    suite = load_suite("offshore")
    cids = [c.strip() for c in args.controllers.split(",") if c.strip()]
    if not args.section:
        print(f"offshore suite, {len(suite.conditions)} sea states; runs of {args.small} and {args.large} "
              "episodes per sea state; 1 process each")
        print(f"{'':34}{'marginal us/step':>18}", flush=True)
    if len(cids) > 1:  # each controller's section in a process of its own, as separate runs are
        for cid in cids:
            subprocess.run([sys.executable, __file__, "--controllers", cid, "--small", str(args.small),
                            "--large", str(args.large), "--repeat", str(args.repeat), "--section"], check=True)
        cids = []
    for cid in cids:
        kind = "lqr" if "lqr" in cid else "mlp"
        sides = {"paper": lambda n, kind=kind: paper_loop(suite, n, kind),
                 "worker": lambda n, cid=cid: dockbench_harness(cid, n),
                 "in-process": lambda n, cid=cid: dockbench_harness(cid, n, workers=0),
                 "run": lambda n, cid=cid: dockbench_run(cid, n)}
        sides["in-process"](2)  # imports and first-use caches, which the worker runs pay every time
        sides["worker"](2)  # the fork server's start (once per process), which would fall in one round
        # the repetitions are interleaved -- each round times every side at both sizes -- so that
        # the VM's slow and fast spells (a factor of ~2 here) fall on all sides alike
        runs: dict[tuple[str, int], list[tuple[float, int]]] = {}
        for _ in range(args.repeat):
            for side, fn in sides.items():
                for n in (args.small, args.large):
                    runs.setdefault((side, n), []).append(fn(n))
        best = {key: min(r) for key, r in runs.items()}
        m = {side: marginal(best[(side, args.small)], best[(side, args.large)]) for side in sides}
        # the median run of each size (the steps of a size are the same in every repetition)
        med = {key: (statistics.median(t for t, _ in r), r[0][1]) for key, r in runs.items()}
        mm = {side: marginal(med[(side, args.small)], med[(side, args.large)]) for side in sides}
        # what does not scale: the small run's time less its steps at the marginal cost, and
        # how much the small run's time moved between repetitions (the start-up's noise)
        fixed = {}
        for side in sides:
            t_small, steps_small = best[(side, args.small)]
            spread = max(t for t, _ in runs[(side, args.small)]) - t_small
            fixed[side] = (t_small - m[side] * steps_small, spread)
        label = "LSODA + torch MLP" if kind == "mlp" else "LSODA + numpy LQR"

        def medians(side: str, mm=mm) -> str:
            return f"   medians: {1e6 * mm[side]:7.2f} us, ratio {mm['paper'] / mm[side]:4.0f}x"

        print(f"paper-style loop ({label:17s}){1e6 * m['paper']:18.1f}{'':17s}   medians: {1e6 * mm['paper']:7.1f} us")
        print(f"dockbench harness, {cid:14s}{1e6 * m['worker']:18.2f}   ratio {m['paper'] / m['worker']:6.0f}x"
              + medians("worker"))
        print(f"  the same in this process       {1e6 * m['in-process']:18.2f}   ratio {m['paper'] / m['in-process']:6.0f}x"
              + medians("in-process") + "  (workers=0: no result pipe, no second process)")
        print(f"dockbench run --controllers {cid:6s}{1e6 * m['run']:18.2f}   ratio {m['paper'] / m['run']:6.0f}x"
              + medians("run") + "  (with store and statistics)")
        # paired by round: a side's two runs of one round are adjacent in time, and the sides' runs
        # of a round are minutes apart, so a spell that outlasts a round cancels in the round's
        # ratio; the median over the rounds and their range
        per_round = {side: [marginal(a, b) for a, b in zip(runs[(side, args.small)], runs[(side, args.large)])]
                     for side in sides}

        def paired(side: str, per_round=per_round) -> str:
            ratios = sorted(p / d for p, d in zip(per_round["paper"], per_round[side]))
            return f"{side} {statistics.median(ratios):.0f}x ({ratios[0]:.0f}-{ratios[-1]:.0f})"

        print("  paired by round (each round's ratio of the sides' marginal costs; median, range over the "
              f"{args.repeat} rounds): " + ", ".join(paired(side) for side in sides if side != "paper"))
        print("  what does not scale (small run less its steps at the marginal cost; spread of the small run's "
              "time over the repetitions): " + ", ".join(f"{side} {f:.2f} s (+-{s / 2:.2f})" for side, (f, s) in fixed.items()))
    if not args.section:
        rate = batched_core_rate(suite)
        print(f"batched core alone (2000 episodes, PD law inline): {rate / 1e6:.2f} M episode-steps/s")


if __name__ == "__main__":
    main()
