"""Export a stable-baselines3 model's policy network as plain arrays (torch -> numpy).

Owns: reading the deterministic decision path out of a trained model -- the online
Q-network of the DQNs (plain or dueling), PPO's actor MLP and Gaussian-mean head -- into the
array names ``dockbench.agents.network`` evaluates. Does not own: files
(``dockbench.agents.policyfile``). The value head, the critic and the target network are
not exported: inference does not need them. PPO's ``log_std`` is exported for the record
(inference uses the mean).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from torch import nn

__all__ = ["policy_arrays", "load_sb3_arrays"]


def _linears(module: nn.Module) -> list[nn.Linear]:
    layers = [m for m in module.modules() if isinstance(m, nn.Linear)]
    for m in module.modules():
        if not isinstance(m, (nn.Linear, nn.Tanh, nn.Sequential, nn.Flatten, nn.Identity)) and m is not module:
            raise ValueError(f"cannot export {type(m).__name__}: only Linear + Tanh stacks are supported")
    return layers


def _stream(prefix: str, layers: list[nn.Linear]) -> dict[str, np.ndarray]:
    out = {}
    for i, lin in enumerate(layers):
        out[f"{prefix}.{i}.weight"] = lin.weight.detach().cpu().numpy().astype(np.float32)
        out[f"{prefix}.{i}.bias"] = lin.bias.detach().cpu().numpy().astype(np.float32)
    return out


def _check_activation(policy: nn.Module) -> None:
    act = getattr(policy, "activation_fn", nn.Tanh)
    if act is not nn.Tanh:
        raise ValueError(f"numpy inference implements tanh networks; this one uses {act.__name__}")


def policy_arrays(model, agent: str) -> tuple[str, dict[str, np.ndarray]]:
    """(network kind, arrays) of ``model``'s deterministic policy for ``agent``.

    Args:
        model: A trained stable-baselines3 model (PPO, or a DQN variant).
        agent: The agent id (``"ppo"``, ``"dqn"``, ``"double-dqn"``, ``"dueling-dqn"``).

    Returns:
        (``"mlp"`` or ``"dueling"``, the arrays by name as float32).

    Raises:
        ValueError: the network is not a stack of Linear layers (with tanh activations,
            except in a dueling network), or a PPO features extractor has parameters.
    """
    from dockbench.agents.algorithms import DuelingQNetwork

    if agent == "ppo":
        pol = model.policy
        _check_activation(pol)
        if not isinstance(pol.features_extractor, nn.Module) or list(pol.features_extractor.parameters()):
            raise ValueError("only a parameter-free (flatten) features extractor can be exported")
        arrays = _stream("mlp", _linears(pol.mlp_extractor.policy_net) + [pol.action_net])
        arrays["log_std"] = pol.log_std.detach().cpu().numpy().astype(np.float32)
        return "mlp", arrays
    q = model.q_net
    if isinstance(q, DuelingQNetwork):
        arrays = {**_stream("trunk", _linears(q.trunk)), **_stream("value", _linears(q.value)),
                  **_stream("advantage", _linears(q.advantage))}
        return "dueling", arrays
    _check_activation(q)
    return "mlp", _stream("mlp", _linears(q.q_net))


def load_sb3_arrays(path: str | Path, agent: str) -> dict[str, np.ndarray]:
    """Load a (trusted: it is a pickle) SB3 .zip on CPU and return its policy arrays.

    Args:
        path: The ``.zip``; only for files the user trusts (loading runs pickled code).
        agent: The agent id (``"ppo"`` or a DQN variant).

    Returns:
        The policy's arrays by name (as :func:`policy_arrays`).

    Raises:
        ValueError: as :func:`policy_arrays`.
    """
    import torch

    torch.set_num_threads(1)
    if agent == "ppo":
        from stable_baselines3 import PPO as cls
    else:
        from dockbench.agents.algorithms import DoubleDQN, LandingDQN

        cls = DoubleDQN if agent == "double-dqn" else LandingDQN
    model = cls.load(str(path), device="cpu")
    return policy_arrays(model, agent)[1]
