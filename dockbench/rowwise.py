"""Row-independent arithmetic over a batch of episodes (shared by batched controllers).

Owns: :func:`tree_sum` (a sum over the last axis in a fixed pairwise order) and
:func:`linear_rows` (a dense layer for every row, as for a single input). ``dockbench.batch.run_batch``
promises rows that never depend on how episodes were grouped; that holds only if a row's
arithmetic is the same in a batch of 1 or 500. Elementwise IEEE operations are; a BLAS
product or a numpy reduction with the batch as a dimension may not be (blocking, FMA and
summation order can depend on the shapes). ``baselines/batched.py`` explains the rest.
"""

from __future__ import annotations

import numpy as np

__all__ = ["tree_sum", "linear_rows"]


def tree_sum(p: np.ndarray) -> np.ndarray:
    """Sum over the last axis in a fixed pairwise order that depends on its length only.

    Each level adds the first half of the columns to the second half elementwise (an odd
    column is carried to the next level), so every output element sees the same additions in
    the same order whatever the leading (batch) dimensions are.

    Args:
        p: Array of shape (..., k), k >= 1.

    Returns:
        The sums, shape (...,).
    """
    while p.shape[-1] > 1:
        k = p.shape[-1]
        h = k // 2
        if k % 2:
            p = np.concatenate([p[..., :h] + p[..., h:2 * h], p[..., 2 * h:]], axis=-1)
        else:
            p = p[..., :h] + p[..., h:]
    return p[..., 0]


def linear_rows(x: np.ndarray, wt: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A dense layer for every row of a batch, each row computed as a single input would be:
    ``x`` (rows, 1, n_in), ``wt`` (n_in, n_out), ``b`` (n_out,) -> (rows, 1, n_out).

    ``np.matmul`` over a stack makes one BLAS vector-matrix product per stacked item -- the
    same call ``row @ wt`` makes for a 1-D ``row`` -- so a row's output is bit-identical to
    the one-input path's whatever the batch's size or order (tests check both, in
    ``tests/test_agents_batch.py``). A plain 2-D ``x @ wt`` would be one matrix-matrix product
    whose kernel and blocking depend on the number of rows. It is also cheaper than summing
    elementwise over the batch in a fixed order (``benchmarks/bench_agents.py`` times it).

    Args:
        x: Inputs, shape (rows, 1, n_in).
        wt: Transposed weights, shape (n_in, n_out).
        b: Bias, shape (n_out,).

    Returns:
        ``x @ wt + b`` row by row, shape (rows, 1, n_out).
    """
    y = np.matmul(x, wt)
    y += b
    return y
