"""Gymnasium environment ``dockbench/DeckLanding-v0`` on the same core as the harness.

Owns: the RL view of a landing episode -- observation encoding, the paper's action sets and
reward (Eq. 33), termination and truncation. Does not own: physics, sensors or touchdown
(``dockbench.simulation``, which the harness runs too; a test pins the two to identical
rollouts).

Scenarios come from the suite's *training* split by default (seeds disjoint from the
evaluation scenarios the harness runs); ``reset(options={"condition": c, "index": i,
"split": "eval"})`` reproduces a specific scenario.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dockbench import ENV_ID
from dockbench.errors import ConfigError
from dockbench.features import ObservationEncoder
from dockbench.scenarios import SPLITS, make_scenario
from dockbench.simulation import LandingSim
from dockbench.suites import Suite, load_suite

__all__ = ["DeckLandingEnv", "ENV_ID", "discrete_thrust"]


def discrete_thrust(action, u0, delta_u):
    """The paper's A_d = [U+, U0, U-]: index 0 -> U0 + dU, 1 -> U0, 2 -> U0 - dU (an index,
    or an integer array of them with ``u0`` per row).

    Args:
        action: An index in {0, 1, 2}, or an integer array of them.
        u0: Hover thrust U0, m/s^2 (a number, or an array with one per row).
        delta_u: Thrust step dU, m/s^2.

    Returns:
        The thrust per nominal mass, m/s^2 (an array for an array ``action``). The index is
        not checked here.
    """
    a = action if isinstance(action, np.ndarray) and action.ndim else int(action)
    return u0 + (1 - a) * delta_u


class DeckLandingEnv(gym.Env):
    """Land on a heaving deck. Observation [h, dz/dt] (measured); thrust per mass as action.

    Args:
        suite: suite name, path or :class:`Suite` (default "offshore").
        condition: condition name, or None to draw one uniformly at each reset.
        action: "continuous" (Box [u_min, u_max]) or "discrete" (the paper's 3 actions).
        observation: "paper" ([h, dz/dt]) or "extended" (adds a dh/dt estimate).
        split: scenario split drawn at reset ("train" by default; "eval" for evaluation).
        render_mode: must be None (the environment has no rendering).

    Raises:
        ConfigError: the suite cannot be loaded, ``condition`` is not one of its conditions,
            or ``action``, ``observation``, ``split`` or ``render_mode`` is not one of the
            values above.
    """

    metadata = {"render_modes": []}

    def __init__(self, suite: str | Suite = "offshore", condition: str | None = None,
                 action: str = "continuous", observation: str = "paper", split: str = "train",
                 render_mode: str | None = None):
        self.suite = suite if isinstance(suite, Suite) else load_suite(suite)
        if condition is not None:
            self.suite.condition(condition)
        if action not in ("continuous", "discrete"):
            raise ConfigError(f"action must be 'continuous' or 'discrete', got {action!r}")
        if split not in SPLITS:
            raise ConfigError(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
        if render_mode is not None:
            raise ConfigError(f"render_mode: DeckLanding-v0 has no rendering, got {render_mode!r}")
        self.condition, self.action_kind, self.split = condition, action, split
        self.render_mode = None
        d = self.suite.dynamics
        self.encoder = ObservationEncoder(observation, d.dt_s)
        # finite, generous bounds (heights within the suite's box, speeds far beyond physical)
        bound = np.full(self.encoder.size, 1.0e4, dtype=np.float32)
        self.observation_space = spaces.Box(-bound, bound, dtype=np.float32)
        if action == "discrete":
            self.action_space = spaces.Discrete(3)
        else:
            self.action_space = spaces.Box(np.float32(d.u_min_mps2), np.float32(d.u_max_mps2),
                                           shape=(1,), dtype=np.float32)
        self.sim: LandingSim | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode on a scenario of the suite.

        Args:
            seed: Seeds the environment's random draws (condition and index), as in Gymnasium.
            options: ``condition``, ``index`` and ``split`` of the scenario; each one not
                given is the constructor's, or drawn (condition uniformly; index in
                [0, 2**31 - 1)).

        Returns:
            (observation, info): the encoded first measurements, float32 of shape (2,) or (3,),
            and ``{"condition", "index", "split"}`` of the scenario.

        Raises:
            ConfigError: an unknown option, or a scenario key ``make_scenario`` refuses.
        """
        super().reset(seed=seed)
        options = dict(options or {})
        names = [c.name for c in self.suite.conditions]
        condition = options.pop("condition", self.condition)
        if condition is None:
            condition = names[int(self.np_random.integers(len(names)))]
        index = options.pop("index", None)
        if index is None:
            index = int(self.np_random.integers(0, 2**31 - 1))
        split = options.pop("split", self.split)
        if options:
            raise ConfigError(f"unknown reset option(s) {sorted(options)}; valid: condition, index, split")
        self.scenario = make_scenario(self.suite, condition, index, split)
        self.spec_ = self.scenario.episode_spec()
        self.sim = LandingSim(self.scenario)
        self.encoder.reset()
        obs = self.sim.reset()
        self._obs = obs
        return self.encoder.encode(obs), {"condition": condition, "index": index, "split": split}

    def _thrust(self, action) -> float:
        if self.action_kind == "discrete":
            a = np.asarray(action)
            if a.size != 1 or not np.issubdtype(a.dtype, np.integer) or not 0 <= int(a.reshape(-1)[0]) <= 2:
                raise ValueError(f"a discrete action is one integer in {{0, 1, 2}} (U0 + dU, U0, U0 - dU), "
                                 f"got {action!r}")
            u0 = self.spec_.plant.hover_thrust(self._obs.altitude_m)
            return discrete_thrust(int(a.reshape(-1)[0]), u0, self.spec_.delta_u_mps2)
        return float(np.asarray(action, dtype=np.float64).reshape(-1)[0])

    def step(self, action):
        """Apply one action for one control period.

        Args:
            action: A thrust per nominal mass, m/s^2 (continuous: a number or a one-element
                array), or an index in {0, 1, 2} (discrete).

        Returns:
            (observation, reward, terminated, truncated, info) as in Gymnasium: terminated on
            touchdown or out of bounds, truncated on timeout; ``info`` holds ``u_applied`` and
            ``reason``, after a touchdown its impact velocity (m/s), time to land (s), UAV and
            deck velocities (m/s) and ``success``, and ``success = False`` for another end.

        Raises:
            RuntimeError: :meth:`reset` was not called, or the episode is over.
            ValueError: a discrete action that is not one integer in {0, 1, 2}, or a
                continuous action that is not finite.
        """
        if self.sim is None:
            raise RuntimeError("call reset() before step()")
        u = self._thrust(action)
        if not math.isfinite(u):
            raise ValueError(f"action must be finite, got {action!r}")
        out = self.sim.step(u)
        self._obs = out.obs
        reward = self._reward(out)
        terminated = out.reason in ("landed", "out_of_bounds")
        truncated = out.reason == "timeout"
        info: dict[str, Any] = {"u_applied": out.u_applied, "reason": out.reason}
        if out.touchdown is not None:
            td = out.touchdown
            info.update(impact_velocity_mps=td.impact_velocity_mps, time_to_land_s=td.t_s,
                        uav_velocity_mps=td.uav_velocity_mps, deck_velocity_mps=td.deck_velocity_mps,
                        success=td.impact_velocity_mps <= self.suite.success.impact_velocity_max_mps)
        elif out.done:
            info["success"] = False
        return self.encoder.encode(out.obs), reward, terminated, truncated, info

    def _reward(self, out) -> float:
        r_cfg = self.suite.reward
        h = max(out.height_m, 0.0)
        v_des = self.suite.reference.desired_velocity(self.sim.t, h)
        r = -r_cfg.k1 * h - r_cfg.k2 * abs(out.rel_velocity_mps - v_des)
        if out.touchdown is not None:
            v = out.touchdown.impact_velocity_mps
            r -= r_cfg.impact_penalty * v
            if v <= self.suite.success.impact_velocity_max_mps:
                r += r_cfg.landing_bonus
        elif out.done:
            r -= r_cfg.failure_penalty
        return float(r * r_cfg.scale)

