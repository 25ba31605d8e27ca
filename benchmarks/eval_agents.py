"""Evaluate agent policies on a suite and print Markdown tables with 95 % CIs (single process).

    python benchmarks/eval_agents.py --suite paper --policy ppo=runs/ppo/policy.npz [--policy ...]
        [--episodes N] [--split eval|train] [--start I] [--json FILE] [--paper]
    python benchmarks/eval_agents.py --from-json runs/agents/paper-paper.json --paper

``--policy ID=PATH`` (repeatable; ID is an agent id, optionally ``agent:label``); without
any, the shipped policies. ``--split train --start 2147483648`` evaluates on training-split
scenarios that the environment never draws (its indices are < 2^31): that is how the
``tuned`` presets were chosen without looking at evaluation scenarios. ``--paper`` adds the
seed paper's Table 3 beside our numbers. ``--from-json`` prints the tables of a ``--json``
file written earlier, without evaluating again.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from dockbench.agents.evaluation import evaluate, summarize
from dockbench.agents.policy import load_controller
from dockbench.agents.policyfile import AGENTS
from dockbench.ranking import percent_interval
from dockbench.suites import load_suite

PAPER_TABLE_3 = {  # impact velocity m/s, time to land s, inference ms (reported, not reproduced)
    "ppo": (0.327, 4.9, 6.788), "dqn": (0.820, 5.4, 9.854),
    "double-dqn": (0.223, 7.7, 7.220), "dueling-dqn": (2.419, 6.3, 11.296),
}


def _ci(s: dict, key: str, stat: str = "median") -> str:
    v = s[key][stat]
    if v is None:
        return "-"
    lo, hi = s[key][f"{stat}_ci"]
    if lo is None or math.isnan(lo):
        return f"{v:.3f}"
    return f"{v:.3f} [{lo:.3f}, {hi:.3f}]"


def table(rows: list[tuple[str, str, dict]], paper: bool) -> str:
    head = ("| policy | condition | n | success [95% CI] | impact median [CI] m/s | impact mean [CI] m/s "
            "| impact p95 | time to land median [CI] s | inference p50 us |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    if paper:
        lines[0] += " paper impact / time / inference |"
        lines[1] += "---|"
    for label, cond, s in rows:
        succ = f"{100 * s['success_rate']:.0f}% {percent_interval(s['success_ci'])}"
        p95 = s["impact_velocity_mps"]["p95"]
        inf = s["inference_us_p50"]
        p95_text = f"{p95:.3f}" if p95 is not None else "-"
        line = (f"| {label} | {cond} | {s['episodes']} | {succ} | {_ci(s, 'impact_velocity_mps')} | "
                f"{_ci(s, 'impact_velocity_mps', 'mean')} | {p95_text} | {_ci(s, 'time_to_land_s')} | "
                f"{inf:.1f} |")
        if paper:
            agent = label.split(":")[0]
            ref = PAPER_TABLE_3.get(agent)
            line += f" {ref[0]} / {ref[1]} s / {ref[2] * 1000:.0f} us |" if ref and cond == "all" else " |"
        lines.append(line)
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", default="offshore")
    ap.add_argument("--policy", action="append", default=[], metavar="ID=PATH")
    ap.add_argument("--episodes", type=int, default=None, help="per condition (default: the suite's)")
    ap.add_argument("--split", default="eval", choices=("eval", "train"))
    ap.add_argument("--start", type=int, default=0, help="first scenario index")
    ap.add_argument("--conditions", default=None, help="comma-separated subset")
    ap.add_argument("--json", type=Path, default=None, help="write the summaries here")
    ap.add_argument("--paper", action="store_true", help="add the paper's Table 3")
    ap.add_argument("--from-json", type=Path, default=None, help="print the tables of an earlier --json")
    args = ap.parse_args()
    if args.from_json:
        dump = json.loads(args.from_json.read_text())
        rows = []
        for label, entry in dump.items():
            conds = list(entry["summary"])
            rows += [(label, c, entry["summary"][c]) for c in (["all"] if len(conds) == 2 else conds)]
        print(table(rows, args.paper))
        return
    suite = load_suite(args.suite)
    specs = args.policy or list(AGENTS)
    conditions = args.conditions.split(",") if args.conditions else None
    rows, dump = [], {}
    for spec in specs:
        ident, _, path = spec.partition("=")
        agent, _, label = ident.partition(":")
        label = f"{agent}:{label}" if label else agent
        controller = load_controller(agent, path or None)
        results = evaluate(controller, suite, conditions=conditions, episodes=args.episodes,
                           split=args.split, start=args.start)
        summary = summarize(results, seed=0)
        dump[label] = {"policy": str(controller.policy.path), "command": controller.policy.metadata.get("command"),
                       "summary": summary}
        conds = list(summary)
        if len(conds) == 2:  # one condition + "all": print once
            conds = ["all"]
        rows += [(label, c, summary[c]) for c in conds]
    print(f"suite {suite.name}, split {args.split}, scenarios {args.start}.."
          f"{args.start + (args.episodes or suite.episodes) - 1} per condition\n")
    print(table(rows, args.paper))
    if args.json:
        args.json.write_text(json.dumps(dump, indent=1) + "\n")


if __name__ == "__main__":
    main()
