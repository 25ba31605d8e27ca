"""Harness overhead: a trivial controller through run_episode / run_items vs the bare core loop.

    python benchmarks/bench_harness.py [--episodes 40]

- bare core: LandingSim.step in a Python loop with the same constant-gain PD inline;
- run_episode: the same PD as a Controller (timing, metrics, fault isolation);
- run_items in process, and with 2 worker processes (process start-up included, printed).
Prints episodes/s and microseconds per step for each, and the harness's overhead per step.
"""

from __future__ import annotations

import argparse
import time

from dockbench.episode import run_episode
from dockbench.harness import WorkItem, run_items
from dockbench.registry import ControllerSpec
from dockbench.scenarios import make_scenario, scenario_keys
from dockbench.simulation import LandingSim
from dockbench.suites import load_suite


class TrivialPD:
    name = "trivial-pd"

    def reset(self, spec):
        self.u0 = spec.plant.hover_thrust(0.0)

    def act(self, obs):
        return self.u0 - 3.0 * (obs.height_m - 0.3) - 4.0 * (obs.velocity_mps + 0.3)


def bare(scenarios) -> tuple[float, int]:
    steps = 0
    t = time.perf_counter()
    for sc in scenarios:
        sim = LandingSim(sc)
        obs = sim.reset()
        u0 = sc.nominal.hover_thrust(0.0)
        while True:
            out = sim.step(u0 - 3.0 * (obs.height_m - 0.3) - 4.0 * (obs.velocity_mps + 0.3))
            obs, steps = out.obs, steps + 1
            if out.done:
                break
    return time.perf_counter() - t, steps


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=40)
    args = ap.parse_args()
    suite = load_suite("offshore")
    keys = scenario_keys(suite, episodes=args.episodes)
    t0 = time.perf_counter()
    scenarios = [make_scenario(suite, k.condition, k.index) for k in keys]
    t_make = time.perf_counter() - t0
    n = len(scenarios)
    print(f"{n} offshore scenarios built in {t_make:.2f} s ({1e3 * t_make / n:.2f} ms each)")
    t_bare, steps = bare(scenarios)
    print(f"bare core loop  : {n / t_bare:7.1f} episodes/s  {1e6 * t_bare / steps:6.2f} us/step")
    ctrl = TrivialPD()
    t = time.perf_counter()
    for sc in scenarios:
        run_episode(sc, ctrl)
    t_ep = time.perf_counter() - t
    print(f"run_episode     : {n / t_ep:7.1f} episodes/s  {1e6 * t_ep / steps:6.2f} us/step"
          f"  (overhead {1e6 * (t_ep - t_bare) / steps:+.2f} us/step)")
    spec = ControllerSpec("trivial-pd", "bench_harness:TrivialPD")
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    items = [WorkItem(0, k) for k in keys]
    for workers in (0, 2):
        t = time.perf_counter()
        run_items(suite, [spec], items, [].append, workers=workers)
        dt = time.perf_counter() - t
        label = "in process" if workers == 0 else f"{workers} workers"
        print(f"run_items {label:10s}: {n / dt:7.1f} episodes/s  {1e6 * dt / steps:6.2f} us/step"
              " (scenario building included" + (", process start-up included)" if workers else ")"))


if __name__ == "__main__":
    main()
