"""Agent presets: the paper's Table 1 exactly, and ours (``tuned``), as typed recipes.

Owns: :class:`DQNConfig` and :class:`PPOConfig` (stable-baselines3 hyperparameters, one
docstring per field), :class:`Recipe` (everything else ``dockbench train`` decides:
observation, scaling, action mapping, reward, budget), and the table ``PRESETS``. Does not own
training (``dockbench.agents.train``). Light: no torch here, the CLI imports it to validate.

``paper`` (Table 1 and Table 2 of Ali, Gupta & Hashim 2024, as the issue lists them): DQNs lr
1e-5, batch 64, gamma 0.995, memory 10 000, target sync every 10 steps with soft-update
weight 0.8, gradient clip 1, warm start 200, epsilon 1 -> 0.05 over the first 80 of 500
episodes; PPO lr 3e-4, batch 5, gamma 0.99, clip 0.2, learning frequency 20 (n_steps), 4
epochs, GAE lambda 0.95; networks 32-32-16 tanh; the state [z - z_w, z dot] fed raw (the
released code does not normalize), the suite's own reward (Eq. 33), 500 episodes.
What the tables leave open is SB3's default, listed in :data:`PAPER_GAPS`.

``tuned`` (ours; chosen on *training-split* scenarios only, see the README of this package):
the observation adds the relative-velocity estimate (``"extended"``) -- without the deck's
velocity no policy can match it at touchdown -- scaled to O(1); PPO's action is centred on
hover; the reward adds the terminal terms of the ``offshore`` suite (landing bonus, impact
and failure penalties), because Eq. 33 alone pays an agent to end the episode early, soft or
not; more timesteps and 8 parallel environments for PPO.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

from dockbench.errors import ConfigError

__all__ = ["DQNConfig", "PPOConfig", "Recipe", "PRESETS", "PRESET_NAMES", "AGENT_IDS",
           "get_recipe", "PAPER_GAPS"]

AGENT_IDS = ("dqn", "double-dqn", "dueling-dqn", "ppo")
PRESET_NAMES = ("paper", "tuned")


@dataclass(frozen=True)
class DQNConfig:
    """Hyperparameters of the DQN family (SB3's names and meanings)."""

    learning_rate: float = 1e-5
    """Adam step size alpha."""
    batch_size: int = 64
    """Transitions per gradient step."""
    gamma: float = 0.995
    """Discount factor."""
    buffer_size: int = 10_000
    """Replay memory capacity C, transitions."""
    learning_starts: int = 200
    """Transitions collected before the first gradient step (the paper's warm start)."""
    train_freq: int = 1
    """Environment steps between gradient updates (Algorithm 1 updates every step)."""
    gradient_steps: int = 1
    """Gradient steps per update."""
    n_steps: int = 1
    """Steps of the n-step return in the TD target (1 = the paper's one-step target)."""
    target_update_interval: int = 10
    """Environment steps between target-network updates (Table 1: target sync frequency)."""
    tau: float = 0.8
    """Target update weight: target <- tau * online + (1 - tau) * target (Table 1: soft update weight)."""
    max_grad_norm: float = 1.0
    """Gradient-norm clip (Table 1: gradient clipping value)."""
    exploration_initial_eps: float = 1.0
    """Epsilon at the start."""
    exploration_final_eps: float = 0.05
    """Epsilon after the decay."""
    exploration_episodes: int = 80
    """Epsilon decays linearly over this many episodes (the paper: 80 of 500); 0 = use exploration_fraction."""
    exploration_fraction: float = 0.1
    """Share of the timesteps over which epsilon decays when exploration_episodes is 0."""
    td_loss: Literal["mse", "huber"] = "mse"
    """"mse" is the paper's Eq. 34/36; "huber" is SB3's default (Mnih 2015's clipped error)."""
    net_arch: tuple[int, ...] = (32, 32, 16)
    """Hidden layer sizes, tanh (Table 2). Dueling: trunk = all but the last, streams = the last."""


@dataclass(frozen=True)
class PPOConfig:
    """Hyperparameters of PPO (SB3's names and meanings); continuous diagonal-Gaussian policy."""

    learning_rate: float = 3e-4
    """Adam step size (actor and critic share it, as in Table 1)."""
    lr_schedule: Literal["constant", "linear"] = "constant"
    """"linear" anneals the step size to 0 over the budget (steadies late training)."""
    n_steps: int = 20
    """Environment steps per environment between updates (Table 1: learning frequency)."""
    batch_size: int = 5
    """Minibatch size."""
    n_epochs: int = 4
    """Passes over each rollout (Table 1: learning epochs)."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_range: float = 0.2
    """Likelihood-ratio clip epsilon_PPO."""
    ent_coef: float = 0.0
    """Entropy bonus weight."""
    vf_coef: float = 0.5
    """Value-loss weight."""
    max_grad_norm: float = 0.5
    """Gradient-norm clip (SB3's default; Table 1 clips only the DQNs)."""
    target_kl: float | None = None
    """Stop an update's epochs early when the approximate KL exceeds this (None = never)."""
    normalize_reward: bool = False
    """Scale rewards by a running std of the discounted return (SB3 VecNormalize; no effect on inference)."""
    log_std_init: float = 0.0
    """Initial log standard deviation of the Gaussian, in units of the [-1, 1] action."""
    n_envs: int = 1
    """Parallel environments (DummyVecEnv) collecting each rollout."""
    net_arch: tuple[int, ...] = (32, 32, 16)
    """Hidden sizes of the actor and of the critic (separate networks), tanh (Table 2)."""


@dataclass(frozen=True)
class Recipe:
    """What ``dockbench train AGENT --preset P`` does, besides the algorithm's hyperparameters."""

    agent: str
    """Registry id: dqn, double-dqn, dueling-dqn or ppo."""
    preset: str
    """paper or tuned."""
    algo: DQNConfig | PPOConfig
    """The algorithm's hyperparameters."""
    observation: Literal["paper", "extended"] = "paper"
    """Encoder mode: [h, z dot] (the paper's state) or with the filtered dh/dt estimate too."""
    observation_scale: Literal["raw", "suite"] = "raw"
    """"raw" feeds metres and m/s; "suite" divides h by the suite's top start height (velocities by 1 m/s)."""
    observation_stack: int = 1
    """The network sees the last k scaled feature vectors (1 = the current ones, as the paper)."""
    action_center: Literal["box", "hover"] = "box"
    """PPO: a = 0 means the middle of [u_min, u_max] ("box", gymnasium's RescaleAction) or hover g ("hover")."""
    action_half_range_mps2: float = 0.0
    """PPO: thrust change at a = +-1, m/s^2; 0 = the largest symmetric range inside the box."""
    reward: tuple[tuple[str, float], ...] = ()
    """Overrides of the suite's [reward] used for training only (dataclasses.replace); () = the suite's."""
    timesteps: int | None = None
    """Training budget in environment steps; None = max_episodes x the suite's steps per episode."""
    max_episodes: int = 0
    """Stop after this many episodes (the paper: 500); 0 = no cap. Dropped when --timesteps is given."""
    eval_episodes: int = 10
    """Held-out (eval split) episodes per condition after training."""
    checkpoints: int = 5
    """Policy checkpoints written during training (evenly spaced)."""
    notes: str = ""
    """Why the recipe is what it is (copied into the policy metadata)."""

    def to_dict(self) -> dict[str, Any]:
        """The recipe as plain data (for the policy metadata).

        Returns:
            Every field; ``algo`` as a dict with its class name under ``"type"``.
        """
        d = dataclasses.asdict(self)
        d["algo"] = {"type": type(self.algo).__name__, **dataclasses.asdict(self.algo)}
        d["reward"] = dict(self.reward)
        return d

    def with_algo(self, **changes: Any) -> Recipe:
        """A copy with some hyperparameters changed.

        Args:
            **changes: Fields of ``algo`` and their new values.

        Returns:
            The new recipe (this one is unchanged).
        """
        return dataclasses.replace(self, algo=dataclasses.replace(self.algo, **changes))


PAPER_GAPS = {
    "dqn": "Table 1 leaves open: gradient steps per env step (1, Algorithm 1), optimizer (Adam), "
           "loss (squared error, Eq. 34); 'target sync 10' is read as every 10 env steps with "
           "SB3's polyak weight tau = 0.8; epsilon decay is linear over episodes (Fig. 6 shows "
           "exponential to 0.01 in the text, 0.05 in the caption and the issue).",
    "ppo": "Table 1's 'memory 10 000' has no meaning for on-policy PPO (the rollout is n_steps = 20); "
           "value and entropy weights and gradient clip are SB3's defaults (0.5, 0, 0.5); the "
           "output is a 1-D Gaussian mean, not Table 2's '1 neuron, softmax' (a softmax over one "
           "output is the constant 1).",
}

_PAPER_NOTE = "Table 1/2 of the seed paper; gaps filled with SB3 defaults: "
# Eq. 33 alone pays an agent to end the episode early, soft or hard: add terminal terms (a
# bonus for a success, a penalty growing with the impact velocity, one for a timeout), and
# weaken the per-step terms so the touchdown dominates (k1 0.5 -> 0.1, k2 1.5 -> 0.5).
_TUNED_REWARD = (("k1", 0.1), ("k2", 0.5), ("scale", 0.1), ("landing_bonus", 20.0),
                 ("impact_penalty", 60.0), ("failure_penalty", 40.0))

_PAPER_DQN = DQNConfig()
_TUNED_DQN = DQNConfig(learning_rate=3e-4, batch_size=128, gamma=0.99, buffer_size=100_000,
                       learning_starts=2_000, train_freq=4, gradient_steps=1, n_steps=3,
                       target_update_interval=1_000, tau=1.0, max_grad_norm=10.0,
                       exploration_final_eps=0.02, exploration_episodes=0, exploration_fraction=0.1,
                       td_loss="huber")
_PAPER_PPO = PPOConfig()
_TUNED_PPO = PPOConfig(learning_rate=3e-4, lr_schedule="linear", n_steps=256, batch_size=256, n_epochs=10,
                       gamma=0.99, gae_lambda=0.95, clip_range=0.2, ent_coef=0.0, log_std_init=-1.0, n_envs=8)


def _paper(agent: str) -> Recipe:
    algo = _PAPER_PPO if agent == "ppo" else _PAPER_DQN
    gaps = PAPER_GAPS["ppo" if agent == "ppo" else "dqn"]
    return Recipe(agent, "paper", algo, observation="paper", observation_scale="raw",
                  action_center="box", max_episodes=500, notes=_PAPER_NOTE + gaps)


def _tuned(agent: str) -> Recipe:
    if agent == "ppo":
        return Recipe(agent, "tuned", _TUNED_PPO, observation="extended", observation_scale="suite",
                      observation_stack=4, action_center="hover", action_half_range_mps2=0.0,
                      reward=_TUNED_REWARD, timesteps=2_000_000,
                      notes="extended observation (relative-velocity estimate), scaled; action centred on "
                            "hover; terminal reward terms (bonus 20, impact 60|v|, failure 40); 8 envs x 256 steps, 10 epochs.")
    return Recipe(agent, "tuned", _TUNED_DQN, observation="extended", observation_scale="suite",
                  observation_stack=4, reward=_TUNED_REWARD, timesteps=600_000,
                  notes="extended observation, scaled; terminal reward terms (bonus 20, impact 60|v|, failure 40); SB3-zoo-like DQN "
                        "settings (hard target updates every 1000 steps, train every 4, Huber loss).")


PRESETS: dict[tuple[str, str], Recipe] = {
    (agent, preset): (_paper if preset == "paper" else _tuned)(agent)
    for agent in AGENT_IDS for preset in PRESET_NAMES
}


def get_recipe(agent: str, preset: str) -> Recipe:
    """The recipe of ``agent`` under ``preset`` (raises ConfigError naming the valid ones).

    Args:
        agent: ``"dqn"``, ``"double-dqn"``, ``"dueling-dqn"`` or ``"ppo"``.
        preset: ``"paper"`` or ``"tuned"``.

    Returns:
        The shipped recipe.

    Raises:
        ConfigError: ``agent`` or ``preset`` is unknown (with the closest valid name).
    """
    from dockbench.config import closest

    if agent not in AGENT_IDS:
        hint = closest(agent, AGENT_IDS)
        raise ConfigError(f"unknown agent {agent!r}; valid: {', '.join(AGENT_IDS)}"
                          + (f" (did you mean {hint!r}?)" if hint else ""))
    if preset not in PRESET_NAMES:
        hint = closest(preset, PRESET_NAMES)
        raise ConfigError(f"--preset must be one of {', '.join(PRESET_NAMES)}, got {preset!r}"
                          + (f" (did you mean {hint!r}?)" if hint else ""))
    return PRESETS[(agent, preset)]

