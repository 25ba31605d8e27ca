"""Trained agents as landing controllers: numpy inference behind the Controller protocol.

Owns: :class:`AgentController` (reset -> a fresh ``ObservationEncoder`` of the mode the policy
was trained with; act -> encode, scale, stack, network, action -> U) and the registry factories
``dqn``, ``double_dqn``, ``dueling_dqn`` and ``ppo``: called with no argument they load the
policy shipped in ``dockbench/agents/policies`` (trained on ``offshore``); with
``policy_path=`` a file ``dockbench train`` wrote. ``*_paper`` load the shipped policies
trained on the ``paper`` suite (its dynamics differ: dt 0.1 s, +-1 m/s^2, 10 m). Does not own: training (``dockbench.agents.train``) or file formats
(``dockbench.agents.policyfile``).

Nothing here imports torch: evaluation stays fast to start and ~10 us per decision.
``reset_batch`` / ``act_batch`` run many episodes at once (``dockbench.batch.run_batch``):
the same pipeline over arrays, the network evaluated row by row as for a single input, so a
batched row is bit-identical to the one-episode path's.
Decisions are deterministic -- the greedy action for the DQNs, the Gaussian mean for PPO.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from dockbench.agents.policyfile import AGENTS, PolicyFile, read_policy
from dockbench.agents.spaces import FeatureStack
from dockbench.controller import EpisodeSpec, Observation
from dockbench.env import discrete_thrust
from dockbench.errors import ControllerNotFoundError
from dockbench.features import ObservationEncoder

__all__ = ["AgentController", "load_controller", "shipped_policy_path", "SHIPPED_VARIANTS",
           "dqn", "double_dqn", "dueling_dqn", "ppo",
           "dqn_paper", "double_dqn_paper", "dueling_dqn_paper", "ppo_paper"]

SHIPPED_VARIANTS = ("", "paper")
"""Shipped policies per agent: ``<agent>.json`` (trained on ``offshore``, the default) and
``<agent>-paper.json`` (trained on the ``paper`` suite: dt 0.1 s, +-1 m/s^2, a 10 m descent)."""


class AgentController:
    """Run an exported policy: the same encoder, scaling and action mapping as in training.

    Args:
        policy: a loaded :class:`PolicyFile`.
        name: the controller id shown in results (default: the agent id).

    Raises:
        ConfigError: the policy's stack depth is not an integer in [1, 64].
    """

    privileged = False

    def __init__(self, policy: PolicyFile, name: str | None = None):
        self.policy = policy
        self.name = name or policy.agent
        self._net = policy.network
        self._inv_scale = policy.scaling.inverse.astype(np.float32)
        self._discrete = policy.action.kind == "discrete"
        self._encoder: ObservationEncoder | None = None
        n = policy.scaling.inverse.size
        self._stack = FeatureStack(policy.stack, n) if policy.stack > 1 else None
        self._fresh = True

    def reset(self, spec: EpisodeSpec) -> None:
        """Start an episode: a fresh encoder and feature history for ``spec``.

        Args:
            spec: The episode's spec.

        Raises:
            ConfigError: the policy's observation mode or filter time constant is invalid.
        """
        self._encoder = ObservationEncoder(self.policy.observation_mode, spec.dt_s, self.policy.observation_tf_s)
        self._plant = spec.plant
        self._delta_u = spec.delta_u_mps2
        self._u_lo, self._u_hi = spec.u_min_mps2, spec.u_max_mps2
        self._fresh = True

    def act(self, obs: Observation) -> float:
        """The policy's thrust command for ``obs`` (greedy action, or the mean for PPO).

        Args:
            obs: The measurements at this instant.

        Returns:
            U, thrust per nominal mass, m/s^2, clipped to [u_min, u_max].

        Raises:
            RuntimeError: :meth:`reset` was not called.
        """
        x = self.features(obs)
        if self._discrete:
            u = discrete_thrust(self._net.greedy(x), self._plant.hover_thrust(obs.altitude_m), self._delta_u)
        else:
            u = self.policy.action.thrust(float(self._net(x)[0]))
        # the plant saturates anyway (as in training); clipping here keeps the command in the box
        # when U0(z) +- dU pokes out of it (the paper suite's drag-on-position hover term)
        return self._u_lo if u < self._u_lo else (self._u_hi if u > self._u_hi else u)

    def features(self, obs: Observation) -> np.ndarray:
        """What the network sees for ``obs`` (advances the encoder and history like :meth:`act`).

        Args:
            obs: The measurements at this instant.

        Returns:
            The scaled (and stacked) features, float32.

        Raises:
            RuntimeError: :meth:`reset` was not called.
        """
        if self._encoder is None:
            raise RuntimeError(f"{self.name}: call reset(spec) before act(obs)")
        x = self._encoder.encode(obs) * self._inv_scale
        if self._stack is None:
            return x
        x = self._stack.reset(x) if self._fresh else self._stack.push(x)
        self._fresh = False
        return x

    # -- batched path (dockbench.batch.run_batch) ------------------------------------------
    def reset_batch(self, specs: list[EpisodeSpec]) -> None:
        """Forget every episode; ``specs[e]`` is episode e of the coming :meth:`act_batch` calls.

        Args:
            specs: One spec per episode.

        Raises:
            ValueError: the specs differ in plant, thrust step or limits, or control period
                (``run_batch`` then runs them as batches of one).
        """
        from dockbench.batch import shared

        self._bspec = {f: shared(specs, f) for f in ("plant", "delta_u_mps2", "u_min_mps2", "u_max_mps2")}
        self._bencoder = ObservationEncoder(self.policy.observation_mode, shared(specs, "dt_s"),
                                            self.policy.observation_tf_s)
        self._bencoder.reset_rows(len(specs))
        if self._stack is not None:
            self._stack.reset_rows(len(specs))

    def act_batch(self, obs) -> np.ndarray:
        """:meth:`act` for every row of a ``BatchObservation``: the same encoder, scaling,
        stack, network and action mapping, elementwise or row by row (``NumpyNetwork.rows``),
        so a row equals the one-episode path's and never depends on the rest of the batch.

        Args:
            obs: The measurements of the running episodes (``obs.index`` names them).

        Returns:
            U per row, m/s^2, clipped to [u_min, u_max], shape (rows,).
        """
        sp, e = self._bspec, obs.index
        x = self._bencoder.encode_rows(e, obs.height_m, obs.velocity_mps) * self._inv_scale
        if self._stack is not None:
            x = self._stack.push_rows(e, x)
        if self._discrete:
            u = discrete_thrust(self._net.greedy_rows(x), sp["plant"].hover_thrust(obs.altitude_m),
                                sp["delta_u_mps2"])
        else:
            u = self.policy.action.thrust(self._net.rows(x)[:, 0])
        return np.minimum(np.maximum(u, sp["u_min_mps2"]), sp["u_max_mps2"])

    def config(self) -> dict:
        """What the run manifest records: the policy file, its provenance and training curves.

        Returns:
            ``policy_file``, ``weights_sha256`` and the metadata's provenance keys it has.
        """
        m = self.policy.metadata
        keep = ("agent", "algorithm", "preset", "seed", "timesteps", "episodes", "suite", "observation",
                "action", "network", "command", "versions", "git_revision", "created_utc", "training")
        return {"policy_file": str(self.policy.path), "weights_sha256": m.get("weights", {}).get("sha256"),
                **{k: m[k] for k in keep if k in m}}

    def __repr__(self) -> str:
        m = self.policy.metadata
        return (f"AgentController({self.name!r}, preset={m.get('preset')!r}, "
                f"suite={m.get('suite', {}).get('name')!r}, timesteps={m.get('timesteps')!r})")


def shipped_policy_path(agent: str, variant: str = "") -> Path:
    """Where the package keeps a shipped policy: ``policies/<agent>[-<variant>].json``.

    Args:
        agent: The agent id.
        variant: ``""`` (trained on ``offshore``) or ``"paper"``.

    Returns:
        The path (the file may not exist).

    Raises:
        ControllerNotFoundError: ``variant`` is unknown.
    """
    if variant not in SHIPPED_VARIANTS:
        raise ControllerNotFoundError(f"unknown shipped variant {variant!r}; valid: "
                                      f"{', '.join(repr(v) for v in SHIPPED_VARIANTS)}")
    stem = f"{agent}-{variant}" if variant else agent
    return Path(str(resources.files("dockbench.agents") / "policies" / f"{stem}.json"))


def load_controller(agent: str, policy_path: str | Path | None = None, *,
                    trust_model: bool = False, variant: str = "") -> AgentController:
    """The controller for ``agent`` from ``policy_path`` (default: the shipped policy ``variant``).

    Args:
        agent: ``"dqn"``, ``"double-dqn"``, ``"dueling-dqn"`` or ``"ppo"``.
        policy_path: A policy file; None: the shipped one.
        trust_model: Allow a pickled SB3 ``.zip``.
        variant: The shipped variant (``""`` or ``"paper"``), without ``policy_path``.

    Returns:
        The controller (named ``agent``, or ``agent-variant`` for a shipped variant).

    Raises:
        ControllerNotFoundError: an unknown agent or variant, no shipped policy, or a file of
            the pair is missing.
        UnsafeFileError: a ``.zip`` without ``trust_model``.
        ConfigError: the policy file is inconsistent, corrupt, or for another agent.
    """
    if agent not in AGENTS:
        raise ControllerNotFoundError(f"unknown agent {agent!r}; agents: {', '.join(AGENTS)}")
    if policy_path is None:
        path = shipped_policy_path(agent, variant)
        name = f"{agent}-{variant}" if variant else agent
        if not path.is_file():
            raise ControllerNotFoundError(
                f"no shipped policy {name!r} ({path.name} missing from the package); train one "
                f"with `dockbench train {agent} --out DIR` and evaluate {agent}=DIR/policy.npz")
        return AgentController(read_policy(path, expected_agent=agent), name)
    policy = read_policy(policy_path, trust_model=trust_model, expected_agent=agent)
    return AgentController(policy, agent)


def dqn(policy_path: str | Path | None = None, trust_model: bool = False) -> AgentController:
    """DQN (Mnih et al. 2015) on the paper's three thrust levels.

    ``policy_path`` and ``trust_model``, what it returns and raises: as :func:`load_controller`.
    """
    return load_controller("dqn", policy_path, trust_model=trust_model)


def double_dqn(policy_path: str | Path | None = None, trust_model: bool = False) -> AgentController:
    """Double DQN (van Hasselt et al. 2016).

    ``policy_path`` and ``trust_model``, what it returns and raises: as :func:`load_controller`.
    """
    return load_controller("double-dqn", policy_path, trust_model=trust_model)


def dueling_dqn(policy_path: str | Path | None = None, trust_model: bool = False) -> AgentController:
    """Dueling DQN (Wang et al. 2016).

    ``policy_path`` and ``trust_model``, what it returns and raises: as :func:`load_controller`.
    """
    return load_controller("dueling-dqn", policy_path, trust_model=trust_model)


def ppo(policy_path: str | Path | None = None, trust_model: bool = False) -> AgentController:
    """PPO (Schulman et al. 2017), continuous Gaussian policy; deterministic mean at evaluation.

    ``policy_path`` and ``trust_model``, what it returns and raises: as :func:`load_controller`.
    """
    return load_controller("ppo", policy_path, trust_model=trust_model)


def dqn_paper(policy_path: str | Path | None = None, trust_model: bool = False) -> AgentController:
    """DQN, shipped policy trained on the ``paper`` suite.

    ``policy_path`` and ``trust_model``, what it returns and raises: as :func:`load_controller`.
    """
    return load_controller("dqn", policy_path, trust_model=trust_model, variant="paper")


def double_dqn_paper(policy_path: str | Path | None = None, trust_model: bool = False) -> AgentController:
    """Double DQN, shipped policy trained on the ``paper`` suite.

    ``policy_path`` and ``trust_model``, what it returns and raises: as :func:`load_controller`.
    """
    return load_controller("double-dqn", policy_path, trust_model=trust_model, variant="paper")


def dueling_dqn_paper(policy_path: str | Path | None = None, trust_model: bool = False) -> AgentController:
    """Dueling DQN, shipped policy trained on the ``paper`` suite.

    ``policy_path`` and ``trust_model``, what it returns and raises: as :func:`load_controller`.
    """
    return load_controller("dueling-dqn", policy_path, trust_model=trust_model, variant="paper")


def ppo_paper(policy_path: str | Path | None = None, trust_model: bool = False) -> AgentController:
    """PPO, shipped policy trained on the ``paper`` suite.

    ``policy_path`` and ``trust_model``, what it returns and raises: as :func:`load_controller`.
    """
    return load_controller("ppo", policy_path, trust_model=trust_model, variant="paper")
