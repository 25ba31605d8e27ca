"""Per-decision inference time of the agents: numpy on exported weights vs torch vs SB3 predict.

    python benchmarks/bench_agents.py [--decisions 20000] [--suite offshore]

For each agent: the shipped policy as a controller (``AgentController.act``: encoder +
scaling + numpy MLP + action mapping, what the harness times), the bare numpy network, and
-- if torch and stable-baselines3 are installed -- the same architecture's torch forward
under ``no_grad`` and ``model.predict(obs, deterministic=True)``. Prints p50 / p99 in us.
The observations replayed are those of real episodes of the suite's eval split.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from dockbench.agents.policy import load_controller
from dockbench.agents.policyfile import AGENTS
from dockbench.scenarios import make_scenario
from dockbench.simulation import LandingSim
from dockbench.suites import load_suite


def _observations(suite, controller, n: int):
    """Measurements of eval episodes flown by ``controller`` (repeated up to n)."""
    obs_list, i = [], 0
    while len(obs_list) < n and i < 200:
        sc = make_scenario(suite, suite.conditions[i % len(suite.conditions)].name, i)
        sim = LandingSim(sc)
        controller.reset(sc.episode_spec())
        o = sim.reset()
        while True:
            obs_list.append(o)
            step = sim.step(controller.act(o))
            if step.done:
                break
            o = step.obs
        i += 1
    return (obs_list * (n // max(len(obs_list), 1) + 1))[:n]


def _time(fn, args) -> np.ndarray:
    clock = time.perf_counter_ns
    for a in args[:200]:  # warm-up
        fn(a)
    out = np.empty(len(args))
    for k, a in enumerate(args):
        t0 = clock()
        fn(a)
        out[k] = clock() - t0
    return out / 1e3


def _row(label: str, us: np.ndarray) -> str:
    return f"  {label:<34} p50 {np.percentile(us, 50):8.1f} us   p99 {np.percentile(us, 99):8.1f} us"


def _sb3_rows(agent, suite, feats):
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv

    from dockbench.agents.presets import get_recipe
    from dockbench.agents.train import make_env, make_model

    torch.set_num_threads(1)
    recipe = get_recipe(agent, "tuned")
    if agent != "ppo":
        recipe = recipe.with_algo(buffer_size=1000)
    model = make_model(recipe, DummyVecEnv([lambda: make_env(suite, recipe, None)]), 0)
    with torch.no_grad():
        if agent == "ppo":
            pol = model.policy

            def fwd(x):
                return pol.action_net(pol.mlp_extractor.forward_actor(torch.as_tensor(x[None])))
        else:
            q = model.q_net

            def fwd(x):
                return q(torch.as_tensor(x[None]))
        t_torch = _time(fwd, feats)
    t_pred = _time(lambda x: model.predict(x, deterministic=True), feats[: min(len(feats), 5000)])
    return [_row("torch eager forward (no_grad)", t_torch), _row("SB3 model.predict(deterministic)", t_pred)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--decisions", type=int, default=20000)
    ap.add_argument("--suite", default="offshore")
    ap.add_argument("--no-torch", action="store_true", help="skip the torch / SB3 rows")
    args = ap.parse_args()
    suite = load_suite(args.suite)
    print(f"inference per decision, {args.decisions} decisions from {suite.name} eval episodes (1 thread)")
    for agent in AGENTS:
        c = load_controller(agent)
        obs = _observations(suite, c, args.decisions)
        c.reset(make_scenario(suite, suite.conditions[0].name, 0).episode_spec())
        print(f"{agent}  ({c.policy.network.parameter_count} parameters, "
              f"{c.policy.path.with_suffix('.npz').stat().st_size} bytes)")
        print(_row("controller.act (numpy, harness)", _time(c.act, obs)))
        feats = [c.features(o).copy() for o in obs]
        print(_row("numpy network only", _time(c.policy.network, feats)))
        if not args.no_torch:
            try:
                rows = _sb3_rows(agent, suite, [np.asarray(f, dtype=np.float32) for f in feats])
            except ModuleNotFoundError as exc:
                rows = [f"  (torch rows skipped: {exc.name} not installed)"]
            print("\n".join(rows))


if __name__ == "__main__":
    main()
