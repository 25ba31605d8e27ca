"""Numpy forward passes of the exported networks: no torch on the evaluation path.

Owns: evaluating a policy's MLP from plain weight arrays -- the DQN Q-network, the Dueling
Q-network (Wang 2016; the seed paper's Eq. 35) and PPO's Gaussian-mean actor -- and the
array naming shared with the exporter (``dockbench.agents.export``). Does not own: reading
files (``dockbench.agents.policyfile``) or what the outputs mean (``dockbench.agents.policy``).

Array names follow torch's ``nn.Linear`` layout: ``<stream>.<i>.weight`` is (out, in) and
``<stream>.<i>.bias`` is (out,). Streams: ``mlp`` (DQN, Double DQN and the PPO actor: tanh after
every layer but the last), or ``trunk`` (tanh after every layer), ``value`` and ``advantage``
(tanh after every layer but the last) for the dueling network:
Q(s, a) = V(s) + A(s, a) - mean_a' A(s, a').

Speed: a decision is a handful of tiny matrix products, so the cost is numpy call overhead;
weights are kept transposed and C-contiguous in float64 and nothing is allocated beyond the
intermediate vectors (p50 ~ 5-10 us; ``benchmarks/bench_agents.py``). ``rows`` and
``greedy_rows`` evaluate a batch of inputs (one row per episode, for ``act_batch``) with the
very BLAS call a single input makes, row by row (``dockbench.rowwise.linear_rows``): a row's
output is the one-episode path's, bit for bit, whatever the batch.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from dockbench.errors import ConfigError
from dockbench.rowwise import linear_rows

__all__ = ["DenseStack", "NumpyNetwork", "NETWORK_KINDS", "stream_names"]

NETWORK_KINDS = {"mlp": ("mlp",), "dueling": ("trunk", "value", "advantage")}


def stream_names(arrays: Mapping[str, np.ndarray], stream: str) -> list[tuple[str, str]]:
    """(weight key, bias key) of ``stream``'s layers in order, from the array names.

    Args:
        arrays: The network's arrays by name (``STREAM.I.weight``, ``STREAM.I.bias``).
        stream: The stream's name (e.g. ``"mlp"``).

    Returns:
        The key pairs for layers 0, 1, ... up to the first missing weight.
    """
    i, out = 0, []
    while f"{stream}.{i}.weight" in arrays:
        out.append((f"{stream}.{i}.weight", f"{stream}.{i}.bias"))
        i += 1
    return out


class DenseStack:
    """Linear layers with tanh between them (and after the last one if ``final_tanh``).

    Args:
        layers: (weight (n_out, n_in), bias (n_out,)) per layer, in order.
        final_tanh: Apply tanh after the last layer too.

    Raises:
        ConfigError: no layers, a bias that does not match its weight, or a layer whose
            inputs do not match the previous layer's outputs.
    """

    def __init__(self, layers: list[tuple[np.ndarray, np.ndarray]], final_tanh: bool = False):
        if not layers:
            raise ConfigError("a network stream needs at least one layer")
        self.wt = [np.ascontiguousarray(np.asarray(w, dtype=np.float64).T) for w, _ in layers]
        self.b = [np.asarray(b, dtype=np.float64).copy() for _, b in layers]
        for k, (wt, b) in enumerate(zip(self.wt, self.b)):
            if b.shape != (wt.shape[1],):
                raise ConfigError(f"layer {k}: bias shape {b.shape} does not match weight "
                                  f"shape {wt.T.shape} (expected ({wt.shape[1]},))")
            if k and self.wt[k - 1].shape[1] != wt.shape[0]:
                raise ConfigError(f"layer {k} expects {wt.shape[0]} inputs but layer {k - 1} "
                                  f"gives {self.wt[k - 1].shape[1]}")
        self.final_tanh = final_tanh
        self.n_in, self.n_out = self.wt[0].shape[0], self.wt[-1].shape[1]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        last = len(self.wt) - 1
        for k, (wt, b) in enumerate(zip(self.wt, self.b)):
            x = x @ wt
            x += b
            if k < last or self.final_tanh:
                np.tanh(x, out=x)
        return x

    def rows(self, x: np.ndarray) -> np.ndarray:
        """:meth:`__call__` for a batch (rows, 1, n_in) -> (rows, 1, n_out), row by row: each
        layer is one :func:`dockbench.rowwise.linear_rows` (the BLAS call a single input makes),
        so a row's output is bit-identical to :meth:`__call__` on that row, in any batch.

        Args:
            x: Inputs, float64, shape (rows, 1, n_in).

        Returns:
            Outputs, shape (rows, 1, n_out).
        """
        last = len(self.wt) - 1
        for k, (wt, b) in enumerate(zip(self.wt, self.b)):
            x = linear_rows(x, wt, b)
            if k < last or self.final_tanh:
                np.tanh(x, out=x)
        return x

    @property
    def sizes(self) -> list[int]:
        """Layer widths, inputs first: [n_in, n_1, ..., n_out]."""
        return [self.n_in] + [wt.shape[1] for wt in self.wt]


def _fuse(value: DenseStack, adv: DenseStack) -> DenseStack:
    """Value and advantage streams as one stack of block-diagonal layers -> [V, A_1..A_n].

    Same arithmetic (the off-diagonal blocks are exact zeros), half the numpy calls: the
    dueling network then costs what the plain MLP costs per decision.
    """
    if len(value.wt) != len(adv.wt):
        return _Pair(value, adv)
    layers = []
    for k, (wv, wa) in enumerate(zip(value.wt, adv.wt)):
        if k == 0:
            w = np.concatenate([wv, wa], axis=1)
        else:
            w = np.zeros((wv.shape[0] + wa.shape[0], wv.shape[1] + wa.shape[1]))
            w[:wv.shape[0], :wv.shape[1]] = wv
            w[wv.shape[0]:, wv.shape[1]:] = wa
        layers.append((w.T, np.concatenate([value.b[k], adv.b[k]])))
    return DenseStack(layers)


class _Pair:
    """Streams of different depths, evaluated one after the other."""

    def __init__(self, value: DenseStack, adv: DenseStack):
        self.value, self.adv = value, adv

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return np.concatenate([self.value(x), self.adv(x)], axis=-1)

    def rows(self, x: np.ndarray) -> np.ndarray:
        return np.concatenate([self.value.rows(x), self.adv.rows(x)], axis=-1)


class NumpyNetwork:
    """A policy network from its arrays; ``__call__`` maps (n_in,) or (batch, n_in) -> outputs.

    Args:
        kind: "mlp" or "dueling".
        arrays: name -> array, as written by the exporter.

    Raises:
        ConfigError: an unknown kind, a stream without arrays, or layers whose shapes do not
            fit together.
    """

    def __init__(self, kind: str, arrays: Mapping[str, np.ndarray]):
        if kind not in NETWORK_KINDS:
            raise ConfigError(f"network kind must be one of {', '.join(NETWORK_KINDS)}, got {kind!r}")
        self.kind = kind
        streams = {}
        for s in NETWORK_KINDS[kind]:
            keys = stream_names(arrays, s)
            if not keys:
                raise ConfigError(f"{kind} network: no arrays named '{s}.0.weight' ...; "
                                  f"found {', '.join(sorted(arrays)) or 'none'}")
            streams[s] = DenseStack([(arrays[w], arrays[b]) for w, b in keys], final_tanh=(s == "trunk"))
        self.streams = streams
        if kind == "mlp":
            self._mlp = streams["mlp"]
            self.n_in, self.n_out = self._mlp.n_in, self._mlp.n_out
        else:
            t, v, a = streams["trunk"], streams["value"], streams["advantage"]
            if v.n_in != t.n_out or a.n_in != t.n_out or v.n_out != 1:
                raise ConfigError(f"dueling network: trunk gives {t.n_out} features, value stream "
                                  f"takes {v.n_in} -> {v.n_out} (must be 1), advantage stream takes {a.n_in}")
            self.n_in, self.n_out = t.n_in, a.n_out
            self._heads = _fuse(v, a)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self.kind == "mlp":
            return self._mlp(x)
        # Eq. 35: Q = V + (A - mean A); the mean keeps V and A identifiable
        out = self._heads(self.streams["trunk"](x))
        v, adv = out[..., :1], out[..., 1:]
        return v + adv - adv.sum(axis=-1, keepdims=True) / adv.shape[-1]

    def greedy(self, x: np.ndarray) -> int:
        """argmax_a Q(x, a) for one input. Dueling: argmax of A alone -- V - mean A is the same
        for every action, so the value stream and the mean can be skipped.

        Args:
            x: One input, shape (n_in,).

        Returns:
            The index of the best action.
        """
        if self.kind == "mlp":
            return int(self._mlp(x).argmax())
        return int(self._heads(self.streams["trunk"](x))[1:].argmax())

    def rows(self, x: np.ndarray) -> np.ndarray:
        """:meth:`__call__` for a batch (rows, n_in), each row bit-identical to ``self(row)``
        whatever the batch (see :meth:`DenseStack.rows`).

        Args:
            x: Inputs, shape (rows, n_in).

        Returns:
            Outputs, shape (rows, n_out).
        """
        out = self._rows(x)
        if self.kind == "mlp":
            return out[:, 0]
        v, adv = out[..., :1], out[..., 1:]
        return (v + adv - adv.sum(axis=-1, keepdims=True) / adv.shape[-1])[:, 0]

    def greedy_rows(self, x: np.ndarray) -> np.ndarray:
        """:meth:`greedy` for every row of a batch (ties go to the first action, as argmax).
        Dueling: argmax of A alone, as :meth:`greedy`.

        Args:
            x: Inputs, shape (rows, n_in).

        Returns:
            The best action per row, shape (rows,).
        """
        out = self._rows(x)[:, 0]
        return (out if self.kind == "mlp" else out[:, 1:]).argmax(axis=-1)

    def _rows(self, x: np.ndarray) -> np.ndarray:
        """MLP outputs, or the dueling heads [V, A_1..A_n], as (rows, 1, outputs)."""
        x = np.asarray(x, dtype=np.float64)[:, None, :]
        if self.kind == "mlp":
            return self._mlp.rows(x)
        return self._heads.rows(self.streams["trunk"].rows(x))

    def describe(self) -> dict:
        """The architecture as plain data (for the policy metadata).

        Returns:
            ``kind``, ``activation`` and the layer widths of each stream (``<stream>_sizes``).
        """
        return {"kind": self.kind, "activation": "tanh",
                **{f"{name}_sizes": st.sizes for name, st in self.streams.items()}}

    @property
    def parameter_count(self) -> int:
        """Number of weights and biases."""
        return int(sum(wt.size + b.size for st in self.streams.values() for wt, b in zip(st.wt, st.b)))
