"""Row-independent arithmetic over a batch of episodes (shared by batched controllers).

Owns: :func:`tree_sum` (a sum over the last axis in a fixed pairwise order) and
:func:`ordered_linear` (x W^T + b for every row with that order). ``dockbench.batch.run_batch``
promises rows that never depend on how episodes were grouped; that holds only if a row's
arithmetic is the same in a batch of 1 or 500. Elementwise IEEE operations are; a BLAS
product or a numpy reduction with the batch as a dimension may not be (blocking, FMA and
summation order can depend on the shapes). ``baselines/batched.py`` explains the rest.
"""

from __future__ import annotations

import numpy as np

__all__ = ["tree_sum", "ordered_linear"]


def tree_sum(p: np.ndarray) -> np.ndarray:
    """Sum over the last axis in a fixed pairwise order that depends on its length only.

    Each level adds the first half of the columns to the second half elementwise (an odd
    column is carried to the next level), so every output element sees the same additions in
    the same order whatever the leading (batch) dimensions are.
    """
    while p.shape[-1] > 1:
        k = p.shape[-1]
        h = k // 2
        if k % 2:
            p = np.concatenate([p[..., :h] + p[..., h:2 * h], p[..., 2 * h:]], axis=-1)
        else:
            p = p[..., :h] + p[..., h:]
    return p[..., 0]


def ordered_linear(x: np.ndarray, w: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``x @ w.T + b`` for every row of ``x`` (batch, n_in), ``w`` (n_out, n_in), summed by
    :func:`tree_sum` over the inputs: each output element sees the same products and additions
    whatever the batch is."""
    return tree_sum(x[:, None, :] * w[None, :, :]) + b
