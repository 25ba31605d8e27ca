"""Row-independent arithmetic over a batch of episodes (shared by batched controllers).

Owns: :func:`tree_sum` (a sum over the last axis in a fixed pairwise order) and
:func:`ordered_linear_t` (a dense layer for every row, summed in a fixed order). ``dockbench.batch.run_batch``
promises rows that never depend on how episodes were grouped; that holds only if a row's
arithmetic is the same in a batch of 1 or 500. Elementwise IEEE operations are; a BLAS
product or a numpy reduction with the batch as a dimension may not be (blocking, FMA and
summation order can depend on the shapes). ``baselines/batched.py`` explains the rest.
"""

from __future__ import annotations

import numpy as np

__all__ = ["tree_sum", "ordered_linear_t"]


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


def ordered_linear_t(xt: np.ndarray, wt: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A dense layer over a batch in transposed layout: ``xt`` (n_in, rows), ``wt`` (n_in,
    n_out), ``b`` (n_out,) -> (n_out, rows) = (x @ wt + b).T, each output element summed
    over the inputs in order (((w_0 x_0 + w_1 x_1) + w_2 x_2) + ...) + b by elementwise
    operations on whole rows of the batch, so it never depends on the batch's size or order.
    The transposed layout keeps every operand contiguous (~2.7 us per row for a 12-32-32-16-1
    MLP at 256 rows, against ~6 us for a broadcast product and a pairwise tree)."""
    y = wt[0][:, None] * xt[0]
    for k in range(1, wt.shape[0]):
        y += wt[k][:, None] * xt[k]
    y += b[:, None]
    return y
