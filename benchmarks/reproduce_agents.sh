#!/usr/bin/env bash
# Reproduce the agents' results in docs/agents.md, one training process at a time (1 thread).
#
#   benchmarks/reproduce_agents.sh [paper|tuned-offshore|tuned-paper|sim2real|eval|all]
#
# paper           the `paper` presets on the `paper` suite, 3 training seeds per agent (~1 h)
# tuned-offshore  the `tuned` presets on `offshore` (seed 0 = the shipped policies) (~40 min)
# tuned-paper     the `tuned` presets on `paper` (~40 min)
# sim2real        tuned PPO and DQN trained on one offshore sea state, evaluated on all (~25 min)
# eval            the tables (eval split, every suite episode) from the runs above
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-runs/agents}
SEEDS=${SEEDS:-"0 1 2"}
AGENTS="dqn double-dqn dueling-dqn ppo"
what=${1:-all}

train() {  # train AGENT PRESET SUITE SEED DIR [extra...]
  local agent=$1 preset=$2 suite=$3 seed=$4 dir=$5; shift 5
  [[ -f $dir/policy.json ]] && return 0
  dockbench train "$agent" --preset "$preset" --suite "$suite" --seed "$seed" --out "$dir" \
    --no-progress "$@"
}

if [[ $what == paper || $what == all ]]; then
  for a in $AGENTS; do for s in $SEEDS; do
    train "$a" paper paper "$s" "$OUT/paper-paper/$a-s$s"
  done; done
fi
if [[ $what == tuned-offshore || $what == all ]]; then
  for a in $AGENTS; do train "$a" tuned offshore 0 "$OUT/tuned-offshore/$a-s0"; done
fi
if [[ $what == tuned-paper || $what == all ]]; then
  for a in $AGENTS; do train "$a" tuned paper 0 "$OUT/tuned-paper/$a-s0"; done
fi
if [[ $what == sim2real || $what == all ]]; then
  for c in ss2 ss5; do
    train ppo tuned offshore 0 "$OUT/sim2real/ppo-$c" --condition "$c"
    train dqn tuned offshore 0 "$OUT/sim2real/dqn-$c" --condition "$c"
  done
fi
if [[ $what == eval || $what == all ]]; then
  py=python
  args=()
  for a in $AGENTS; do for s in $SEEDS; do args+=(--policy "$a:s$s=$OUT/paper-paper/$a-s$s/policy.npz"); done; done
  $py benchmarks/eval_agents.py --suite paper --paper "${args[@]}" --json "$OUT/paper-paper.json"
  args=()
  for a in $AGENTS; do args+=(--policy "$a=$OUT/tuned-paper/$a-s0/policy.npz"); done
  $py benchmarks/eval_agents.py --suite paper --paper "${args[@]}" --json "$OUT/tuned-paper.json"
  args=()
  for a in $AGENTS; do args+=(--policy "$a=$OUT/tuned-offshore/$a-s0/policy.npz"); done
  $py benchmarks/eval_agents.py --suite offshore "${args[@]}" --json "$OUT/tuned-offshore.json"
  args=(--policy "ppo:all=$OUT/tuned-offshore/ppo-s0/policy.npz" --policy "dqn:all=$OUT/tuned-offshore/dqn-s0/policy.npz")
  for c in ss2 ss5; do
    args+=(--policy "ppo:$c=$OUT/sim2real/ppo-$c/policy.npz" --policy "dqn:$c=$OUT/sim2real/dqn-$c/policy.npz")
  done
  $py benchmarks/eval_agents.py --suite offshore "${args[@]}" --json "$OUT/sim2real.json"
fi
