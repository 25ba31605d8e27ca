"""What Eq. 33 (the `paper` suite's reward, no terminal terms) pays for three constant policies.

    python benchmarks/paper_reward.py [--scenarios 10]

Runs full descent (U0 - dU), hover (U0) and full climb (U0 + dU) on training scenarios of the
`paper` suite through the gymnasium environment the agents train in, and prints the mean
return and the outcome: with every step costing and no terminal terms, the quickest end of
the episode -- a hard landing -- has the best return.
"""

from __future__ import annotations

import argparse

import numpy as np

from dockbench.env import DeckLandingEnv


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=10)
    args = ap.parse_args()
    env = DeckLandingEnv(suite="paper", action="discrete")
    for name, action in (("full descent (U0 - dU)", 2), ("hover (U0)", 1), ("full climb (U0 + dU)", 0)):
        returns, reasons, impacts = [], set(), []
        for seed in range(args.scenarios):
            env.reset(seed=seed)
            ret, done, info = 0.0, False, {}
            while not done:
                _, r, term, trunc, info = env.step(action)
                ret += float(r)
                done = term or trunc
            returns.append(ret)
            reasons.add(info.get("reason"))
            if info.get("reason") == "landed" and env.sim.touchdown is not None:
                impacts.append(abs(env.sim.touchdown.relative_velocity_mps))
        impact = f", impact median {np.median(impacts):.2f} m/s" if impacts else ""
        print(f"{name:24s} mean return {np.mean(returns):8.1f}  outcome {', '.join(sorted(map(str, reasons)))}{impact}")


if __name__ == "__main__":
    main()
