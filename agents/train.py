"""``dockbench train``: train one agent on a suite's training scenarios and export its policy.

Owns: the training run, top to bottom in :func:`train` -- training suite (reward override),
environments (training split only), the SB3 model, callbacks (progress, per-episode CSV,
checkpoints, episode cap), export to ``policy.npz`` + ``policy.json``, and a short held-out
evaluation of the *exported* policy on the eval split. Does not own: hyperparameters
(``dockbench.agents.presets``), the numpy policy (``dockbench.agents.policy``) or argument
parsing (``dockbench.agents.cli``).

Output directory::

    policy.npz, policy.json     the exported policy (what `dockbench run --controllers ppo=...` loads)
    model.zip                   the SB3 model (a pickle: for resuming; loads only with --trust-model)
    episodes.csv                one row per training episode: return, length, outcome, epsilon
    progress.csv                SB3's logger: losses, learning rate, epsilon, rollout means
    checkpoints/step_N.{npz,json}
    evaluation.json             held-out results (also in policy.json)

Imports torch and stable-baselines3: the CLI imports this module only inside the command.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import platform
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
from torch import nn

import dockbench
from dockbench.agents.algorithms import DoubleDQN, DuelingDQNPolicy, LandingDQN
from dockbench.agents.evaluation import evaluate, format_summary, summarize
from dockbench.agents.export import policy_arrays
from dockbench.agents.policy import load_controller
from dockbench.agents.policyfile import write_policy
from dockbench.agents.presets import DQNConfig, PPOConfig, Recipe
from dockbench.agents.spaces import ActionMapping, FeatureStack, ObservationScaling
from dockbench.env import DeckLandingEnv
from dockbench.suites import Suite

__all__ = ["train", "TrainResult", "training_suite", "observation_scaling", "action_mapping", "make_env"]

ALGORITHM_NAMES = {"dqn": "DQN (Mnih et al. 2015)", "double-dqn": "Double DQN (van Hasselt et al. 2016)",
                   "dueling-dqn": "Dueling DQN (Wang et al. 2016)", "ppo": "PPO (Schulman et al. 2017)"}


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` wrote: the output directory, the policy's JSON path, the steps and
    episodes trained, and the held-out evaluation summary."""

    out: Path
    policy: Path
    timesteps: int
    episodes: int
    evaluation: dict[str, Any]


# --- the problem as the network sees it -------------------------------------------------

def training_suite(suite: Suite, recipe: Recipe) -> Suite:
    """The suite with the recipe's [reward] overrides (training only; evaluation uses ``suite``).

    Args:
        suite: The suite.
        recipe: The recipe.

    Returns:
        ``suite`` itself without overrides, else a copy with the reward fields replaced.
    """
    if not recipe.reward:
        return suite
    return dataclasses.replace(suite, reward=dataclasses.replace(suite.reward, **dict(recipe.reward)))


def observation_scaling(suite: Suite, recipe: Recipe) -> ObservationScaling:
    """The feature scaling the recipe trains (and the exported policy applies) with.

    Args:
        suite: The training suite.
        recipe: The recipe (``observation``, ``observation_scale``).

    Returns:
        All ones for ``"raw"``; else h divided by the suite's top start height (m), the
        velocities by 1 m/s.
    """
    n = 2 if recipe.observation == "paper" else 3
    if recipe.observation_scale == "raw":
        return ObservationScaling((1.0,) * n)
    return ObservationScaling((float(suite.initial.height_m[1]),) + (1.0,) * (n - 1))


def action_mapping(suite: Suite, recipe: Recipe) -> ActionMapping:
    """How the recipe's network output becomes thrust.

    Args:
        suite: The training suite (its thrust limits and g).
        recipe: The recipe (``agent``, ``action_center``, ``action_half_range_mps2``).

    Returns:
        ``discrete`` for the DQN agents; for PPO an affine mapping centred on the box's
        middle (``"box"``) or on g (``"hover"``), with the recipe's half range or else the
        largest symmetric one inside [u_min, u_max] (m/s^2).
    """
    if recipe.agent != "ppo":
        return ActionMapping("discrete")
    d = suite.dynamics
    if recipe.action_center == "box":
        center, half = 0.5 * (d.u_min_mps2 + d.u_max_mps2), 0.5 * (d.u_max_mps2 - d.u_min_mps2)
    else:
        center, half = d.g_mps2, min(d.g_mps2 - d.u_min_mps2, d.u_max_mps2 - d.g_mps2)
    return ActionMapping("affine", center, recipe.action_half_range_mps2 or half)


class ScaledObservation(gym.ObservationWrapper):
    """x / scale (the same :class:`ObservationScaling` the exported policy applies)."""

    def __init__(self, env: gym.Env, scaling: ObservationScaling):
        super().__init__(env)
        self.scaling = scaling
        bound = np.full(len(scaling.scale), np.float32(1.0e4), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-bound, bound, dtype=np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return self.scaling.apply(observation)


class StackedFeatures(gym.ObservationWrapper):
    """The last k feature vectors, flat (the same :class:`FeatureStack` the exported policy runs)."""

    def __init__(self, env: gym.Env, k: int):
        super().__init__(env)
        n = env.observation_space.shape[0]
        self.stack = FeatureStack(k, n)
        bound = np.full(k * n, np.float32(1.0e4), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-bound, bound, dtype=np.float32)
        self._fresh = True

    def reset(self, **kwargs):
        self._fresh = True
        return super().reset(**kwargs)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        out = self.stack.reset(observation) if self._fresh else self.stack.push(observation)
        self._fresh = False
        return out.copy()


class AffineThrust(gym.ActionWrapper):
    """a in [-1, 1] -> U (the same :class:`ActionMapping` the exported policy applies)."""

    def __init__(self, env: gym.Env, mapping: ActionMapping):
        super().__init__(env)
        self.mapping = mapping
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def action(self, action: np.ndarray) -> np.ndarray:
        return np.array([self.mapping.thrust(float(np.asarray(action).reshape(-1)[0]))], dtype=np.float32)


def make_env(suite: Suite, recipe: Recipe, condition: str | None) -> gym.Env:
    """Training environment: training split, the recipe's observation, scaling and actions.

    Args:
        suite: The training suite.
        recipe: The recipe.
        condition: A condition name, or None to draw one at each reset.

    Returns:
        The wrapped :class:`~dockbench.env.DeckLandingEnv` (scaled, stacked, affine thrust
        for PPO) in a ``Monitor``.

    Raises:
        ConfigError: as :class:`~dockbench.env.DeckLandingEnv` (e.g. an unknown condition).
    """
    kind = "continuous" if recipe.agent == "ppo" else "discrete"
    env: gym.Env = DeckLandingEnv(suite=suite, condition=condition, action=kind,
                                  observation=recipe.observation, split="train")
    env = ScaledObservation(env, observation_scaling(suite, recipe))
    if recipe.observation_stack > 1:
        env = StackedFeatures(env, recipe.observation_stack)
    if kind == "continuous":
        env = AffineThrust(env, action_mapping(suite, recipe))
    return Monitor(env)


# --- the model -----------------------------------------------------------------------------

def make_model(recipe: Recipe, env, seed: int):
    a = recipe.algo
    if isinstance(a, PPOConfig):
        lr = LinearSchedule(a.learning_rate, 0.0, 1.0) if a.lr_schedule == "linear" else a.learning_rate
        return PPO("MlpPolicy", env, seed=seed, device="cpu", verbose=0,
                   learning_rate=lr, n_steps=a.n_steps, target_kl=a.target_kl, batch_size=a.batch_size,
                   n_epochs=a.n_epochs, gamma=a.gamma, gae_lambda=a.gae_lambda, clip_range=a.clip_range,
                   ent_coef=a.ent_coef, vf_coef=a.vf_coef, max_grad_norm=a.max_grad_norm,
                   policy_kwargs={"net_arch": {"pi": list(a.net_arch), "vf": list(a.net_arch)},
                                  "activation_fn": nn.Tanh, "log_std_init": a.log_std_init})
    if not isinstance(a, DQNConfig):
        raise TypeError(f"{recipe.agent}: expected a DQNConfig, got {type(a).__name__}")
    cls = DoubleDQN if recipe.agent == "double-dqn" else LandingDQN
    policy = DuelingDQNPolicy if recipe.agent == "dueling-dqn" else "MlpPolicy"
    return cls(policy, env, seed=seed, device="cpu", verbose=0,
               learning_rate=a.learning_rate, buffer_size=a.buffer_size, learning_starts=a.learning_starts,
               batch_size=a.batch_size, tau=a.tau, gamma=a.gamma, train_freq=a.train_freq,
               gradient_steps=a.gradient_steps, n_steps=a.n_steps, target_update_interval=a.target_update_interval,
               exploration_fraction=a.exploration_fraction, exploration_initial_eps=a.exploration_initial_eps,
               exploration_final_eps=a.exploration_final_eps, max_grad_norm=a.max_grad_norm,
               td_loss=a.td_loss, exploration_episodes=a.exploration_episodes,
               policy_kwargs={"net_arch": list(a.net_arch), "activation_fn": nn.Tanh})


# --- callbacks -----------------------------------------------------------------------------

EPISODE_FIELDS = ("episode", "timesteps", "return", "length", "reason", "landed", "success",
                  "impact_velocity_mps", "time_to_land_s", "epsilon", "wall_s")


class EpisodeLog(BaseCallback):
    """One CSV row per finished training episode; stops training at ``max_episodes`` (> 0)."""

    def __init__(self, path: Path, max_episodes: int = 0):
        super().__init__()
        self.path, self.max_episodes = path, max_episodes
        self.rows: list[dict[str, Any]] = []

    def _on_training_start(self) -> None:
        self._file = self.path.open("w", newline="")
        self._writer = csv.DictWriter(self._file, fieldnames=EPISODE_FIELDS)
        self._writer.writeheader()
        self._t0 = time.perf_counter()

    def _on_step(self) -> bool:
        for done, info in zip(self.locals["dones"], self.locals["infos"]):
            if not done or "episode" not in info:
                continue
            row = {"episode": len(self.rows) + 1, "timesteps": self.num_timesteps,
                   "return": round(float(info["episode"]["r"]), 5), "length": int(info["episode"]["l"]),
                   "reason": info.get("reason"), "landed": "impact_velocity_mps" in info,
                   "success": bool(info.get("success", False)),
                   "impact_velocity_mps": info.get("impact_velocity_mps"),
                   "time_to_land_s": info.get("time_to_land_s"),
                   "epsilon": getattr(self.model, "exploration_rate", None),
                   "wall_s": round(time.perf_counter() - self._t0, 3)}
            self.rows.append(row)
            self._writer.writerow(row)
        return not (self.max_episodes and len(self.rows) >= self.max_episodes)

    def _on_training_end(self) -> None:
        self._file.close()


class Progress(BaseCallback):
    """A rich progress bar (TTY) or a line per 10 % (logs): steps, episodes, recent return, success."""

    def __init__(self, total: int, log: EpisodeLog, enabled: bool, label: str):
        super().__init__()
        self.total, self.log, self.enabled, self.label = total, log, enabled, label
        self._bar = None
        self._next_line = 0.1

    def _status(self) -> str:
        recent = self.log.rows[-50:]
        if not recent:
            return "episodes 0"
        ret = np.mean([r["return"] for r in recent])
        succ = 100 * np.mean([r["success"] for r in recent])
        eps = getattr(self.model, "exploration_rate", None)
        extra = f"  eps {eps:.2f}" if eps is not None and self.log.rows[-1]["epsilon"] is not None else ""
        return f"episodes {len(self.log.rows)}  return(50) {ret:.2f}  success(50) {succ:.0f}%{extra}"

    def _on_training_start(self) -> None:
        if self.enabled and sys.stderr.isatty():
            from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

            self._bar = Progress(TextColumn(self.label), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                                 TimeRemainingColumn(), TextColumn("{task.fields[status]}"), transient=False)
            self._bar.start()
            self._task = self._bar.add_task(self.label, total=self.total, status="")

    def _on_step(self) -> bool:
        if self._bar is not None:
            if self.n_calls % 200 == 0:
                self._bar.update(self._task, completed=self.num_timesteps, status=self._status())
        elif self.enabled and self.num_timesteps >= self._next_line * self.total:
            print(f"{self.label} {self.num_timesteps}/{self.total} steps  {self._status()}", file=sys.stderr)
            self._next_line += 0.1
        return True

    def _on_training_end(self) -> None:
        if self._bar is not None:
            self._bar.update(self._task, completed=self.num_timesteps, status=self._status())
            self._bar.stop()


class Checkpoints(BaseCallback):
    """Export the policy (safe format) every ``every`` steps to ``checkpoints/step_N``."""

    def __init__(self, every: int, export):
        super().__init__()
        self.every, self.export, self._next = max(int(every), 1), export, max(int(every), 1)

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self.export(f"checkpoints/step_{self.num_timesteps:09d}", evaluation=None)
            self._next += self.every
        return True


# --- the run -------------------------------------------------------------------------------

def _versions() -> dict[str, str]:
    import stable_baselines3

    return {"dockbench": dockbench.__version__, "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__, "numpy": np.__version__, "gymnasium": gym.__version__,
            "python": platform.python_version()}


def _git_revision() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent,
                             capture_output=True, text=True, timeout=5)
        return (out.stdout.strip() or None) if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def _curves(rows: list[dict[str, Any]], points: int = 100) -> dict[str, list]:
    """Training curves binned to <= ``points`` points (the full log is episodes.csv)."""
    if not rows:
        return {}
    edges = np.unique(np.linspace(0, len(rows), min(points, len(rows)) + 1).astype(int))
    out: dict[str, list] = {"episode": [], "timesteps": [], "return_mean": [], "success_rate": [],
                            "impact_velocity_median_mps": [], "epsilon": []}
    for lo, hi in zip(edges[:-1], edges[1:]):
        chunk = rows[lo:hi]
        impacts = [r["impact_velocity_mps"] for r in chunk if r["impact_velocity_mps"] is not None]
        out["episode"].append(chunk[-1]["episode"])
        out["timesteps"].append(chunk[-1]["timesteps"])
        out["return_mean"].append(round(float(np.mean([r["return"] for r in chunk])), 4))
        out["success_rate"].append(round(float(np.mean([r["success"] for r in chunk])), 4))
        out["impact_velocity_median_mps"].append(round(float(np.median(impacts)), 4) if impacts else None)
        eps = chunk[-1]["epsilon"]
        out["epsilon"].append(round(float(eps), 4) if eps is not None else None)
    return out


def train(recipe: Recipe, suite: Suite, *, out: Path, seed: int = 0, condition: str | None = None,
          timesteps: int | None = None, eval_episodes: int | None = None, command: str = "",
          progress: bool = True, threads: int = 1) -> TrainResult:
    """Train ``recipe`` on ``suite``'s training split, export and evaluate it; see the module doc.

    ``timesteps`` overrides the recipe's budget (and drops its episode cap).

    Args:
        recipe: What to train (algorithm, hyperparameters, features).
        suite: The suite whose training split is used.
        out: Output directory (policy.npz/.json, model.zip, logs, evaluation.json).
        seed: Seed of the training.
        condition: Train on one condition only; None: all.
        timesteps: Environment steps; None: the recipe's budget.
        eval_episodes: Held-out episodes per condition; None: the recipe's.
        command: The command line recorded in the policy metadata.
        progress: Show training progress.
        threads: torch threads.

    Returns:
        What was written and the evaluation summary.
    """
    torch.set_num_threads(threads)  # 2 threads were measured several times slower here
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()

    # 1. the problem: training split of the suite, with the recipe's reward
    train_suite = training_suite(suite, recipe)
    scaling, mapping = observation_scaling(suite, recipe), action_mapping(suite, recipe)
    max_episodes = 0 if timesteps is not None else recipe.max_episodes
    budget = timesteps or recipe.timesteps or recipe.max_episodes * suite.max_steps
    n_envs = recipe.algo.n_envs if isinstance(recipe.algo, PPOConfig) else 1
    env = DummyVecEnv([lambda: make_env(train_suite, recipe, condition) for _ in range(n_envs)])
    tf_s = env.envs[0].unwrapped.encoder.tf
    if isinstance(recipe.algo, PPOConfig) and recipe.algo.normalize_reward:
        env = VecNormalize(env, norm_obs=False, norm_reward=True, gamma=recipe.algo.gamma)

    # 2. the model, logging to CSV
    model = make_model(recipe, env, seed)
    model.set_logger(configure(str(out), ["csv"]))

    # 3. the exporter used by checkpoints and at the end
    log = EpisodeLog(out / "episodes.csv", max_episodes)

    def export(stem: str, evaluation: dict | None) -> Path:
        kind, arrays = policy_arrays(model, recipe.agent)
        meta = {
            "agent": recipe.agent, "algorithm": ALGORITHM_NAMES[recipe.agent], "preset": recipe.preset,
            "seed": seed, "timesteps": int(model.num_timesteps), "episodes": len(log.rows),
            "suite": {"name": suite.name, "source": suite.source, "condition": condition,
                      "conditions": [c.name for c in suite.conditions], "dt_s": suite.dynamics.dt_s,
                      "u_min_mps2": suite.dynamics.u_min_mps2, "u_max_mps2": suite.dynamics.u_max_mps2,
                      "delta_u_mps2": suite.dynamics.delta_u_mps2, "split": "train",
                      "training_reward": dataclasses.asdict(train_suite.reward)},
            "observation": {"mode": recipe.observation, "tf_s": tf_s, **scaling.to_dict(),
                            "stack": recipe.observation_stack,
                            "features": ["height_m", "velocity_mps", "hdot_estimate_mps"][:len(scaling.scale)],
                            "formula": "x = ObservationEncoder(mode, dt_s, tf_s).encode(obs) / scale; the network "
                                       "sees the last `stack` x, oldest first (episode start: repeated)"},
            "action": mapping.to_dict(),
            "network": {"kind": kind, "hidden": list(recipe.algo.net_arch), "activation": "tanh",
                        "decision": "argmax Q" if recipe.agent != "ppo" else "Gaussian mean"},
            "recipe": recipe.to_dict(), "command": command, "argv": list(sys.argv),
            "versions": _versions(), "git_revision": _git_revision(),
            "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "training": {"wall_time_s": round(time.perf_counter() - t_start, 2),
                         "threads": threads, "n_envs": n_envs, "curves": _curves(log.rows)},
            "evaluation": evaluation,
        }
        return write_policy(out / stem, arrays, meta)

    # 4. learn
    every = budget // max(recipe.checkpoints, 1) if recipe.checkpoints else budget + 1
    callbacks = CallbackList([log, Progress(budget, log, progress, f"{recipe.agent}/{recipe.preset}"),
                              Checkpoints(every, export)])
    model.learn(total_timesteps=budget, callback=callbacks, log_interval=10 if n_envs == 1 else 1)
    model.save(out / "model.zip")
    policy_path = export("policy", evaluation=None)

    # 5. held-out check of the exported file itself (numpy inference, eval split)
    controller = load_controller(recipe.agent, policy_path)
    n_eval = recipe.eval_episodes if eval_episodes is None else eval_episodes
    evaluation: dict[str, Any] = {}
    if n_eval > 0:
        results = evaluate(controller, suite, episodes=n_eval, split="eval")
        evaluation = {"split": "eval", "episodes_per_condition": n_eval, "summary": summarize(results, seed=seed)}
        (out / "evaluation.json").write_text(json.dumps(evaluation, indent=1) + "\n")
        print(format_summary(evaluation["summary"]), file=sys.stderr)
    policy_path = export("policy", evaluation=evaluation or None)
    env.close()
    return TrainResult(out, policy_path, int(model.num_timesteps), len(log.rows), evaluation)
