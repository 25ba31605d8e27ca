"""Agents with torch: Double-DQN and DQN targets on a hand-made batch, the dueling head, numpy ==
torch on random observations, training env == exported controller, `dockbench train` end to end,
the --trust-model path, and (slow) short trainings that must beat a random policy."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from stable_baselines3.common.type_aliases import ReplayBufferSamples  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402
from torch import nn  # noqa: E402

from dockbench.agents.algorithms import DoubleDQN, DuelingQNetwork, LandingDQN  # noqa: E402
from dockbench.agents.export import policy_arrays  # noqa: E402
from dockbench.agents.network import NumpyNetwork  # noqa: E402
from dockbench.agents.policy import load_controller  # noqa: E402
from dockbench.agents.policyfile import read_policy  # noqa: E402
from dockbench.agents.presets import get_recipe  # noqa: E402
from dockbench.agents.train import make_env, make_model  # noqa: E402
from dockbench.cli import main  # noqa: E402
from dockbench.errors import UnsafeFileError  # noqa: E402

torch.set_num_threads(1)


def _model(agent, suite, preset="tuned", seed=0, perturb=True, stack=None):
    recipe = get_recipe(agent, preset).with_algo(**({"buffer_size": 1000} if agent != "ppo" else {}))
    if stack is not None:
        recipe = dataclasses.replace(recipe, observation_stack=stack)
    env = DummyVecEnv([lambda: make_env(suite, recipe, None)])
    model = make_model(recipe, env, seed)
    if perturb:  # away from the initialization (PPO's mean head starts at gain 0.01)
        g = torch.Generator().manual_seed(seed)
        with torch.no_grad():
            for p in model.policy.parameters():
                p.add_(0.3 * torch.randn(p.shape, generator=g))
    return recipe, model


class _Fixed(nn.Module):
    """A 'network' that returns a fixed Q table whatever the observation."""

    def __init__(self, table):
        super().__init__()
        self.table = torch.tensor(table, dtype=torch.float32)

    def forward(self, obs):
        return self.table


def _batch():
    return ReplayBufferSamples(observations=torch.zeros(2, 3), actions=torch.zeros(2, 1, dtype=torch.long),
                               next_observations=torch.zeros(2, 3), dones=torch.tensor([[0.0], [1.0]]),
                               rewards=torch.tensor([[1.0], [-1.0]]))


@pytest.mark.parametrize("cls, expected", [
    # online Q(s') = [[1, 5, 2], [3, 0, 4]] picks a' = 1, 2; target Q(s') = [[10, 20, 30], [40, 50, 60]]
    # Double DQN: y = r + gamma (1 - d) Q_target(s', argmax Q_online) = [1 + 0.9 * 20, -1 + 0]
    (DoubleDQN, [19.0, -1.0]),
    # DQN: y = r + gamma (1 - d) max Q_target(s') = [1 + 0.9 * 30, -1 + 0]
    (LandingDQN, [28.0, -1.0]),
])
def test_td_target_on_a_hand_made_batch(smoke_suite, cls, expected):
    agent = "double-dqn" if cls is DoubleDQN else "dqn"
    _, model = _model(agent, smoke_suite, perturb=False)
    assert type(model) is cls
    model.gamma = 0.9
    model.q_net = _Fixed([[1.0, 5.0, 2.0], [3.0, 0.0, 4.0]])
    model.q_net_target = _Fixed([[10.0, 20.0, 30.0], [40.0, 50.0, 60.0]])
    y = model.td_target(_batch())
    assert y.shape == (2, 1)
    assert y[:, 0].tolist() == pytest.approx(expected)


def test_dueling_head_combines_value_and_advantage(smoke_suite):
    _, model = _model("dueling-dqn", smoke_suite)
    q = model.q_net
    assert isinstance(q, DuelingQNetwork) and isinstance(model.q_net_target, DuelingQNetwork)
    obs = torch.randn(7, model.observation_space.shape[0])
    with torch.no_grad():
        f = q.trunk(obs)
        v, a = q.value(f), q.advantage(f)
        out = q(obs)
    assert torch.allclose(out, v + a - a.mean(dim=1, keepdim=True), atol=1e-6)
    assert torch.allclose(out.mean(dim=1, keepdim=True), v, atol=1e-6)
    assert [m.out_features for m in q.trunk if isinstance(m, nn.Linear)] == [32, 32]
    assert [m.out_features for m in q.value if isinstance(m, nn.Linear)] == [16, 1]


@pytest.mark.parametrize("agent", ["dqn", "double-dqn", "dueling-dqn", "ppo"])
def test_numpy_inference_equals_torch(smoke_suite, agent):
    _, model = _model(agent, smoke_suite)
    kind, arrays = policy_arrays(model, agent)
    net = NumpyNetwork(kind, arrays)
    n_in = model.observation_space.shape[0]  # 3 features x the tuned preset's stack
    obs = np.random.default_rng(1).normal(0.0, 2.0, (256, n_in)).astype(np.float32)
    with torch.no_grad():
        t_obs = torch.as_tensor(obs)
        if agent == "ppo":
            ref = model.policy.get_distribution(t_obs).distribution.mean.numpy()
        else:
            ref = model.q_net(t_obs).numpy()
    out = net(obs)
    np.testing.assert_allclose(out, ref, rtol=1e-5, atol=1e-5)
    sb3_actions, _ = model.predict(obs, deterministic=True)
    if agent == "ppo":
        np.testing.assert_allclose(np.clip(out, -1, 1), sb3_actions, atol=1e-5)
    else:
        assert (out.argmax(axis=1) == sb3_actions).mean() == 1.0


@pytest.mark.parametrize("agent, stack", [("dqn", 1), ("ppo", 1), ("dueling-dqn", 3), ("ppo", 4)])
def test_exported_controller_reproduces_the_training_env(tmp_path, smoke_suite, agent, stack):
    """Same encoder, scaling and action mapping on both sides: thrusts agree step by step."""
    from dockbench.agents.policyfile import write_policy
    from dockbench.agents.train import action_mapping, observation_scaling
    from dockbench.simulation import LandingSim

    recipe, model = _model(agent, smoke_suite, stack=stack)
    kind, arrays = policy_arrays(model, agent)
    env = make_env(smoke_suite, recipe, None)
    meta = {"agent": agent, "preset": "tuned",
            "observation": {"mode": recipe.observation, "tf_s": env.unwrapped.encoder.tf, "stack": stack,
                            **observation_scaling(smoke_suite, recipe).to_dict()},
            "action": action_mapping(smoke_suite, recipe).to_dict(), "network": {"kind": kind}}
    controller = load_controller(agent, write_policy(tmp_path / "p", arrays, meta))
    obs, _ = env.reset(options={"condition": "ss5", "index": 3, "split": "eval"})
    env_u = []
    for _ in range(150):
        action, _ = model.predict(obs, deterministic=True)
        obs, _, term, trunc, info = env.step(action)
        env_u.append(info["u_applied"])
        if term or trunc:
            break
    sim = LandingSim(env.unwrapped.scenario)
    controller.reset(env.unwrapped.scenario.episode_spec())
    o, ctl_u = sim.reset(), []
    for _ in range(len(env_u)):
        step = sim.step(controller.act(o))
        ctl_u.append(step.u_applied)
        o = step.obs
    np.testing.assert_allclose(ctl_u, env_u, atol=1e-4)


def test_train_end_to_end_and_trust_model(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["train", "dqn", "--preset", "paper", "--suite", "smoke", "--timesteps", "400",
            "--seed", "3", "--out", str(out), "--eval-episodes", "1", "--no-progress"]
    assert main(argv) == 0
    names = {p.name for p in out.iterdir()}
    assert {"policy.npz", "policy.json", "model.zip", "episodes.csv", "progress.csv",
            "evaluation.json", "checkpoints"} <= names
    meta = json.loads((out / "policy.json").read_text())
    assert meta["command"] == f"dockbench train dqn --preset paper --suite smoke --timesteps 400 --seed 3 --out {out} --eval-episodes 1"
    assert meta["agent"] == "dqn" and meta["seed"] == 3 and meta["timesteps"] == 400
    assert meta["observation"]["mode"] == "paper" and meta["action"]["kind"] == "discrete"
    assert meta["evaluation"]["summary"]["all"]["episodes"] == 2
    assert meta["recipe"]["algo"]["learning_rate"] == 1e-5
    header = (out / "episodes.csv").read_text().splitlines()[0]
    assert header.startswith("episode,timesteps,return,length,reason")
    with pytest.raises(UnsafeFileError, match="--trust-model"):
        read_policy(out / "model.zip")
    trusted = read_policy(out / "model.zip", trust_model=True)
    safe = read_policy(out / "policy.npz")
    x = np.random.default_rng(0).normal(size=(50, 2))
    np.testing.assert_allclose(trusted.network(x), safe.network(x), atol=1e-6)
    assert main([*argv[:-5], "--out", str(out)]) == 2  # now non-empty
    assert "pass --force" in capsys.readouterr().err


# --- learning happened (slow) ---------------------------------------------------------------


def _env_return(env, act, condition, index):
    obs, _ = env.reset(options={"condition": condition, "index": index, "split": "eval"})
    total, done = 0.0, False
    while not done:
        obs, r, term, trunc, _ = env.step(act(obs))
        total += r
        done = term or trunc
    return total


def _learning_gain(agent, suite, timesteps, seed=0):
    from dockbench.agents.train import training_suite

    recipe, model = _model(agent, suite, seed=seed, perturb=False)
    model.learn(total_timesteps=timesteps)
    env = make_env(training_suite(suite, recipe), recipe, None)
    env.action_space.seed(seed)
    scen = [(c.name, i) for c in suite.conditions for i in range(8)]
    trained = np.mean([_env_return(env, lambda o: model.predict(o, deterministic=True)[0], c, i) for c, i in scen])
    random = np.mean([_env_return(env, lambda o: env.action_space.sample(), c, i) for c, i in scen])
    return trained, random


@pytest.mark.slow
@pytest.mark.parametrize("agent, timesteps", [("ppo", 8192), ("dqn", 5000), ("double-dqn", 5000),
                                              ("dueling-dqn", 5000)])
def test_short_training_beats_a_random_policy(smoke_suite, agent, timesteps):
    trained, random = _learning_gain(agent, smoke_suite, timesteps)
    assert math.isfinite(trained) and trained > random + 1.0, (trained, random)
