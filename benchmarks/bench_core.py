"""Cost of the simulation core: exact ZOH step vs LSODA step, and a whole episode.

    python benchmarks/bench_core.py

Prints medians of repeated timings (perf_counter) on this machine:
- one plant step: ExactPlant.step vs LsodaPlant.step (the paper's solve_ivp per step), ratio;
- one plant step with touchdown search (advance) for both;
- a whole 200-step episode of the core loop (LandingSim, constant-thrust hover-ish command,
  no controller), exact vs lsoda.
"""

from __future__ import annotations

import dataclasses
import statistics
import time

import numpy as np

from dockbench.dynamics import ExactPlant, LsodaPlant, PlantParams
from dockbench.scenarios import make_scenario
from dockbench.simulation import LandingSim
from dockbench.suites import load_suite


def per_call_us(fn, n: int, repeats: int = 5) -> float:
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(n):
            fn()
        out.append((time.perf_counter() - t) / n * 1e6)
    return statistics.median(out)


def episode_ms(scenario, steps: int = 200, repeats: int = 5) -> float:
    sim = LandingSim(scenario)
    u = scenario.plant.hover_thrust(0.0) + 0.05  # drifts up slowly: no touchdown, full length
    out = []
    for _ in range(repeats):
        sim.reset()
        t = time.perf_counter()
        for _ in range(steps):
            sim.step(u)
        out.append((time.perf_counter() - t) * 1e3)
    return statistics.median(out)


def main() -> None:
    p = PlantParams(mass_kg=1.5, drag_coeff=0.15, actuator_tau_s=0.05)
    ex, ls = ExactPlant(p, 0.05), LsodaPlant(p, 0.05, rtol=1e-6, atol=1e-9)
    x = p.initial_state(3.0, -0.2, 9.81)
    t_ex = per_call_us(lambda: ex.step(x, 10.0), 20000)
    t_ls = per_call_us(lambda: ls.step(x, 10.0), 500)
    print(f"plant step      exact {t_ex:8.2f} us   lsoda {t_ls:8.1f} us   ratio {t_ls / t_ex:6.0f}x")
    suite = load_suite("offshore")
    sc = make_scenario(suite, "ss4", 0)
    deck = sc.deck
    zw0, zw1 = deck.position(1.0), deck.position(1.05)
    x_far = np.array([sc.z0_m, 0.0, 9.81])
    a_ex = per_call_us(lambda: ex.advance(x_far, 10.0, 1.0, deck, zw0, zw1), 20000)
    a_ls = per_call_us(lambda: ls.advance(x_far, 10.0, 1.0, deck, zw0, zw1), 300)
    print(f"step + contact  exact {a_ex:8.2f} us   lsoda {a_ls:8.1f} us   ratio {a_ls / a_ex:6.0f}x")
    lsoda_suite = dataclasses.replace(suite, dynamics=dataclasses.replace(suite.dynamics, integrator="lsoda"))
    e_ex = episode_ms(sc)
    e_ls = episode_ms(make_scenario(lsoda_suite, "ss4", 0), repeats=3)
    print(f"200-step episode (core loop, no controller)  exact {e_ex:6.2f} ms   lsoda {e_ls:7.2f} ms"
          f"   ratio {e_ls / e_ex:5.0f}x   ({1e3 * e_ex / 200:.1f} us/step exact)")


if __name__ == "__main__":
    main()
