"""The value-based agents on stable-baselines3: DQN with the paper's options, Double DQN, Dueling.

Owns: :class:`LandingDQN` -- SB3's DQN with its TD target factored out (:meth:`td_target`),
a choice of TD loss (the paper's squared error, Eq. 34/36, or SB3's Huber) and an
epsilon-greedy schedule counted in *episodes* (the paper: 1 -> 0.05 over the first 80 of 500
episodes); :class:`DoubleDQN` (van Hasselt, Guez & Silver 2016), which overrides only the
target; :class:`DuelingQNetwork` / :class:`DuelingDQNPolicy` (Wang et al. 2016, the paper's
Eq. 35). PPO is SB3's own (``ActorCriticPolicy`` with a diagonal Gaussian). Does not own:
configuration (``dockbench.agents.presets``) or the training loop (``dockbench.agents.train``).

This module imports torch; only training and the opt-in ``--trust-model`` path import it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.dqn.policies import DQNPolicy, QNetwork
from torch import nn

__all__ = ["LandingDQN", "DoubleDQN", "DuelingQNetwork", "DuelingDQNPolicy"]


class LandingDQN(DQN):
    """DQN (Mnih et al. 2015) as SB3 implements it, with two of the paper's options.

    Args (beyond SB3's DQN):
        td_loss: "mse" (the paper's Eq. 34) or "huber" (SB3's default ``smooth_l1_loss``).
        exploration_episodes: if > 0, epsilon falls linearly from ``exploration_initial_eps``
            to ``exploration_final_eps`` over this many completed episodes, then stays;
            otherwise SB3's schedule over ``exploration_fraction`` of the timesteps is used.
    """

    def __init__(self, *args: Any, td_loss: str = "huber", exploration_episodes: int = 0, **kwargs: Any):
        if td_loss not in ("mse", "huber"):
            raise ValueError(f"td_loss must be 'mse' or 'huber', got {td_loss!r}")
        self.td_loss = td_loss
        self.exploration_episodes = int(exploration_episodes)
        super().__init__(*args, **kwargs)

    def td_target(self, batch: ReplayBufferSamples) -> th.Tensor:
        """y = r + gamma (1 - done) max_a' Q_target(s', a'), shape (batch, 1)."""
        discounts = batch.discounts if batch.discounts is not None else self.gamma
        with th.no_grad():
            next_q = self.q_net_target(batch.next_observations).max(dim=1).values.reshape(-1, 1)
            return batch.rewards + (1 - batch.dones) * discounts * next_q

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        # SB3's DQN.train, with the target and the loss as above
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        losses = []
        for _ in range(gradient_steps):
            batch = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            target = self.td_target(batch)
            current = th.gather(self.q_net(batch.observations), dim=1, index=batch.actions.long())
            loss = F.mse_loss(current, target) if self.td_loss == "mse" else F.smooth_l1_loss(current, target)
            losses.append(loss.item())
            self.policy.optimizer.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", float(np.mean(losses)))

    def _on_step(self) -> None:
        super()._on_step()  # target sync every target_update_interval steps, SB3's epsilon
        if self.exploration_episodes > 0:
            frac = min(self._episode_num / self.exploration_episodes, 1.0)
            self.exploration_rate = (self.exploration_initial_eps
                                     + frac * (self.exploration_final_eps - self.exploration_initial_eps))
            self.logger.record("rollout/exploration_rate", self.exploration_rate)


class DoubleDQN(LandingDQN):
    """Double DQN (van Hasselt et al. 2016): the online network picks a', the target values it.

    y = r + gamma (1 - done) Q_target(s', argmax_a' Q_online(s', a')). Decoupling selection
    from evaluation removes the max operator's upward bias. Neither SB3 nor sb3-contrib
    provides it; everything but :meth:`td_target` is :class:`LandingDQN`.
    """

    def td_target(self, batch: ReplayBufferSamples) -> th.Tensor:
        discounts = batch.discounts if batch.discounts is not None else self.gamma
        with th.no_grad():
            best = self.q_net(batch.next_observations).argmax(dim=1, keepdim=True)
            next_q = th.gather(self.q_net_target(batch.next_observations), dim=1, index=best)
            return batch.rewards + (1 - batch.dones) * discounts * next_q


class DuelingQNetwork(QNetwork):
    """Dueling Q-network (Wang et al. 2016; the paper's Eq. 35).

    ``net_arch`` [h1, ..., hk]: a shared trunk h1..h(k-1), then a value stream hk -> 1 and an
    advantage stream hk -> |A|, combined as Q = V + (A - mean_a A). With the paper's
    (32, 32, 16) that is a 32-32 trunk and two 16-unit streams.
    """

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Discrete,
                 features_extractor: BaseFeaturesExtractor, features_dim: int,
                 net_arch: list[int] | None = None, activation_fn: type[nn.Module] = nn.Tanh,
                 normalize_images: bool = True) -> None:
        BasePolicy.__init__(self, observation_space, action_space,
                            features_extractor=features_extractor, normalize_images=normalize_images)
        net_arch = list(net_arch or [32, 32, 16])
        if len(net_arch) < 2:
            raise ValueError(f"a dueling network needs >= 2 hidden sizes (trunk + streams), got {net_arch}")
        self.net_arch, self.activation_fn, self.features_dim = net_arch, activation_fn, features_dim
        n_actions = int(self.action_space.n)
        # output_dim -1: no output layer, so the trunk ends in its activation
        self.trunk = nn.Sequential(*create_mlp(features_dim, -1, net_arch[:-1], activation_fn))
        self.value = nn.Sequential(*create_mlp(net_arch[-2], 1, net_arch[-1:], activation_fn))
        self.advantage = nn.Sequential(*create_mlp(net_arch[-2], n_actions, net_arch[-1:], activation_fn))

    def forward(self, obs: th.Tensor) -> th.Tensor:
        features = self.trunk(self.extract_features(obs, self.features_extractor))
        adv = self.advantage(features)
        return self.value(features) + adv - adv.mean(dim=1, keepdim=True)


class DuelingDQNPolicy(DQNPolicy):
    """SB3's DQN policy with :class:`DuelingQNetwork` as online and target network."""

    def make_q_net(self) -> DuelingQNetwork:
        net_args = self._update_features_extractor(self.net_args, features_extractor=None)
        return DuelingQNetwork(**net_args).to(self.device)
