"""Vertical landing dynamics: the exact zero-order-hold step, LSODA, and touchdown location.

Owns: the linear plant  z'' = b U_a - g - c_v z' - c_z z  (inertial, up positive), with
optional first-order actuator lag U_a' = (U - U_a)/tau, its exact discretization, an LSODA
integrator that reproduces the seed paper's SciPy Adams/BDF integration, and locating the
first instant inside a step where the UAV meets the deck. Does not own: the deck (waves),
measurements (sensors), saturation policy or episode bookkeeping (simulation).

The model (docs/suites.md): ``drag_model = "velocity"`` puts aerodynamic drag on velocity,
c_v = k_d/m. ``"paper"`` is the seed's Eq. 32 read literally, drag on *position*,
c_z = k_fdz/m -- kept for reproduction only. U is thrust per *nominal* mass (what a
controller commands); b = m_nominal/m_true is the thrust gain a mass error causes.

Because the plant is linear and U is held over a step, the exact step is
x+ = Phi x + Gamma [U, 1], from the matrix exponential of the augmented matrix (gravity
enters as a constant input). Touchdown: a step is searched only when it can touch the deck. With h = z - z_w twice
differentiable, h stays above its chord minus max|h''| dt^2/8 (the linear-interpolation
error bound), so a step whose ends are both higher than that bound (x2 for safety; the bound
on |h''| comes from the command, the actuator state and the deck's acceleration and jerk)
cannot cross. A searched step samples h at ``TOUCHDOWN_SUBSAMPLES`` instants (between samples the
same bound is below a millimetre) and the first sign change is refined with Brent's method
to 1e-9 s (the contract is 1 ms), compiled (``dockbench.kernels``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg
from scipy.integrate import solve_ivp

from dockbench.waves import DeckMotion

__all__ = ["PlantParams", "ExactPlant", "LsodaPlant", "make_plant", "zoh_step", "discretize",
           "TOUCHDOWN_SUBSAMPLES"]

TOUCHDOWN_SUBSAMPLES = 8
"""Fewest instants at which a searched step samples h for a sign change (see the module docstring)."""


@dataclass(frozen=True)
class PlantParams:
    """True (or nominal) parameters of the vertical dynamics."""

    mass_kg: float
    """Mass of the UAV, kg."""
    drag_coeff: float
    """k_d in N s/m (drag on velocity) or k_fdz in N/m (the paper's drag on position)."""
    drag_model: str = "velocity"
    """"velocity" (default, physical) or "paper" (Eq. 32 literally: drag on position)."""
    thrust_gain: float = 1.0
    """b = m_nominal / m_true: the acceleration produced per unit of commanded U."""
    actuator_tau_s: float = 0.0
    """First-order actuator lag time constant; 0 means no lag."""
    g_mps2: float = 9.81
    """Gravitational acceleration, m/s^2."""

    @property
    def c_v(self) -> float:
        """Velocity drag coefficient k_d / m, 1/s (0 with the paper's model)."""
        return self.drag_coeff / self.mass_kg if self.drag_model == "velocity" else 0.0

    @property
    def c_z(self) -> float:
        """Position drag coefficient k_fdz / m, 1/s^2 (0 unless ``drag_model = "paper"``)."""
        return self.drag_coeff / self.mass_kg if self.drag_model == "paper" else 0.0

    @property
    def n_states(self) -> int:
        """Length of the state vector: 3 with actuator lag ([z, z', U_a]), else 2 ([z, z'])."""
        return 3 if self.actuator_tau_s > 0 else 2

    def continuous(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) of x' = A x + B [U, 1]; x = [z, z'] or [z, z', U_a] with lag.

        Returns:
            ``A`` of shape ``(n, n)`` and ``B`` of shape ``(n, 2)``, n = :attr:`n_states`.
        """
        a, bm = self._continuous_rows()
        return np.array(a), np.array(bm)

    def _continuous_rows(self) -> tuple[list[list[float]], list[list[float]]]:
        """:meth:`continuous` as nested lists of floats (what plants built in bulk stack)."""
        b, g = self.thrust_gain, self.g_mps2
        if self.actuator_tau_s > 0:
            tau = self.actuator_tau_s
            return ([[0.0, 1.0, 0.0], [-self.c_z, -self.c_v, b], [0.0, 0.0, -1.0 / tau]],
                    [[0.0, 0.0], [0.0, -g], [1.0 / tau, 0.0]])
        return [[0.0, 1.0], [-self.c_z, -self.c_v]], [[0.0, 0.0], [b, -g]]

    def hover_thrust(self, z_m: float = 0.0) -> float:
        """U that holds the UAV still at height z: (g + c_z z) / b.

        Args:
            z_m: Height, m (matters only with the paper's drag on position).

        Returns:
            The hover command U, m/s^2.
        """
        return (self.g_mps2 + self.c_z * z_m) / self.thrust_gain

    def initial_state(self, z_m: float, vz_mps: float, u_init: float) -> np.ndarray:
        """State vector at rest-or-moving start; the actuator starts at ``u_init``.

        Args:
            z_m: Initial height, m.
            vz_mps: Initial vertical velocity, m/s (up positive).
            u_init: Initial actuator state U_a, m/s^2 (ignored without lag).

        Returns:
            ``[z, z']`` or, with lag, ``[z, z', U_a]``: shape ``(n_states,)``.
        """
        if self.actuator_tau_s > 0:
            return np.array([z_m, vz_mps, u_init])
        return np.array([z_m, vz_mps])


def zoh_step(phi, gam, x, u):
    """x+ = Phi x + Gamma [u, 1], evaluated term by term in one fixed order.

    Works alike on floats (one episode: ``phi`` nested lists, ``x`` a list) and on arrays
    (a batch: ``phi[i][j]`` and ``x[j]`` of shape (N,)): IEEE arithmetic in the same order
    gives the same bits, which a matrix product (BLAS, possibly FMA) would not promise.

    Args:
        phi: Phi, ``(n, n)`` as nested rows, n = 2 or 3.
        gam: Gamma, ``(n, 2)`` as nested rows (columns: U, then the constant 1).
        x: The state, length n (floats or arrays of shape ``(N,)``).
        u: The command U held over the step, m/s^2 (a float or an array of shape ``(N,)``).

    Returns:
        The next state as a list of n entries, of the type of ``x``'s entries.
    """
    n = len(x)
    if n == 2:
        p0, p1 = phi
        g0, g1 = gam
        return [p0[0] * x[0] + p0[1] * x[1] + g0[0] * u + g0[1],
                p1[0] * x[0] + p1[1] * x[1] + g1[0] * u + g1[1]]
    p0, p1, p2 = phi
    g0, g1, g2 = gam
    return [p0[0] * x[0] + p0[1] * x[1] + p0[2] * x[2] + g0[0] * u + g0[1],
            p1[0] * x[0] + p1[1] * x[1] + p1[2] * x[2] + g1[0] * u + g1[1],
            p2[0] * x[0] + p2[1] * x[1] + p2[2] * x[2] + g2[0] * u + g2[1]]


def _eye_like(m: np.ndarray) -> np.ndarray:
    """The identity of ``m``'s matrices, stacked like ``m`` (a contiguous copy per matrix, so
    products with it take the same BLAS path as the single case)."""
    eye = np.eye(m.shape[-1])
    return np.repeat(eye[None], m.shape[0], axis=0) if m.ndim == 3 else eye


def _taylor_matrices(m: np.ndarray, terms: int) -> np.ndarray:
    """M^k / k! for k < ``terms``: shape (terms, n, n), or (N, terms, n, n) for a stack of M."""
    t = [_eye_like(m)]
    for k in range(1, terms):
        t.append(np.matmul(m, t[-1]) / k)
    return np.stack(t, axis=m.ndim - 2)


def _powers(e1: np.ndarray, k: int) -> np.ndarray:
    """E^0 .. E^k: shape (k + 1, n, n), or (N, k + 1, n, n) for a stack of E."""
    p = [_eye_like(e1), e1]
    for _ in range(k - 1):
        p.append(np.matmul(p[-1], e1))
    return np.stack(p, axis=e1.ndim - 2)


try:  # the two compiled steps of scipy.linalg.expm (scipy >= 1.9); see _expm
    from scipy.linalg._matfuncs_expm import pade_UV_calc as _pade_uv
    from scipy.linalg._matfuncs_expm import pick_pade_structure as _pick_pade
except ImportError:  # pragma: no cover - a scipy that moved them: _expm falls back to expm
    _pade_uv = _pick_pade = None


def _expm(a: np.ndarray) -> np.ndarray:
    """``scipy.linalg.expm`` of a stack of float matrices (N, n, n), bit for bit, without its
    per-matrix Python cost.

    scipy 1.17's ``expm`` loops over a stack in Python, and ``bandwidth``, which it calls
    per matrix, is wrapped for batches in Python too: ~15-20 us per 5 x 5 matrix, ~10 % of an
    offshore LQR episode in the batched core, which builds one plant per episode. Here the
    structure test is one vectorised pass, and every matrix that needs no scaling and
    squaring (s = 0: all of dockbench's plants at their sub-step) goes through expm's own two
    compiled steps, ``pick_pade_structure`` and ``pade_UV_calc``, with expm's own scratch
    layout and its triangular clean-up (``np.triu``/``np.tril``); any other matrix (diagonal,
    s > 0, or a scipy without those functions) is handed to ``scipy.linalg.expm`` itself.
    ``tests/test_dynamics.py`` holds the result to ``scipy.linalg.expm`` bit for bit; the
    one-plant and the bulk constructors of :class:`ExactPlant` both come here, so they agree
    whatever scipy does.
    """
    a = np.ascontiguousarray(a, dtype=float)
    if _pick_pade is None or a.ndim != 3 or a.shape[-1] < 2:
        return scipy.linalg.expm(a)
    n = a.shape[-1]
    lower = np.tril(a, -1).any(axis=(1, 2)).tolist()  # bandwidth(a[i]) != (0, .) / (., 0)
    upper = np.triu(a, 1).any(axis=(1, 2)).tolist()
    out = np.empty_like(a)
    am = np.empty((5, n, n))  # expm's working memory, reused from matrix to matrix as there
    clean: dict[object, list[int]] = {np.triu: [], np.tril: []}  # expm's zeroing of a triangular result
    for i, (lo, up) in enumerate(zip(lower, upper)):
        if lo or up:
            am[0] = a[i]
            try:
                m, s = _pick_pade(am)
                done = m >= 0 and s == 0 and _pade_uv(am, m) == 0
            except (TypeError, ValueError):  # private functions whose interface changed
                return scipy.linalg.expm(a)
            if done:
                out[i] = am[0]
                if not (lo and up):
                    clean[np.tril if lo else np.triu].append(i)
                continue
        out[i] = scipy.linalg.expm(a[i])  # diagonal, or scaling and squaring (or its error)
    for fn, rows in clean.items():  # (a finite triangular input's result has these zeros already)
        if rows:  # elementwise (np.where with the triangle's mask): each matrix as alone
            out[rows] = fn(out[rows])
    return out


def discretize(a: np.ndarray, b: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH of x' = A x + B u: Phi = e^(A dt), Gamma = integral_0^dt e^(A s) ds B.

    Args:
        a: A, shape ``(n, n)``.
        b: B, shape ``(n, m)``.
        dt_s: Sampling period, s.

    Returns:
        ``(Phi, Gamma)`` of shapes ``(n, n)`` and ``(n, m)``.
    """
    n, m = a.shape[0], b.shape[1]
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = a, b
    e = scipy.linalg.expm(aug * dt_s)
    return e[:n, :n].copy(), e[:n, n:].copy()


class ExactPlant:
    """The exact ZOH step of :class:`PlantParams` at a fixed control period ``dt_s``.

    One matrix exponential per plant: E = expm(M dt/K) of the augmented matrix
    M = [[A, B], [0, 0]] (state, then [U, 1]); the sub-step matrices are its powers E^j and
    the control step is E^K. Inside a sub-interval the state is the Taylor series of
    expm(M s) (|M s| <= 1/4, 12 terms: truncation below 1e-16 relative), which makes
    locating a touchdown cheap and exact to rounding.
    """

    _TAYLOR_TERMS = 12

    def __init__(self, params: PlantParams, dt_s: float, *, deck_jerk_max: float = 0.0):
        """Discretize ``params`` at ``dt_s`` (one matrix exponential).

        Args:
            params: The plant.
            dt_s: Control period, s.
            deck_jerk_max: ``deck_jerk_max`` bounds the deck's |d3z/dt3|
                (``DeckMotion.jerk_bound``), m/s^3; it only sizes the contact-search guard
                (see the module docstring).
        """
        self._build([self], [params], dt_s, [deck_jerk_max], taylor=False)

    @classmethod
    def many(cls, params: list[PlantParams], dt_s: float, *,
             deck_jerk_max: list[float] | None = None) -> list[ExactPlant]:
        """``[ExactPlant(p, dt_s, deck_jerk_max=j) ...]`` bit for bit, built together.

        The matrix exponentials (:func:`_expm`), their powers and the Taylor matrices are
        stacked products: numpy's ``matmul`` treats each matrix of a stack as it treats a
        single one (the same BLAS call), so every plant equals its one-at-a-time construction
        (``tests/test_dynamics.py``) at a fraction of the cost -- the batched core builds
        hundreds at once. The plants of a call share their stacks (rows of them).

        Args:
            params: One set of parameters per plant.
            dt_s: Control period of every plant, s.
            deck_jerk_max: Bound on each deck's |d3z/dt3|, m/s^3, one per plant; None: 0 for all.

        Returns:
            One plant per entry of ``params``, in order.

        Raises:
            ValueError: ``deck_jerk_max`` does not have one value per plant.
        """
        jerks = [0.0] * len(params) if deck_jerk_max is None else list(deck_jerk_max)
        if len(jerks) != len(params):
            raise ValueError(f"deck_jerk_max needs one value per plant, got {len(jerks)} for {len(params)}")
        plants = [cls.__new__(cls) for _ in params]
        cls._build(plants, params, dt_s, jerks, taylor=True)
        return plants

    @classmethod
    def _build(cls, plants: list[ExactPlant], params: list[PlantParams], dt_s: float, jerks: list[float],
               taylor: bool) -> None:
        """Fill ``plants`` (new objects) with the exact step of ``params``; ``taylor``: make the
        in-step Taylor matrices now (the batched core searches every episode's touchdown)
        rather than on a plant's first search."""
        dt = float(dt_s)
        by_size: dict[int, list[int]] = {}
        rows_of = []
        for i, (plant, p, j) in enumerate(zip(plants, params, jerks)):
            a, bm = p._continuous_rows()
            n = len(a)
            rows_of.append([ar + br for ar, br in zip(a, bm)] + [[0.0] * (n + 2)] * 2)  # M = [[A, B], [0, 0]]
            by_size.setdefault(n, []).append(i)
            plant.params, plant.dt_s, plant._n = p, dt, n
            plant._jerk_dt2 = j * dt / 2.0
            plant._b, plant._g, plant._cv, plant._cz = p.thrust_gain, p.g_mps2, p.c_v, p.c_z
        stacks: dict[int, np.ndarray] = {}
        groups: dict[tuple[int, int], list[tuple[int, int]]] = {}  # (k, n): (plant, row of stacks[n])
        for n, idx in by_size.items():
            ms = stacks[n] = np.array([rows_of[i] for i in idx])  # (plants, n + 2, n + 2)
            norms = (np.abs(ms).sum(axis=1).max(axis=1) * dt).tolist()  # each matrix's 1-norm x dt
            for r, (i, norm) in enumerate(zip(idx, norms)):
                k = max(TOUCHDOWN_SUBSAMPLES, int(math.ceil(4.0 * norm)))
                plants[i]._m, plants[i]._k = ms[r], k
                groups.setdefault((k, n), []).append((i, r))
        for (k, n), members in groups.items():
            idx = [i for i, _ in members]
            ms = stacks[n][[r for _, r in members]]
            powers = _powers(_expm(ms * (dt / k)), k)  # (plants, k + 1, n + 2, n + 2)
            e = powers[:, -1]
            phi, gam = e[:, :n, :n].copy(), e[:, :n, n:].copy()
            sub_z = np.ascontiguousarray(powers[:, 1:, 0, :])  # rows giving z(tau_j) from [x, u, 1]: (k, n + 2)
            h = dt / k
            sub_taus = h * np.arange(1, k + 1)  # the same for every plant of the group, never written
            mats = _taylor_matrices(ms, cls._TAYLOR_TERMS) if taylor else None
            for r, i in enumerate(idx):
                plant = plants[i]
                plant._powers, plant._h, plant.sub_taus = powers[r], h, sub_taus
                plant.phi, plant.gamma, plant._sub_z = phi[r], gam[r], sub_z[r]
                if mats is not None:
                    plant._taylor_mats = mats[r]

    @cached_property
    def _phi_rows(self) -> list[list[float]]:
        """``phi`` as nested lists, for the one-episode step (made on its first use)."""
        return self.phi.tolist()

    @cached_property
    def _gam_rows(self) -> list[list[float]]:
        return self.gamma.tolist()

    def contact_guard(self, x, u: float, aw0: float, aw1: float) -> float:
        """2 x max|h''| dt^2/8 over the coming step from state ``x``, command ``u`` and the
        deck's acceleration at the step's ends.

        |z''| <= |b U - g| (U between the actuator's state and the command) + drag terms;
        |z_w''| <= max(|z_w''| at the ends) + jerk_max dt/2 (mean value theorem). The batched
        core evaluates the same bound row by row (``kernels.batch_step``).

        Args:
            x: State at the step's start, ``[z, z']`` or ``[z, z', U_a]`` (m, m/s, m/s^2).
            u: Command held over the step, m/s^2.
            aw0: Deck acceleration at the step's start, m/s^2.
            aw1: Deck acceleration at the step's end, m/s^2.

        Returns:
            The guard, m: a step whose relative heights at both ends exceed it cannot touch.
        """
        dt, cv = self.dt_s, self._cv
        b, g = self._b, self._g
        a_thrust = abs(b * u - g)
        if len(x) == 3:
            a_act = abs(b * x[2] - g)
            if a_act > a_thrust:
                a_thrust = a_act
        v = abs(x[1])
        a_pos = self._cz * (abs(x[0]) + v * dt + 1.0)
        v_max = v + 2.0 * (a_thrust + a_pos + cv * v) * dt
        a0, a1 = abs(aw0), abs(aw1)
        a_deck = (a0 if a0 > a1 else a1) + self._jerk_dt2
        return 2.0 * (a_thrust + a_pos + cv * v_max + a_deck) * dt * dt / 8.0

    def step(self, x, u: float) -> list[float]:
        """State after one control period with U held at ``u`` (a list of floats).

        The arithmetic is :func:`zoh_step`'s fixed order, shared with the batched core, so the
        one-episode and the batched paths give bit-identical states.

        Args:
            x: State at the step's start, length :attr:`PlantParams.n_states`.
            u: Command held over the step, m/s^2.

        Returns:
            The state one control period later.
        """
        return zoh_step(self._phi_rows, self._gam_rows, [float(v) for v in x], float(u))

    def _taylor_matrices(self) -> np.ndarray:
        """M^k / k!, shape (terms, n + 2, n + 2)."""
        t = getattr(self, "_taylor_mats", None)
        if t is None:  # built on first use (most plants never search for contact)
            t = self._taylor_mats = _taylor_matrices(self._m, self._TAYLOR_TERMS)
        return t

    def _taylor(self, y: np.ndarray) -> np.ndarray:
        """Coefficients c_k = M^k y / k!, shape (terms, n + 2)."""
        return self._taylor_matrices() @ y

    def _split(self, tau: float) -> tuple[int, float]:
        j = min(int(tau / self._h), self.sub_taus.size - 1)
        return j, tau - j * self._h

    def state_at(self, x, u: float, tau: float) -> np.ndarray:
        """State ``tau`` seconds (0 <= tau <= dt) into a step that started at ``x``.

        Args:
            x: State at the step's start.
            u: Command held over the step, m/s^2.
            tau: Time into the step, s.

        Returns:
            The state, shape ``(n_states,)``.
        """
        y = np.concatenate([np.asarray(x, dtype=float), [float(u), 1.0]])
        j, s = self._split(float(tau))
        coef = self._taylor(self._powers[j] @ y)
        powers = s ** np.arange(self._TAYLOR_TERMS)
        return (powers @ coef)[: self._n]

    def advance(self, x, u: float, t0: float, deck: DeckMotion, zw0: float, zw1: float,
                aw0: float = math.inf, aw1: float = math.inf) -> tuple[list[float], float | None]:
        """Step once; return (state at step end, touchdown offset tau in the step or None).

        ``zw0``/``zw1`` (``aw0``/``aw1``) are the deck's heave (acceleration) at the step's
        start and end, which the caller has; without the accelerations every step is searched
        (an infinite bound).

        Args:
            x: State at the step's start.
            u: Command held over the step, m/s^2.
            t0: Time of the step's start, s.
            deck: The deck record.
            zw0: Deck heave at the step's start, m.
            zw1: Deck heave at the step's end, m.
            aw0: Deck acceleration at the step's start, m/s^2.
            aw1: Deck acceleration at the step's end, m/s^2.

        Returns:
            ``(x_next, tau)``: the state at the step's end (a list of floats) and the
                touchdown's offset into the step in s, or None if the UAV does not meet the deck.
        """
        if type(x) is not list:  # the harness passes lists of floats; others may pass arrays
            x = [float(v) for v in x]
        x_next = zoh_step(self._phi_rows, self._gam_rows, x, float(u))  # = self.step(x, u)
        h0 = x[0] - zw0
        if min(h0, x_next[0] - zw1) > self.contact_guard(x, u, aw0, aw1):
            return x_next, None
        return x_next, self.locate(x, u, t0, deck, h0)

    def locate(self, x, u, t0, deck, h0) -> float | None:
        """First tau in (0, dt] with z(tau) <= z_w(t0 + tau), or None.

        h is sampled at the sub-steps; inside the first sub-interval where it is <= 0, z is
        the Taylor series of the exact in-step state and the crossing is refined with
        scipy's Brent algorithm to 1e-9 s -- compiled, with the deck as its Taylor
        polynomial about the step's start (exact to ~1e-17 x sum |a_k|; summed directly for
        waves too short for that) (:func:`dockbench.kernels.locate_touchdown`).

        Args:
            x: State at the step's start.
            u: Command held over the step, m/s^2.
            t0: Time of the step's start, s.
            deck: The deck record.
            h0: Relative height z - z_w at the step's start, m.

        Returns:
            The touchdown's offset into the step, s, or None.
        """
        from dockbench.kernels import locate_touchdown

        y = np.array([*(float(v) for v in x), float(u), 1.0])
        tau = locate_touchdown(y, self._sub_z, self._powers, self._taylor_matrices(), self.sub_taus,
                               float(h0), float(t0), deck._w, deck.phases_rad, deck.amplitudes_m)
        return None if math.isnan(tau) else float(tau)


class LsodaPlant:
    """The seed paper's integration: ``solve_ivp(method="LSODA")`` over each control step.

    A terminal event on h = z - z_w(t) = 0 locates touchdown. Present to reproduce the paper
    and to check :class:`ExactPlant` against an independent integrator; ~50x slower.

    Args:
        params: The plant.
        dt_s: Control period, s.
        rtol: Relative tolerance of ``solve_ivp``.
        atol: Absolute tolerance of ``solve_ivp``.
    """

    def __init__(self, params: PlantParams, dt_s: float, *, rtol: float = 1e-8, atol: float = 1e-10):
        self.params, self.dt_s = params, float(dt_s)
        self._a, self._b = params.continuous()
        self.rtol, self.atol = rtol, atol

    def step(self, x: np.ndarray, u: float) -> np.ndarray:
        """State after one control period with U held at ``u``, integrated by LSODA.

        Args:
            x: State at the step's start, shape ``(n_states,)``.
            u: Command held over the step, m/s^2.

        Returns:
            The state one control period later, shape ``(n_states,)``.
        """
        a, b = self._a, self._b
        sol = solve_ivp(lambda _t, y: a @ y + b[:, 0] * u + b[:, 1], (0.0, self.dt_s), x,
                        method="LSODA", rtol=self.rtol, atol=self.atol)
        return sol.y[:, -1]

    def advance(self, x: np.ndarray, u: float, t0: float, deck: DeckMotion,
                zw0: float, zw1: float, aw0: float = 0.0, aw1: float = 0.0) -> tuple[np.ndarray, float | None]:
        """Step once, with a terminal event locating touchdown (as :meth:`ExactPlant.advance`).

        Args:
            x: State at the step's start, shape ``(n_states,)``.
            u: Command held over the step, m/s^2.
            t0: Time of the step's start, s.
            deck: The deck record.
            zw0: Deck heave at the step's start, m.
            zw1: Deck heave at the step's end, m (unused: the event reads the deck).
            aw0: Unused (the signature of :meth:`ExactPlant.advance`).
            aw1: Unused (the signature of :meth:`ExactPlant.advance`).

        Returns:
            ``(x_next, tau)``: the state at the step's end and the touchdown's offset into the
                step in s (0 if the UAV starts at or below the deck), or None.
        """
        a, b = self._a, self._b

        def rhs(_t, y):
            return a @ y + b[:, 0] * u + b[:, 1]

        def contact(t, y):
            return y[0] - deck.position(t0 + t)

        contact.terminal, contact.direction = True, -1
        if x[0] - zw0 <= 0.0:
            return x.copy(), 0.0
        sol = solve_ivp(rhs, (0.0, self.dt_s), x, method="LSODA", rtol=self.rtol,
                        atol=self.atol, events=contact, dense_output=False)
        x_end = sol.y[:, -1]
        if sol.t_events[0].size:  # the event stopped the integration: carry on to the step's end
            tau = float(sol.t_events[0][0])
            if tau < self.dt_s:
                rest = solve_ivp(rhs, (tau, self.dt_s), sol.y_events[0][0], method="LSODA",
                                 rtol=self.rtol, atol=self.atol)
                x_end = rest.y[:, -1]
            return x_end, tau
        return x_end, None

    def state_at(self, x: np.ndarray, u: float, tau: float) -> np.ndarray:
        """State ``tau`` seconds into a step that started at ``x``, integrated by LSODA.

        Args:
            x: State at the step's start, shape ``(n_states,)``.
            u: Command held over the step, m/s^2.
            tau: Time into the step, s; <= 0 gives a copy of ``x``.

        Returns:
            The state, shape ``(n_states,)``.
        """
        if tau <= 0.0:
            return np.asarray(x, dtype=float).copy()
        a, b = self._a, self._b
        sol = solve_ivp(lambda _t, y: a @ y + b[:, 0] * u + b[:, 1], (0.0, tau), x,
                        method="LSODA", rtol=self.rtol, atol=self.atol)
        return sol.y[:, -1]


def make_plant(params: PlantParams, dt_s: float, integrator: str = "exact", *,
               deck_jerk_max: float = 0.0):
    """The plant stepping object for ``integrator`` ("exact" or "lsoda").

    Args:
        params: The plant.
        dt_s: Control period, s.
        integrator: ``"exact"`` (:class:`ExactPlant`) or ``"lsoda"`` (:class:`LsodaPlant`).
        deck_jerk_max: Bound on the deck's |d3z/dt3|, m/s^3 (exact integrator only).

    Returns:
        An :class:`ExactPlant` or a :class:`LsodaPlant`.

    Raises:
        ValueError: ``integrator`` is neither name.
    """
    if integrator == "exact":
        return ExactPlant(params, dt_s, deck_jerk_max=deck_jerk_max)
    if integrator == "lsoda":
        return LsodaPlant(params, dt_s)
    raise ValueError(f"integrator must be 'exact' or 'lsoda', got {integrator!r}")


def free_fall_height(z0: float, v0: float, t: float, c_v: float, g: float = 9.81) -> float:
    """Closed-form z(t) with U = 0 and velocity drag c_v (c_v = 0: z0 + v0 t - g t^2/2).

    z = z0 + v0 (1 - e^{-ct})/c - g (ct - 1 + e^{-ct})/c^2, evaluated by its series when
    ct is small (the direct form cancels catastrophically there)."""
    ct = c_v * t
    if ct < 1e-4:
        f1 = t * (1.0 - ct / 2.0 + ct * ct / 6.0)               # (1 - e^{-ct}) / c
        f2 = t * t * (0.5 - ct / 6.0 + ct * ct / 24.0)          # (ct - 1 + e^{-ct}) / c^2
    else:
        f1 = -math.expm1(-ct) / c_v
        f2 = (ct + math.expm1(-ct)) / (c_v * c_v)
    return z0 + v0 * f1 - g * f2
