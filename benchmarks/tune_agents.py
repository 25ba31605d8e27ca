"""Try a variant of an agent's recipe, scored on training-split scenarios only (how `tuned` was chosen).

    python benchmarks/tune_agents.py ppo --suite offshore --set observation_stack=4 \\
        --set algo.log_std_init=-1.5 --set reward.impact_penalty=50 --timesteps 1000000 \\
        --out runs/tune/ppo-stack4 [--base tuned] [--seed 0] [--episodes 25]

Trains with ``dockbench.agents.train.train`` (held-out evaluation off), then evaluates the
exported policy on training-split scenarios 2^31 .. 2^31 + episodes - 1 of every condition:
the environment draws training indices below 2^31, so these were never trained on, and the
evaluation split (what results report) is never looked at. Appends one JSON line per run to
``<out>/../tuning.jsonl``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import sys
from pathlib import Path

from dockbench.agents.evaluation import evaluate, format_summary, summarize
from dockbench.agents.policy import load_controller
from dockbench.agents.presets import get_recipe
from dockbench.suites import load_suite

TUNING_START = 2**31


def _value(text: str):
    try:
        v = json.loads(text)
    except json.JSONDecodeError:
        return text
    return tuple(v) if isinstance(v, list) else v


def apply_sets(recipe, sets: list[str]):
    """``field=value``, ``algo.field=value`` or ``reward.field=value`` changes to a recipe."""
    reward = dict(recipe.reward)
    for item in sets:
        key, _, text = item.partition("=")
        value = _value(text)
        if key.startswith("algo."):
            recipe = recipe.with_algo(**{key[5:]: value})
        elif key.startswith("reward."):
            reward[key[7:]] = float(value)
        else:
            recipe = dataclasses.replace(recipe, **{key: value})
    return dataclasses.replace(recipe, reward=tuple(reward.items()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("agent")
    ap.add_argument("--base", default="tuned")
    ap.add_argument("--suite", default="offshore")
    ap.add_argument("--condition", default=None)
    ap.add_argument("--set", action="append", default=[], dest="sets", metavar="KEY=VALUE")
    ap.add_argument("--timesteps", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=25, help="tuning episodes per condition")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()

    from dockbench.agents.train import train  # torch

    recipe = apply_sets(get_recipe(args.agent, args.base), args.sets)
    suite = load_suite(args.suite)
    command = shlex.join(["python", "benchmarks/tune_agents.py", *sys.argv[1:]])
    result = train(recipe, suite, out=args.out, seed=args.seed, condition=args.condition,
                   timesteps=args.timesteps, eval_episodes=0, command=command, progress=True)
    controller = load_controller(args.agent, result.policy)
    summary = summarize(evaluate(controller, suite, episodes=args.episodes, split="train",
                                 start=TUNING_START), seed=0)
    print(format_summary(summary))
    line = {"out": str(args.out), "agent": args.agent, "sets": args.sets, "seed": args.seed,
            "timesteps": result.timesteps, "suite": suite.name, "condition": args.condition,
            "tuning": {c: {"success": s["success_rate"], "impact_median": s["impact_velocity_mps"]["median"],
                           "impact_p95": s["impact_velocity_mps"]["p95"]} for c, s in summary.items()}}
    with (args.out.parent / "tuning.jsonl").open("a") as f:
        f.write(json.dumps(line) + "\n")


if __name__ == "__main__":
    main()
