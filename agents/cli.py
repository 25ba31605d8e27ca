"""``dockbench train AGENT``: the agents' subcommand, registered into the main CLI.

Owns: the ``train`` parser and its validation -- unknown agent (valid ids listed, closest
suggested), bad preset, unknown suite or condition, ``--timesteps`` <= 0, an existing
non-empty ``--out`` without ``--force``, an ``--out`` that cannot be created, ``--threads``
outside [1, cores] -- all raised as :class:`ConfigError` before anything
is written or torch is imported. Does not own: training (``dockbench.agents.train``).

Light at import: ``dockbench --help`` builds this parser, so nothing heavy is imported here.
"""

from __future__ import annotations

import argparse
import os
import shlex
from pathlib import Path

from dockbench.errors import ConfigError

__all__ = ["register", "cmd_train"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``train`` subcommand and its options.

    Args:
        sub: The CLI's subparsers.
    """
    p = sub.add_parser(
        "train", help="train a DRL agent (dqn, double-dqn, dueling-dqn, ppo) and export its policy",
        description="Train an agent on a suite's training scenarios (seeds disjoint from evaluation), "
                    "export the policy as policy.npz + policy.json, and evaluate it on held-out scenarios.")
    p.add_argument("agent", metavar="AGENT", help="dqn, double-dqn, dueling-dqn or ppo")
    p.add_argument("--preset", default="tuned",
                   help="paper (the seed paper's Table 1) or tuned (ours; default)")
    p.add_argument("--suite", default="offshore", help="shipped suite name or path to a .toml (default offshore)")
    p.add_argument("--condition", default=None, help="train on this condition only (default: all, drawn per episode)")
    p.add_argument("--timesteps", type=int, default=None,
                   help="environment steps (default: the preset's; replaces the paper preset's 500-episode cap)")
    p.add_argument("--seed", type=int, default=0, help="training seed (default 0)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (must be new or empty)")
    p.add_argument("--force", action="store_true", help="write into a non-empty --out")
    p.add_argument("--eval-episodes", type=int, default=None, metavar="N",
                   help="held-out episodes per condition after training (default: the preset's; 0 = skip)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1: faster on a shared 2-core machine)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar or progress lines")
    p.set_defaults(func=cmd_train)


def _validate(args: argparse.Namespace):
    from dockbench.agents.presets import get_recipe
    from dockbench.suites import load_suite

    recipe = get_recipe(args.agent, args.preset)
    suite = load_suite(args.suite)
    if args.condition is not None:
        suite.condition(args.condition)
    if args.timesteps is not None and args.timesteps <= 0:
        raise ConfigError(f"--timesteps must be a positive number of environment steps, got {args.timesteps}")
    if args.seed < 0 or args.seed > 2**32 - 1:
        raise ConfigError(f"--seed must be an integer in [0, 2^32-1], got {args.seed}")
    if args.eval_episodes is not None and args.eval_episodes < 0:
        raise ConfigError(f"--eval-episodes must be >= 0, got {args.eval_episodes}")
    cores = os.cpu_count() or 1
    if not 1 <= args.threads <= cores:
        raise ConfigError(f"--threads must be in [1, {cores}] (this machine's cores), got {args.threads}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not args.force:
        raise ConfigError(f"--out {out} is not empty; choose a new directory or pass --force to write into it")
    base = out  # the directory that would hold it must be one we can write in
    while not base.exists():
        base = base.parent
    if not base.is_dir() or not os.access(base, os.W_OK | os.X_OK):
        raise ConfigError(f"--out {out}: cannot create it in {base} "
                          f"({'not a directory' if not base.is_dir() else 'not writable'})")
    return recipe, suite, out


TRAIN_OUTPUTS = ("policy.npz", "policy.json", "model.zip", "episodes.csv", "progress.csv", "evaluation.json",
                 "checkpoints")
"""What ``train`` writes into --out: ``--force`` removes them first, so an earlier run's
evaluation or checkpoints are never mistaken for this one's."""


def _clear_outputs(out: Path) -> None:
    import shutil

    for name in TRAIN_OUTPUTS:
        p = out / name
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        elif p.exists() or p.is_symlink():
            p.unlink()


def _command(args: argparse.Namespace, recipe) -> str:
    """The canonical command that reproduces this run (every option explicit)."""
    parts = ["dockbench", "train", args.agent, "--preset", args.preset, "--suite", args.suite]
    if args.condition is not None:
        parts += ["--condition", args.condition]
    if args.timesteps is not None:
        parts += ["--timesteps", str(args.timesteps)]
    parts += ["--seed", str(args.seed), "--out", args.out]
    if args.eval_episodes is not None:
        parts += ["--eval-episodes", str(args.eval_episodes)]
    return shlex.join(parts)


def cmd_train(args: argparse.Namespace) -> int:
    """``dockbench train``: validate every option, train, export and evaluate the policy.

    Args:
        args: The parsed ``train`` options.

    Returns:
        0 (the exit status).

    Raises:
        ConfigError: an unknown agent, preset, suite or condition, an option out of its
            range, an ``--out`` that is not an empty writable directory (without
            ``--force``), or torch/stable-baselines3 missing -- all before anything is
            written.
    """
    recipe, suite, out = _validate(args)
    try:
        from dockbench.agents.train import train
    except ModuleNotFoundError as exc:
        if exc.name in ("torch", "stable_baselines3"):
            raise ConfigError(f"dockbench train needs {exc.name}: pip install 'dockbench[rl]'") from None
        raise
    if args.force and out.is_dir():
        _clear_outputs(out)
    result = train(recipe, suite, out=out, seed=args.seed, condition=args.condition,
                   timesteps=args.timesteps, eval_episodes=args.eval_episodes,
                   command=_command(args, recipe), progress=not args.no_progress, threads=args.threads)
    evaluate = shlex.join(["dockbench", "run", "--suite", args.suite, "--controllers",
                           f"{recipe.agent}={result.policy.with_suffix('.npz')}"])
    print(f"wrote {result.policy} ({result.timesteps} steps, {result.episodes} episodes); "
          f"evaluate with: {evaluate}")
    return 0
