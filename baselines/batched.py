"""Row-independent numpy arithmetic for the baselines' batched paths (``act_batch``).

Owns: what ``pid``, ``lqr`` and ``kf-lqr`` share when they step many episodes at once --
:class:`OrderedMatrix` (a matrix-vector product over a batch with a fixed summation order),
:func:`dense_apply` and :func:`tree_sum`, :class:`BatchDescent` (the descent reference of
``models.Descent`` for many episodes), :class:`BatchCommands` (the latency bridge's command
history), :class:`Groups` (episodes grouped by the model they estimate on) and
:class:`BatchSteadyStateObserver` (``observers.SteadyStateObserver`` for a batch). Does not
own the control laws (``pid``, ``lqr``, ``kf_controllers``) or the Kalman filter
(``kalman.BatchKalmanFilter``).

Why this arithmetic. ``dockbench.batch.run_batch`` takes every row of a batched controller
from ``act_batch`` and promises rows that never depend on how episodes were grouped. That
holds only if a row's output is bit-for-bit the same in a batch of 1, 7 or 500, whatever the
other rows are. Elementwise IEEE operations (+ - * /, sqrt, min/max, where) on arrays over
rows give each element the same correctly rounded result in any batch; a BLAS product or a
numpy reduction *with the batch as a dimension* may not (blocking, FMA and the summation
order can depend on the shapes). So every sum over a small state dimension here is written
out: either term by term in a fixed order (:func:`dense_apply`) or as a fixed pairwise tree
over the state axis (:func:`tree_sum`), whose order depends on the state dimension only.
Transcendental functions are evaluated on scalars (``math.exp`` of the shared time) or once
per episode at the start (``DescentReference`` itself), never as array functions whose SIMD
kernels could differ between a vector lane and the scalar tail.

The one-episode ``act()`` uses BLAS ``@`` and Python floats; the batched path's different
(but fixed) summation order changes results only at the 1e-16 level per operation, so the
two agree to ~1e-12 over whole episodes (``tests/test_baselines_batch.py``).
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence

import numpy as np

from dockbench.batch import shared
from dockbench.controller import EpisodeSpec
from dockbench.reference import ReferenceConfig, soft_start
from dockbench.rowwise import tree_sum

__all__ = ["OrderedMatrix", "dense_apply", "tree_sum", "BatchDescent", "BatchCommands", "Groups",
           "BatchSteadyStateObserver", "shared"]


# -- ordered arithmetic ---------------------------------------------------------------------
class OrderedMatrix:
    """y = A x for every row x of a batch (A fixed), in a fixed summation order.

    Only the structural non-zeros of A are used: row i of A keeps its non-zero columns
    c_i1 < c_i2 < ..., padded with zero coefficients to a common width J (a power of two, so
    the tree has no odd levels), and y_i = tree_sum(A_i,c_i1 x_c_i1, ..., A_i,c_iJ x_c_iJ).
    One gather, one multiply and log2(J) additions per product: the joint UAV + deck
    transition (28 x 28, block diagonal) has J = 4. Leaving out exact zeros (and adding the
    padding's 0 x_j) changes nothing but the sign of an exact zero.

    Args:
        a: The matrix A, shape (n_out, n_in).

    Raises:
        ValueError: ``a`` is not 2-D.
    """

    def __init__(self, a: np.ndarray):
        a = np.asarray(a, dtype=float)
        if a.ndim != 2:
            raise ValueError(f"OrderedMatrix needs a 2-D matrix, got shape {a.shape}")
        self.shape = a.shape
        nz = [np.flatnonzero(row) for row in a]
        width = 1 << (max(1, max(c.size for c in nz)) - 1).bit_length()
        cols = np.zeros((a.shape[0], width), dtype=np.intp)
        coef = np.zeros((a.shape[0], width))
        for i, c in enumerate(nz):
            cols[i, :c.size] = c
            cols[i, c.size:] = c[0] if c.size else 0
            coef[i, :c.size] = a[i, c]
        self.cols, self.coef = cols, coef

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """(R, n_out) from x of shape (R, n_in)."""
        return tree_sum(x[:, self.cols] * self.coef)

    def affine(self, x: np.ndarray, b: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Rows x (R, n) carried through the commands u (R, S), x <- A x + b0 u + b1 per step
        (b = [b0, b1], (n, 2)): ``self(x) + b[:, 0] * u[:, s, None] + b[:, 1]`` S times, bit
        for bit, as one compiled loop (``dockbench.kernels.ordered_affine``).

        Args:
            x: Rows, shape (R, n).
            b: [b0, b1], shape (n, 2).
            u: Commands, shape (R, S).

        Returns:
            The rows after S steps, shape (R, n) (a new array).
        """
        from dockbench.kernels import ordered_affine

        x = _kernel_array(x)
        return ordered_affine(x, self.cols, self.coef, _kernel_array(b), _kernel_array(u), np.empty_like(x))

    def correct(self, x: np.ndarray, y: np.ndarray, k: np.ndarray) -> np.ndarray:
        """x + K (y - A x) for rows x (R, n) and measurements y (R, n_out), K (n, n_out):
        ``x + dense_apply(k, y - self(x))`` bit for bit, compiled
        (``dockbench.kernels.ordered_correct``).

        Args:
            x: Rows, shape (R, n).
            y: Measurements, shape (R, n_out).
            k: Gain K, shape (n, n_out).

        Returns:
            The corrected rows, shape (R, n) (a new array).
        """
        from dockbench.kernels import ordered_correct

        x = _kernel_array(x)
        return ordered_correct(x, _kernel_array(y), self.cols, self.coef, _kernel_array(k), np.empty_like(x))


def _kernel_array(a) -> np.ndarray:
    """``a`` as the compiled kernels are warmed for (``dockbench.kernels.warm``): float64,
    C-contiguous, writable (numba types a read-only array apart and would compile again)."""
    a = np.ascontiguousarray(a, dtype=float)
    return a if a.flags.writeable else a.copy()


def dense_apply(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """y = A x for every row of x (R, n_in) with a dense small A (n_out, n_in): the terms
    A_ij x_j added left to right, j = 0, 1, ... (for the Kalman gain, n_in = 3).

    Args:
        a: The matrix A, shape (n_out, n_in).
        x: Rows, shape (R, n_in).

    Returns:
        y, shape (R, n_out).
    """
    y = a[:, 0] * x[:, 0:1]
    for j in range(1, a.shape[1]):
        y = y + a[:, j] * x[:, j:j + 1]
    return y


# -- grouping ---------------------------------------------------------------------------------
class Groups:
    """Episodes of a batch grouped by a key (e.g. the estimator's model).

    ``members[g]`` are the episodes (positions in the ``reset_batch`` list) of group g and
    ``local[e]`` is episode e's position inside its group, so per-group state can be kept in
    arrays over the group's episodes and indexed with ``obs.index``.

    Args:
        keys: One hashable key per episode; groups are numbered in order of first appearance.
    """

    def __init__(self, keys: Sequence[Hashable]):
        order: dict[Hashable, int] = {}
        self.of = np.array([order.setdefault(k, len(order)) for k in keys], dtype=np.intp)
        self.keys = list(order)
        self.members = [np.flatnonzero(self.of == g) for g in range(len(order))]
        self.local = np.zeros(len(keys), dtype=np.intp)
        for m in self.members:
            self.local[m] = np.arange(m.size)

    def __len__(self) -> int:
        return len(self.keys)

    def rows(self, index: np.ndarray) -> list[tuple[int, slice | np.ndarray, np.ndarray]]:
        """[(g, rows of the observation in group g, their local positions)] for each group
        present; ``rows`` is a slice when one group holds every row.

        Args:
            index: Episodes of the observation's rows, shape (rows,).

        Returns:
            One (group, rows, local positions) tuple per group present.
        """
        if len(self.keys) == 1:
            return [(0, slice(None), self.local[index])]
        of = self.of[index]
        out = []
        for g in range(len(self.keys)):
            r = np.flatnonzero(of == g)
            if r.size:
                out.append((g, r, self.local[index[r]]))
        return out


# -- the descent reference ------------------------------------------------------------------
class BatchDescent:
    """``models.Descent`` for many episodes: ``at(t)`` and ``field(t, h)`` over rows.

    Each episode's reference is built once, at its first measured height, by
    ``dockbench.reference.DescentReference`` itself (the logarithm and square roots of its
    constants are computed there, per episode); the per-step formulas below are that class's
    and ``Descent.field``'s, term for term, with the shared time as a Python float, so rows
    equal the one-episode values exactly.
    """

    def __init__(self, config: ReferenceConfig, n: int):
        self.cfg = config
        self.n = n
        self.started = False

    def start(self, h0: np.ndarray) -> None:
        """Anchor every episode at its first measured height (an array over all episodes).

        Args:
            h0: Start heights, m, shape (n,) (negative heights count as 0).
        """
        from dockbench.reference import DescentReference

        refs = [DescentReference(max(float(h), 0.0), self.cfg) for h in h0]
        self.h0 = np.array([r.h0 for r in refs])
        if self.cfg.shape == "exponential":
            self._s_star = np.array([r._s_star for r in refs])
        else:
            self._t1, self._v1, self._h1, self._tc, self._t2 = (
                np.array([getattr(r, a) for r in refs]) for a in ("_t1", "_v1", "_h1", "_tc", "_t2"))
        self.started = True

    def at(self, t_s: float, e: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(h_ref, h_ref', h_ref'') at t for episodes ``e`` (``DescentReference.at``).

        Args:
            t_s: Time since the start of the episodes, s.
            e: Episodes, shape (rows,).

        Returns:
            Height (m), velocity (m/s) and acceleration (m/s^2), each shape (rows,).
        """
        t = max(t_s, 0.0)
        cfg = self.cfg
        vf = cfg.final_speed_mps
        if cfg.shape == "exponential":
            # per row, compiled (one pass instead of a dozen array temporaries), the operations of
            # c = (h0 + vf/lam) e^(-lam S); h = where(S <= S*, c - vf/lam, -vf (S - S*));
            # h' = where(., -s lam c, -s vf); h'' = where(., -ds lam c + (s lam)^2 c, -ds vf),
            # the scalar factors computed here as those expressions compute them
            from dockbench.kernels import descent_exponential

            lam = cfg.decay_rate_1ps
            s, ds, big_s = soft_start(t, cfg.soft_start_s)
            e = np.ascontiguousarray(e, dtype=np.intp)
            out = np.empty((3, e.size))
            descent_exponential(self.h0, self._s_star, e, float(big_s), vf / lam, math.exp(-lam * big_s), -s * lam,
                                -ds * lam, (s * lam) ** 2, -vf, -s * vf, -ds * vf, out[0], out[1], out[2])
            return out[0], out[1], out[2]
        h0 = self.h0[e]
        a_ = cfg.accel_mps2
        t1, v1, h1, tc, t2 = self._t1[e], self._v1[e], self._h1[e], self._tc[e], self._t2[e]
        tb = t - t1 - tc
        hb = h1 - v1 * tc
        c1, c2, c3 = t <= t1, t <= t1 + tc, t <= t2
        h = np.select([c1, c2, c3], [h0 - 0.5 * a_ * t * t, h1 - v1 * (t - t1),
                                     hb - v1 * tb + 0.5 * a_ * tb * tb], -vf * (t - t2))
        v = np.select([c1, c2, c3], [np.full_like(h0, -a_ * t), -v1, -(v1 - a_ * tb)],
                      np.full_like(h0, -vf))
        acc = np.select([c1, c2, c3], [np.full_like(h0, -a_), np.zeros_like(h0), np.full_like(h0, a_)],
                        np.zeros_like(h0))
        return h, v, acc

    def field(self, t_s: float, h_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(v_des, dv_des/dt along the field) at (t, h) per row (``Descent.field``).

        Args:
            t_s: Time since the start of the episodes, s.
            h_m: Current heights, m, shape (rows,).

        Returns:
            (v_des in m/s, dv_des/dt in m/s^2), each shape (rows,).
        """
        cfg = self.cfg
        if cfg.shape != "exponential":
            dt = 1e-3
            v0 = self.desired_velocity(t_s, h_m)
            return v0, (self.desired_velocity(t_s + dt, h_m + dt * v0) - v0) / dt
        lam, vf = cfg.decay_rate_1ps, cfg.final_speed_mps
        s, ds, _ = soft_start(max(t_s, 0.0), cfg.soft_start_s)
        c = vf + lam * np.maximum(h_m, 0.0)
        v = -s * c
        return v, -ds * c + np.where(h_m > 0.0, s * s * lam * c, 0.0)

    def desired_velocity(self, t_s: float, h_m: np.ndarray) -> np.ndarray:
        """``ReferenceConfig.desired_velocity`` per row.

        Args:
            t_s: Time since the start of the episodes, s.
            h_m: Current heights, m, shape (rows,).

        Returns:
            v_des, m/s, shape (rows,).
        """
        cfg = self.cfg
        h = np.maximum(h_m, 0.0)
        t = max(t_s, 0.0)
        if cfg.shape == "braking":
            a = cfg.accel_mps2
            return -np.minimum(np.minimum(max(a * t, 1e-9), cfg.max_speed_mps),
                               np.sqrt(cfg.final_speed_mps**2 + 2 * a * h))
        s = 1.0 - math.exp(-t / cfg.soft_start_s) if cfg.soft_start_s > 0 else 1.0
        return -s * (cfg.final_speed_mps + cfg.decay_rate_1ps * h)


# -- the latency bridge ---------------------------------------------------------------------------
class BatchCommands:
    """``models.CommandHistory`` for a batch: the clipped command of every episode at every
    step still needed (older steps are forgotten once the filters have passed them).

    Args:
        n: Number of episodes.
    """

    def __init__(self, n: int):
        self.n = n
        self.u: dict[int, np.ndarray] = {}
        self.steps = 0

    def append(self, index: np.ndarray, u: np.ndarray) -> None:
        """Remember this step's commands (NaN for episodes not in ``index``).

        Args:
            index: Episodes of the rows, shape (rows,).
            u: Their commands, m/s^2, shape (rows,).
        """
        col = np.full(self.n, np.nan)
        col[index] = u
        self.u[self.steps] = col
        self.steps += 1

    def forget_before(self, step: int) -> None:
        """Drop the commands of the steps before ``step``.

        Args:
            step: The first step still needed.
        """
        for k in [k for k in self.u if k < step]:
            del self.u[k]

    def since(self, start: int, stop: int) -> np.ndarray:
        """Every episode's commands at steps [start, stop): (stop - start, episodes).

        Args:
            start: First step (must not have been forgotten).
            stop: Step after the last.

        Returns:
            The commands, shape (stop - start, episodes); empty when stop <= start.
        """
        if stop <= start:
            return np.empty((0, self.n))
        return np.stack([self.u[k] for k in range(start, stop)])

    def replay(self, x: np.ndarray, f: OrderedMatrix, b: np.ndarray, start: int, e: np.ndarray) -> np.ndarray:
        """Rows x (episodes ``e``) carried from ``start`` to now: x = F x + b0 u + b1 per step.

        Args:
            x: Rows, shape (rows, n).
            f: The transition F.
            b: [b0, b1], shape (n, 2).
            start: The step ``x`` refers to.
            e: Episodes of the rows, shape (rows,).

        Returns:
            The rows now, shape (rows, n).
        """
        return f.affine(x, b, self.since(start, self.steps)[:, e].T)


# -- the steady-state observer -------------------------------------------------------------------
class BatchSteadyStateObserver:
    """``observers.SteadyStateObserver`` for a batch: the same fixed-gain filter per row.

    The design (model and steady-state gain) comes from the scalar observer's ``reset`` for
    each distinct spec key, so it is the one-episode path's, cached alike. Per row:
    predict x = F x + b0 u + b1 for the instants the sensors moved on, update
    x = x + K (y - H x), then carry to now with the commands since (latency bridge). The
    products are :class:`OrderedMatrix` / :func:`dense_apply` (row-independent), all three
    steps compiled row by row in one call (``dockbench.kernels.fixed_gain_filter``, the
    numpy forms to the bit: ``tests/test_baselines_batch.py``).

    Args:
        template: The scalar :class:`~dockbench.baselines.observers.SteadyStateObserver`
            whose noise settings are used.
        specs: One spec per episode.

    Raises:
        ValueError: the episodes' observers differ in state dimension, or the specs in
            latency (``run_batch`` then runs them as batches of one).
    """

    def __init__(self, template, specs: Sequence[EpisodeSpec]):
        from .observers import SteadyStateObserver

        deck_q, own_q, bias_q = template.noise
        designs: dict[tuple, tuple] = {}
        keys = []
        for spec in specs:
            sigmas = (spec.height_noise_m, spec.altitude_noise_m, spec.velocity_noise_mps)
            key = (spec.plant, spec.dt_s, sigmas)
            if key not in designs:
                scalar = SteadyStateObserver(deck_accel_noise=deck_q, own_accel_noise=own_q, bias_noise=bias_q)
                scalar.reset(spec)
                m = scalar.model
                designs[key] = (m, OrderedMatrix(m.f), _kernel_array(m.b), OrderedMatrix(m.h), _kernel_array(scalar.k))
            keys.append(key)
        self.groups = Groups(keys)
        self.designs = [designs[k] for k in self.groups.keys]
        ns = {d[0].n for d in self.designs}
        nown = {d[0].n_own for d in self.designs}
        if len(ns) != 1 or len(nown) != 1:
            raise ValueError("a batch needs one observer state dimension for all episodes")
        self.n = ns.pop()
        self.i_zw = self.n_own = nown.pop()
        self.latency = shared(specs, "latency_steps")
        self.u0 = np.array([s.plant.hover_thrust(0.0) for s in specs])
        self.x = np.zeros((len(specs), self.n))
        self.history = BatchCommands(len(specs))
        self.m = -1

    def update(self, step: int, index: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Fold in the measurements y (rows, 3) of episodes ``index``; the estimates now.

        Args:
            step: The current step.
            index: Episodes of the rows, shape (rows,).
            y: Measurements [height, altitude, velocity] (m, m, m/s), shape (rows, 3).

        Returns:
            The joint state estimates now, shape (rows, n).
        """
        from dockbench.kernels import fixed_gain_filter

        if self.m < 0:
            x = np.zeros((index.size, self.n))
            x[:, 0], x[:, 1] = y[:, 1], y[:, 2]
            if self.n_own == 4:
                x[:, 2] = self.u0[index]
            x[:, self.i_zw] = y[:, 1] - y[:, 0]
            self.x[index] = x
            self.m = 0
        m = max(step - self.latency, 0)
        uh = self.history.since(self.m, self.history.steps)  # predict through [self.m, m), bridge the rest
        now = np.empty((index.size, self.n))
        for g, rows, _ in self.groups.rows(index):
            _, f, b, h, k = self.designs[g]
            e = np.ascontiguousarray(index[rows])
            now[rows] = fixed_gain_filter(self.x, e, _kernel_array(y[rows]), uh, m - self.m, f.cols, f.coef, b,
                                          h.cols, h.coef, k, np.empty((e.size, self.n)))
        self.m = m
        self.history.forget_before(m)
        return now

    def record(self, index: np.ndarray, u: np.ndarray) -> None:
        """Remember the (clipped) commands just sent.

        Args:
            index: Episodes of the rows, shape (rows,).
            u: Their commands, m/s^2, shape (rows,).
        """
        self.history.append(index, u)
