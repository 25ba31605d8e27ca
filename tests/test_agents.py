"""Agents without torch: numpy networks against hand calculations, policy files and their safety,
the shipped policies as controllers, the presets against the paper's Table 1, `dockbench train`
input errors (exit 2, one line, nothing written)."""

from __future__ import annotations

import io
import json
import math
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from dockbench.agents.network import NumpyNetwork
from dockbench.agents.policy import AgentController, load_controller
from dockbench.agents.policyfile import AGENTS, read_policy, write_policy
from dockbench.agents.presets import PRESETS, get_recipe
from dockbench.agents.spaces import ActionMapping, ObservationScaling
from dockbench.cli import main
from dockbench.episode import run_episode
from dockbench.errors import ConfigError, ControllerNotFoundError, UnsafeFileError
from dockbench.scenarios import make_scenario

# --- numpy networks: hand-worked cases ------------------------------------------------------


def test_mlp_forward_matches_hand_calculation():
    # 2 -> 2 (tanh) -> 1: W1 = [[1, 0], [0, 2]], b1 = [0, 1], W2 = [[3, -1]], b2 = [0.5]
    arrays = {"mlp.0.weight": np.array([[1.0, 0.0], [0.0, 2.0]]), "mlp.0.bias": np.array([0.0, 1.0]),
              "mlp.1.weight": np.array([[3.0, -1.0]]), "mlp.1.bias": np.array([0.5])}
    net = NumpyNetwork("mlp", arrays)
    x = np.array([0.5, -0.25])
    expected = 3 * math.tanh(0.5) - math.tanh(2 * -0.25 + 1) + 0.5
    assert net(x)[0] == pytest.approx(expected, abs=1e-12)
    assert net(np.stack([x, x]))[:, 0] == pytest.approx([expected, expected], abs=1e-12)


def test_dueling_aggregation_is_v_plus_a_minus_mean_a():
    # identity-like trunk; V = 2 f0; A = [f0, f1, -f0]; Eq. 35: Q = V + A - mean(A)
    t = np.arctanh(np.array([0.3, -0.6]))  # trunk output tanh(x) = [0.3, -0.6] for x = t
    arrays = {"trunk.0.weight": np.eye(2), "trunk.0.bias": np.zeros(2),
              "value.0.weight": np.eye(2), "value.0.bias": np.zeros(2),
              "value.1.weight": np.array([[2.0, 0.0]]), "value.1.bias": np.zeros(1),
              "advantage.0.weight": np.eye(2), "advantage.0.bias": np.zeros(2),
              "advantage.1.weight": np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]]),
              "advantage.1.bias": np.zeros(3)}
    q = NumpyNetwork("dueling", arrays)(t)
    f = np.tanh(np.array([0.3, -0.6]))  # value/advantage hidden layers apply tanh once more
    v, a = 2 * f[0], np.array([f[0], f[1], -f[0]])
    assert q == pytest.approx(v + a - a.mean(), abs=1e-12)
    assert q.mean() == pytest.approx(v, abs=1e-12)  # the mean of Q is V: the identifiability


def test_greedy_is_the_argmax_of_q():
    rng = np.random.default_rng(0)
    sizes = {"trunk": [6, 8, 8], "value": [8, 4, 1], "advantage": [8, 4, 3]}
    arrays = {}
    for stream, sz in sizes.items():
        for i, (a, b) in enumerate(zip(sz[:-1], sz[1:])):
            arrays[f"{stream}.{i}.weight"] = rng.normal(0, 1, (b, a))
            arrays[f"{stream}.{i}.bias"] = rng.normal(0, 1, b)
    net = NumpyNetwork("dueling", arrays)
    x = rng.normal(0, 1, (500, 6))
    assert [net.greedy(row) for row in x] == list(net(x).argmax(axis=1))


def test_network_shape_errors_name_the_layer():
    arrays = {"mlp.0.weight": np.zeros((4, 2)), "mlp.0.bias": np.zeros(4),
              "mlp.1.weight": np.zeros((1, 3)), "mlp.1.bias": np.zeros(1)}
    with pytest.raises(ConfigError, match="layer 1 expects 3 inputs but layer 0 gives 4"):
        NumpyNetwork("mlp", arrays)


def test_affine_action_mapping_clips_like_sb3_predict():
    m = ActionMapping("affine", 9.81, 2.0)
    assert m.thrust(0.0) == 9.81 and m.thrust(0.5) == pytest.approx(10.81)
    assert m.thrust(7.0) == pytest.approx(11.81) and m.thrust(-7.0) == pytest.approx(7.81)


# --- policy files ---------------------------------------------------------------------------


def _random_policy(tmp_path, agent="dqn", mode="extended", seed=0, name="policy"):
    rng = np.random.default_rng(seed)
    n_in = 3 if mode == "extended" else 2
    n_out = 1 if agent == "ppo" else 3
    sizes = [n_in, 32, 32, 16, n_out]
    arrays = {}
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        arrays[f"mlp.{i}.weight"] = rng.normal(0, 0.5, (b, a))
        arrays[f"mlp.{i}.bias"] = rng.normal(0, 0.1, b)
    action = ActionMapping("affine", 9.81, 4.0) if agent == "ppo" else ActionMapping("discrete")
    meta = {"agent": agent, "preset": "test", "observation": {"mode": mode, "tf_s": 0.2,
                                                            **ObservationScaling((3.5,) + (1.0,) * (n_in - 1)).to_dict()},
            "action": action.to_dict(), "network": {"kind": "mlp"}}
    return write_policy(tmp_path / name, arrays, meta)


def _actions(controller, scenario, n=60):
    from dockbench.simulation import LandingSim

    sim = LandingSim(scenario)
    controller.reset(scenario.episode_spec())
    obs, out = sim.reset(), []
    for _ in range(n):
        u = controller.act(obs)
        out.append(u)
        step = sim.step(u)
        if step.done:
            break
        obs = step.obs
    return out


@pytest.mark.parametrize("agent", ["dqn", "ppo"])
def test_save_load_gives_identical_actions(tmp_path, smoke_suite, agent):
    path = _random_policy(tmp_path, agent)
    scenario = make_scenario(smoke_suite, "ss5", 0)
    a = _actions(load_controller(agent, path), scenario)
    b = _actions(load_controller(agent, path.with_suffix(".npz")), scenario)
    assert a == b and len(a) > 10
    written = np.load(path.with_suffix(".npz"), allow_pickle=False)
    assert all(written[k].dtype == np.float32 for k in written.files)


def test_pickled_sb3_zip_refused_without_trust_model(tmp_path):
    z = tmp_path / "model.zip"
    with zipfile.ZipFile(z, "w") as zf:
        zf.writestr("data", "{}")
        zf.writestr("policy.pth", b"\x80\x04not-even-read")
    with pytest.raises(UnsafeFileError, match="pass --trust-model"):
        read_policy(z)
    with pytest.raises(UnsafeFileError, match="--trust-model"):
        load_controller("ppo", z)


def _replace_weights(path, blob: bytes) -> None:
    """Put ``blob`` in the policy's .npz and its SHA-256 in the JSON, so the hash check passes
    and what follows it is tested."""
    import hashlib

    path.with_suffix(".npz").write_bytes(blob)
    meta = json.loads(path.read_text())
    meta["weights"]["sha256"] = hashlib.sha256(blob).hexdigest()
    path.write_text(json.dumps(meta))


def test_sb3_zip_renamed_to_npz_is_refused(tmp_path):
    path = _random_policy(tmp_path, "ppo")
    fake = io.BytesIO()
    with zipfile.ZipFile(fake, "w") as zf:
        zf.writestr("data", "{}")
        zf.writestr("policy.pth", b"pickle")
    _replace_weights(path, fake.getvalue())
    with pytest.raises(UnsafeFileError, match="stable-baselines3 model .* renamed"):
        read_policy(path)


def test_object_arrays_are_never_unpickled(tmp_path):
    path = _random_policy(tmp_path, "dqn")
    buf = io.BytesIO()
    np.savez(buf, **{"mlp.0.weight": np.array([{"evil": 1}], dtype=object)})
    _replace_weights(path, buf.getvalue())
    with pytest.raises(UnsafeFileError, match="pickled"):
        read_policy(path)


def test_tampered_weights_detected(tmp_path):
    path = _random_policy(tmp_path, "dqn")
    other = _random_policy(tmp_path, "dqn", seed=1, name="other")
    path.with_suffix(".npz").write_bytes(other.with_suffix(".npz").read_bytes())
    with pytest.raises(ConfigError, match="SHA-256 differs"):
        read_policy(path)


def test_policy_for_another_agent_is_named(tmp_path):
    path = _random_policy(tmp_path, "ppo")
    with pytest.raises(ConfigError, match=r"is a 'ppo' policy, not 'dqn': evaluate it as ppo="):
        load_controller("dqn", path)


def test_missing_half_of_the_pair(tmp_path):
    path = _random_policy(tmp_path, "dqn")
    path.with_suffix(".npz").unlink()
    with pytest.raises(ControllerNotFoundError, match=r"policy\.npz not found"):
        read_policy(path)


def test_mode_and_network_mismatch_is_diagnosed(tmp_path):
    path = _random_policy(tmp_path, "dqn", mode="extended")
    meta = json.loads(path.read_text())
    meta["observation"]["mode"] = "paper"
    path.write_text(json.dumps(meta))
    with pytest.raises(ConfigError, match=r"observation mode 'paper' has 2 features \(x 1 stacked\) but the network takes 3"):
        read_policy(path)


def test_wrong_suffix(tmp_path):
    with pytest.raises(ConfigError, match=r"must be a \.npz or \.json"):
        read_policy(tmp_path / "policy.pt")


# --- the shipped policies -------------------------------------------------------------------

SHIPPED = [(a, v) for a in AGENTS for v in ("", "paper")]


@pytest.mark.parametrize("agent, variant", SHIPPED)
def test_shipped_policy_loads_and_acts_within_limits(agent, variant, smoke_suite):
    from dockbench.suites import load_suite

    suite = load_suite("paper") if variant else smoke_suite
    controller = load_controller(agent, variant=variant)
    assert controller.name == (f"{agent}-{variant}" if variant else agent)
    meta = controller.policy.metadata
    assert meta["preset"] == "tuned" and meta["command"].startswith(f"dockbench train {agent} --preset tuned ")
    assert meta["suite"]["name"] == (variant or "offshore")
    assert meta["training"]["curves"]["return_mean"] and meta["evaluation"]["summary"]["all"]["episodes"] > 0
    d = suite.dynamics
    for cond in [c.name for c in suite.conditions]:
        us = _actions(controller, make_scenario(suite, cond, 1), n=400)
        assert all(math.isfinite(u) for u in us)
        assert min(us) >= d.u_min_mps2 - 1e-9 and max(us) <= d.u_max_mps2 + 1e-9


@pytest.mark.parametrize("agent", AGENTS)
def test_registry_builds_the_shipped_agent(agent):
    from dockbench.registry import build_controller, resolve_controller

    controller = build_controller(resolve_controller(agent))
    assert isinstance(controller, AgentController) and controller.name == agent
    cfg = controller.config()
    json.dumps(cfg, allow_nan=False)
    assert cfg["agent"] == agent and cfg["command"] and len(cfg["weights_sha256"]) == 64


@pytest.mark.parametrize("agent, variant", SHIPPED)
def test_shipped_policy_is_small_and_deterministic(agent, variant, smoke_suite):
    from dockbench.agents.policy import shipped_policy_path

    path = shipped_policy_path(agent, variant)
    assert path.with_suffix(".npz").stat().st_size < 20_000
    c = load_controller(agent, variant=variant)
    sc = make_scenario(smoke_suite, "ss5", 2)
    assert run_episode(sc, c).comparable() == run_episode(sc, c).comparable()


def test_policy_path_through_the_registry(tmp_path):
    from dockbench.registry import build_controller, resolve_controller

    path = _random_policy(tmp_path, "ppo")
    spec = resolve_controller(f"ppo={path.with_suffix('.npz')}")
    c = build_controller(spec)
    assert c.policy.path == path


def test_evaluation_imports_no_torch():
    code = ("import sys; from dockbench.agents.policy import ppo; import dockbench.agents.cli; "
            "from dockbench.registry import build_controller, resolve_controller; "
            "build_controller(resolve_controller('dqn')); "
            "print(any(m in sys.modules for m in ('torch', 'stable_baselines3')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# --- presets --------------------------------------------------------------------------------


@pytest.mark.parametrize("agent", ["dqn", "double-dqn", "dueling-dqn"])
def test_paper_preset_is_table_1_for_the_dqns(agent):
    r = get_recipe(agent, "paper")
    a = r.algo
    assert (a.learning_rate, a.batch_size, a.gamma, a.buffer_size) == (1e-5, 64, 0.995, 10_000)
    assert (a.target_update_interval, a.tau, a.max_grad_norm, a.learning_starts) == (10, 0.8, 1.0, 200)
    assert (a.exploration_initial_eps, a.exploration_final_eps, a.exploration_episodes) == (1.0, 0.05, 80)
    assert r.max_episodes == 500 and a.net_arch == (32, 32, 16) and r.observation == "paper"


def test_paper_preset_is_table_1_for_ppo():
    r = get_recipe("ppo", "paper")
    a = r.algo
    assert (a.learning_rate, a.batch_size, a.gamma, a.clip_range) == (3e-4, 5, 0.99, 0.2)
    assert (a.n_steps, a.n_epochs, a.gae_lambda, a.n_envs) == (20, 4, 0.95, 1)
    assert r.max_episodes == 500 and a.net_arch == (32, 32, 16) and r.observation == "paper"


def test_every_recipe_serializes():
    for recipe in PRESETS.values():
        json.dumps(recipe.to_dict())


# --- `dockbench train` input errors ---------------------------------------------------------


@pytest.mark.parametrize("argv, message", [
    (["train", "ddqn"], "unknown agent 'ddqn'; valid: dqn, double-dqn, dueling-dqn, ppo"),
    (["train", "ppo0"], "(did you mean 'ppo'?)"),
    (["train", "ppo", "--preset", "papr"], "--preset must be one of paper, tuned, got 'papr' (did you mean 'paper'?)"),
    (["train", "ppo", "--timesteps", "0"], "--timesteps must be a positive number of environment steps, got 0"),
    (["train", "ppo", "--condition", "ss9"], "unknown condition 'ss9'"),
    (["train", "ppo", "--suite", "ofshore"], "unknown suite 'ofshore'"),
    (["train", "ppo", "--eval-episodes", "-1"], "--eval-episodes must be >= 0, got -1"),
    (["train", "ppo", "--threads", "100000"], "--threads must be in [1, "),
])
def test_train_bad_input_exits_2_with_one_line(tmp_path, capsys, argv, message):
    out = tmp_path / "out"
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("dockbench: error: ") and message in err
    assert not out.exists()


def test_train_refuses_a_non_empty_out(tmp_path, capsys):
    (tmp_path / "keep.txt").write_text("mine")
    assert main(["train", "dqn", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "is not empty; choose a new directory or pass --force" in err and err.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt"]


def test_train_refuses_an_out_it_cannot_create(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    assert main(["train", "ppo", "--out", str(tmp_path / "afile" / "sub")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot create it in" in err and "not a directory" in err


def test_force_clears_what_an_earlier_training_left(tmp_path):
    """--force must not leave an earlier run's evaluation or checkpoints beside the new run's."""
    from dockbench.agents.cli import TRAIN_OUTPUTS, _clear_outputs

    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "step_000003000.npz").write_bytes(b"old")
    for name in ("evaluation.json", "policy.npz", "policy.json", "model.zip", "episodes.csv", "progress.csv"):
        (tmp_path / name).write_text("old")
    (tmp_path / "notes.txt").write_text("mine")
    _clear_outputs(tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]
    assert "checkpoints" in TRAIN_OUTPUTS and "evaluation.json" in TRAIN_OUTPUTS


def test_running_a_policy_on_other_dynamics_is_said(tmp_path, capsys):
    """The offshore-trained ppo on the paper suite (another control period and thrust step)
    runs -- transfer is a fair question -- with a warning and a note in the manifest."""
    out = tmp_path / "run"
    assert main(["run", "--suite", "paper", "--controllers", "ppo,lqr", "--episodes", "1", "--workers", "0",
                 "--out", str(out), "--no-report", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "dockbench: warning: ppo's policy was trained on suite 'offshore'" in err and "dt_s 0.05 vs 0.1" in err
    assert "lqr" not in err.split("warning:", 1)[1].split("\n")[0].split("(")[0]
    manifest = json.loads((out / "manifest.json").read_text())
    assert len(manifest["warnings"]) == 1
    capsys.readouterr()
    assert main(["run", "--suite", "offshore", "--controllers", "ppo", "--episodes", "1", "--workers", "0",
                 "--out", str(tmp_path / "same"), "--no-report", "--no-progress"]) == 0
    assert "warning" not in capsys.readouterr().err
