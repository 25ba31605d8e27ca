"""The Gymnasium environment: checkers pass, and it runs the harness's core exactly."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import dockbench  # noqa: F401  (registers the env)
from dockbench.env import DeckLandingEnv, discrete_thrust
from dockbench.errors import ConfigError
from dockbench.scenarios import make_scenario
from dockbench.simulation import LandingSim


@pytest.mark.parametrize("action", ["continuous", "discrete"])
@pytest.mark.parametrize("observation", ["paper", "extended"])
def test_gymnasium_and_sb3_checkers_pass(action, observation):
    from gymnasium.utils.env_checker import check_env

    sb3_env_checker = pytest.importorskip("stable_baselines3.common.env_checker",
                                          reason="stable-baselines3 is in the [rl] extra")
    sb3_check_env = sb3_env_checker.check_env

    env = gym.make("dockbench/DeckLanding-v0", suite="smoke", action=action, observation=observation)
    with warnings.catch_warnings():
        warnings.simplefilter("error", category=UserWarning)
        # the action space is [u_min, u_max] in m/s^2, as the paper states; training rescales it
        warnings.filterwarnings("ignore", message=".*symmetric and normalized.*")
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)


def test_env_rollout_equals_core_rollout():
    env = DeckLandingEnv(suite="smoke", action="continuous")
    obs, info = env.reset(seed=3, options={"condition": "ss5", "index": 2, "split": "eval"})
    sim = LandingSim(make_scenario(env.suite, "ss5", 2, "eval"))
    core_obs = sim.reset()
    assert obs.tolist() == pytest.approx([core_obs.height_m, core_obs.velocity_mps], abs=1e-6)
    rng = np.random.default_rng(0)
    while True:
        u = float(rng.uniform(8.0, 12.0))
        obs, r, term, trunc, info = env.step(np.array([u], dtype=np.float32))
        out = sim.step(float(np.float32(u)))
        assert obs.tolist() == pytest.approx([out.obs.height_m, out.obs.velocity_mps], abs=1e-5)
        assert (term or trunc) == out.done
        if out.done:
            break
    if out.touchdown is not None:
        assert info["impact_velocity_mps"] == out.touchdown.impact_velocity_mps


def test_discrete_actions_are_the_papers():
    assert [discrete_thrust(a, 9.81, 1.0) for a in range(3)] == [10.81, 9.81, 8.81]
    env = DeckLandingEnv(suite="paper", action="discrete")
    env.reset(seed=0)
    env.step(0)
    assert env.sim.x is not None
    _, _, _, _, info = env.step(2)
    # the paper's drag-on-position hover: U0 = g + k_fdz z / m at the measured altitude
    assert info["u_applied"] == pytest.approx(9.81 + 6.354e-4 * env._obs.altitude_m - 1.0, abs=1e-2)


def test_reset_is_deterministic_by_seed_and_uses_training_split():
    env = DeckLandingEnv(suite="smoke")
    a = env.reset(seed=123)
    b = env.reset(seed=123)
    assert a[1] == b[1] and np.array_equal(a[0], b[0])
    assert a[1]["split"] == "train"


def test_episode_ends_with_touchdown_info_and_reward_is_papers():
    env = DeckLandingEnv(suite="paper", action="continuous")
    env.reset(seed=0)
    total, info, steps = 0.0, {}, 0
    while True:
        obs, r, term, trunc, info = env.step(np.array([9.3], dtype=np.float32))
        total += r
        steps += 1
        assert r <= 0.0  # -k1|h| - k2|e_v| with no bonus in the paper suite
        if term or trunc:
            break
    assert term and "impact_velocity_mps" in info and steps < 100


def test_bad_arguments():
    with pytest.raises(ConfigError, match="action must be 'continuous' or 'discrete'"):
        DeckLandingEnv(suite="smoke", action="box")
    with pytest.raises(ConfigError, match="observation must be one of paper, extended"):
        DeckLandingEnv(suite="smoke", observation="image")
    with pytest.raises(ConfigError, match="unknown condition 'ss9'"):
        DeckLandingEnv(suite="smoke", condition="ss9")
    with pytest.raises(ConfigError, match="unknown reset option"):
        DeckLandingEnv(suite="smoke").reset(options={"sea": 1})


def test_a_discrete_action_outside_the_three_is_refused():
    """step(7) used to extrapolate the thrust to U0 - 6 dU (then clipped); a size-1 array
    (what SB3 hands over) is an action like its integer."""
    import numpy as np

    env = DeckLandingEnv(suite="smoke", action="discrete")
    env.reset(seed=0)
    for bad in (7, -1, 1.5, np.array([0, 1]), "0"):
        with pytest.raises(ValueError, match="one integer in"):
            env.step(bad)
    env.step(np.array([1]))
    env.step(np.int64(2))
