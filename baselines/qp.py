"""The landing MPC's quadratic program, solved with OSQP: built once, updated every step.

Owns: :class:`LandingQP` -- the sparse QP over a horizon of N steps in coordinates relative
to a forecast deck, its per-step update (vectors only) and warm-started solve, the solver
settings and their validation, and the fallback when a solve fails. Does not own where the
state estimate or the deck forecast come from (``mpc``, ``kf_controllers``).

Relative state r = [h, h', (U_a)] (height above the deck, closing rate, actuator). With the
deck forecast w_k = [z_w, z_w', 0] at t + k dt and the UAV's exact ZOH model x+ = Phi x +
Gamma [U, 1] + Gamma_d d (``models``), x = r + w gives, exactly at the samples,

    r_(k+1) = Phi r_k + Gamma_u U_k + c_k,   c_k = Phi w_k - w_(k+1) + Gamma_g + Gamma_d d

Decision vector [r_0..r_N, U_0..U_(N-1), s_1..s_N, sigma]; the problem is

    min  sum_(k=1..N) q_h (h_k - h_ref,k)^2 + q_v (h'_k - h'_ref,k)^2
       + sum_(k=0..N-1) r_u (U_k - U_ff,k)^2 + r_du (U_k - U_(k-1))^2
       + w_T sigma^2 + rho sum s_k + eps sum s_k^2
    s.t. r_0 = r_hat;  the dynamics;  U_min <= U_k <= U_max;  s_k >= 0;
         h_k + s_k >= 0          for the steps before the planned touchdown k_c
                                  (no penetration, softened by s so the QP stays feasible);
         h'_(k_c) - sigma = v_T   (the terminal closing-speed target, as a penalty w_T)

U_(-1) is the last command sent. Only q, l and u change from step to step: P and A -- and
so OSQP's factorization -- are fixed, and OSQP warm-starts from the previous solution.
Determinism: :meth:`reset` re-creates the solver, so an episode never depends on the
solves of another (OSQP adapts rho across solves).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from dockbench.errors import ConfigError

from . import options
from .models import discrete_model

__all__ = ["MPCWeights", "LandingQP", "OSQP_SETTINGS", "check_settings"]

OSQP_SETTINGS = {"eps_abs": 1e-3, "eps_rel": 1e-3, "max_iter": 4000, "polishing": True,
                 "adaptive_rho_interval": 25, "check_termination": 10, "verbose": False,
                 "warm_starting": True}
"""Defaults. adaptive_rho_interval > 0 keeps rho updates iteration-based (deterministic);
OSQP's default 0 adapts on wall time, which would make episodes depend on machine load."""

_SETTING_RULES = {"eps_abs": (0.0, 1.0), "eps_rel": (0.0, 1.0), "max_iter": (1, 10**7),
                  "adaptive_rho_interval": (1, 10**6), "check_termination": (1, 10**6),
                  "rho": (1e-8, 1e8), "sigma": (1e-12, 1.0), "alpha": (0.0, 2.0)}


def check_settings(owner: str, settings: dict) -> dict:
    """OSQP settings merged over :data:`OSQP_SETTINGS`, each value range-checked.

    Args:
        owner: The controller's name in messages (e.g. ``"mpc"``).
        settings: The ``solver_settings`` given.

    Returns:
        A new dict: :data:`OSQP_SETTINGS` updated with the checked ``settings``.

    Raises:
        ConfigError: ``settings`` is not a dict, a key is not an OSQP setting checked here,
            or a value is of the wrong type or out of its range.
    """
    if not isinstance(settings, dict):
        raise ConfigError(f"{owner}.solver_settings must be a table of OSQP settings, got {settings!r}")
    valid = sorted({*_SETTING_RULES, "polishing", "verbose", "warm_starting"})
    options.reject_unknown(f"{owner}.solver_settings", settings, valid)
    out = dict(OSQP_SETTINGS)
    for key, value in settings.items():
        path = f"{owner}.solver_settings.{key}"
        if key in ("polishing", "verbose", "warm_starting"):
            if not isinstance(value, bool):
                raise ConfigError(f"{path} must be true or false, got {value!r}")
        elif key in ("max_iter", "adaptive_rho_interval", "check_termination"):
            lo, hi = _SETTING_RULES[key]
            value = options.integer(path, value, ge=lo, le=hi)
        else:
            lo, hi = _SETTING_RULES[key]
            value = options.number(path, value, gt=lo, le=hi) if key != "alpha" else \
                options.number(path, value, gt=lo, lt=hi)
        out[key] = value
    return out


@dataclass(frozen=True)
class MPCWeights:
    """Cost weights of :class:`LandingQP` (validated by :meth:`checked`)."""

    q_height: float = 100.0
    q_rate: float = 20.0
    r_thrust: float = 0.01
    r_slew: float = 0.05
    w_terminal: float = 100.0
    rho_floor: float = 1000.0

    def checked(self, owner: str) -> MPCWeights:
        """The weights, checked: all >= 0, ``r_thrust`` and ``rho_floor`` > 0.

        Args:
            owner: The controller's name in messages.

        Returns:
            ``self``.

        Raises:
            ConfigError: a weight is not a finite number in its range.
        """
        for name in ("q_height", "q_rate", "r_slew", "w_terminal"):
            options.number(f"{owner}.{name}", getattr(self, name), ge=0.0)
        options.number(f"{owner}.r_thrust", self.r_thrust, gt=0.0)
        options.number(f"{owner}.rho_floor", self.rho_floor, gt=0.0)
        return self


class LandingQP:
    """The sparse landing QP for one nominal plant, period, horizon and weights.

    Args:
        plant: The nominal plant.
        dt_s: Control period, s.
        horizon: Steps N of the horizon.
        weights: The cost weights (checked by the caller).
        u_limits: (u_min, u_max), m/s^2.
        settings: OSQP settings (as :func:`check_settings` returns them).

    Call :meth:`reset` before the first :meth:`solve`.
    """

    def __init__(self, plant, dt_s: float, horizon: int, weights: MPCWeights,
                 u_limits: tuple[float, float], settings: dict):
        model = discrete_model(plant, dt_s)
        # Variables are deviations from hover (U - U0, U_a - U0): the equilibrium sits at the
        # origin, which keeps OSQP's scaling and iteration counts tame.
        self.u0 = plant.hover_thrust(0.0)
        n = model.n - 1  # [h, h', (U_a)]; the unknown acceleration enters through c_k
        self.n, self.N, self.w, self.settings = n, horizon, weights, settings
        self.phi, self.gam_u, self.gam_g = model.phi[:n, :n], model.gamma[:n, 0], model.gamma[:n, 1]
        self.gam_d = model.phi[:n, n]
        self.u_limits = u_limits
        self._layout()
        self.P, self.A = self._matrices()
        self._l, self._u = self._bounds()
        self.solver = None
        self.fallbacks = self.refinements = 0
        self.last_status = ""

    # -- structure (built once) ---------------------------------------------------------
    def _layout(self) -> None:
        n, N = self.n, self.N
        self.i_r, self.i_u = 0, n * (N + 1)
        self.i_s = self.i_u + N
        self.i_sig = self.i_s + N
        self.nv = self.i_sig + 1
        # constraint rows: initial | dynamics | thrust | floor | slack >= 0 | terminal
        self.c_init, self.c_dyn = 0, n
        self.c_thr = n + n * N
        self.c_floor = self.c_thr + N
        self.c_slack = self.c_floor + N
        self.c_term = self.c_slack + N
        self.nc = self.c_term + N

    def _matrices(self) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        n, N, w = self.n, self.N, self.w
        diag = np.zeros(self.nv)
        for k in range(1, N + 1):
            diag[self.i_r + n * k] = w.q_height
            diag[self.i_r + n * k + 1] = w.q_rate
        diag[self.i_u:self.i_u + N] = w.r_thrust + 2.0 * w.r_slew
        diag[self.i_u + N - 1] -= w.r_slew  # the last input has one slew neighbour only
        diag[self.i_s:self.i_s + N] = 1.0
        diag[self.i_sig] = w.w_terminal + 1e-6
        p = sp.diags(diag, format="lil")
        for k in range(N - 1):
            i = self.i_u + k
            p[i, i + 1] = p[i + 1, i] = -w.r_slew
        p = sp.triu(p.tocsc(), format="csc")
        rows, cols, vals = [], [], []

        def put(r, c, v):
            rows.append(r)
            cols.append(c)
            vals.append(v)

        for i in range(n):
            put(self.c_init + i, self.i_r + i, 1.0)
        for k in range(N):
            for i in range(n):
                row = self.c_dyn + n * k + i
                put(row, self.i_r + n * (k + 1) + i, 1.0)
                for j in range(n):
                    if self.phi[i, j] != 0.0:
                        put(row, self.i_r + n * k + j, -self.phi[i, j])
                if self.gam_u[i] != 0.0:
                    put(row, self.i_u + k, -self.gam_u[i])
            put(self.c_thr + k, self.i_u + k, 1.0)
            put(self.c_floor + k, self.i_r + n * (k + 1), 1.0)
            put(self.c_floor + k, self.i_s + k, 1.0)
            put(self.c_slack + k, self.i_s + k, 1.0)
            put(self.c_term + k, self.i_r + n * (k + 1) + 1, 1.0)
            put(self.c_term + k, self.i_sig, -1.0)
        a = sp.csc_matrix((vals, (rows, cols)), shape=(self.nc, self.nv))
        return p, a

    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = np.full(self.nc, -np.inf), np.full(self.nc, np.inf)
        N = self.N
        lo[self.c_thr:self.c_thr + N] = self.u_limits[0] - self.u0
        hi[self.c_thr:self.c_thr + N] = self.u_limits[1] - self.u0
        lo[self.c_slack:self.c_slack + N] = 0.0
        return lo, hi

    # -- per episode / per step --------------------------------------------------------------
    def reset(self) -> None:
        """A fresh OSQP instance (deterministic episodes) and zeroed fallback counter."""
        import osqp

        self.solver = osqp.OSQP()
        q = np.zeros(self.nv)
        self.solver.setup(self.P, q, self.A, self._l.copy(), self._u.copy(), **self.settings)
        self._solved = osqp.SolverStatus.OSQP_SOLVED
        self._interrupted = osqp.SolverStatus.OSQP_SIGINT
        self.fallbacks = self.refinements = 0

    def solve(self, r0: np.ndarray, deck_pos: np.ndarray, deck_vel: np.ndarray, d: float,
              h_ref: np.ndarray, v_ref: np.ndarray, u_ff: np.ndarray, u_prev: float,
              k_touch: int, v_touch: float) -> np.ndarray | None:
        """Solve for the thrust plan U_0..U_(N-1); None if OSQP did not converge.

        Args (arrays over the horizon):
            r0: relative state now, [h, h', (U_a)].
            deck_pos, deck_vel: deck forecast at k = 0..N (N + 1 values each).
            d: unknown-acceleration estimate (m/s^2), held over the horizon.
            h_ref, v_ref: reference at k = 1..N. u_ff: thrust centre at k = 0..N-1.
            u_prev: the last command sent (for the slew term).
            k_touch: planned touchdown step (1..N inside the horizon; <= 0 or > N: none).
            v_touch: the closing speed target h' at k_touch (negative = closing).

        Returns:
            The thrust plan, m/s^2, shape (N,), or None (the fallback counter is then
            incremented).

        Raises:
            KeyboardInterrupt: OSQP reports its solve was interrupted by SIGINT (Ctrl-C).
        """
        q, lo, hi = self.vectors(r0, deck_pos, deck_vel, d, h_ref, v_ref, u_ff, u_prev,
                                 k_touch, v_touch)
        self.solver.update(q=q, l=lo, u=hi)
        res = self._solve()
        if res.info.status_val == self._solved and res.info.status_polish == -1:
            res = self._refine(res)
        self.last_status, self.last_iter = res.info.status, res.info.iter
        if res.info.status_val != self._solved:
            self.fallbacks += 1
            return None
        self.x = res.x
        return self.thrust(res.x)

    REFINE_EPS = 1e-6

    def _refine(self, res):
        """A solve whose polishing failed, continued from its iterate at a tighter tolerance:
        unpolished at eps 1e-3 the first input -- the one applied -- can be ~1 m/s^2 off the
        optimum. Keeps ``res`` if the refinement does not converge."""
        eps_abs, eps_rel = self.settings["eps_abs"], self.settings["eps_rel"]
        self.solver.update_settings(eps_abs=min(eps_abs, self.REFINE_EPS), eps_rel=min(eps_rel, self.REFINE_EPS))
        try:
            refined = self._solve()
        finally:
            self.solver.update_settings(eps_abs=eps_abs, eps_rel=eps_rel)
        self.refinements += 1
        return refined if refined.info.status_val == self._solved else res

    def _solve(self):
        """OSQP's solve. OSQP catches SIGINT while it solves (a handler of its own) and returns
        "interrupted": that is Ctrl-C, never a failed solve to fall back from, so it is raised
        as ``KeyboardInterrupt`` -- the episode is not recorded and the run stops. (The
        harness's workers block SIGINT, so only a run in the driver's process meets it.)"""
        res = self.solver.solve(raise_error=False)
        if res.info.status_val == self._interrupted:
            raise KeyboardInterrupt("OSQP's solve was interrupted (SIGINT)")
        return res

    def thrust(self, x: np.ndarray) -> np.ndarray:
        """The thrust plan U_0..U_(N-1) inside a solution vector.

        Args:
            x: A solution vector of the QP.

        Returns:
            The thrusts, m/s^2, shape (N,).
        """
        return x[self.i_u:self.i_u + self.N] + self.u0

    def vectors(self, r0, deck_pos, deck_vel, d, h_ref, v_ref, u_ff, u_prev, k_touch, v_touch
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, l, u) of the step's QP (arguments as :meth:`solve`); P and A are fixed.

        Returns:
            (q, l, u): the linear cost (a new array) and the constraint bounds (the QP's own
            bound arrays, updated in place).
        """
        n, N, w = self.n, self.N, self.w
        q = np.zeros(self.nv)
        ir = self.i_r + n * np.arange(1, N + 1)
        q[ir] = -w.q_height * h_ref
        q[ir + 1] = -w.q_rate * v_ref
        q[self.i_u:self.i_u + N] = -w.r_thrust * (u_ff - self.u0)
        q[self.i_u] -= w.r_slew * (u_prev - self.u0)
        q[self.i_s:self.i_s + N] = w.rho_floor
        lo, hi = self._l, self._u
        wk = np.zeros((N + 1, n))
        wk[:, 0], wk[:, 1] = deck_pos, deck_vel
        if n == 3:
            wk[:, 2] = self.u0
        lo[:n] = hi[:n] = r0
        if n == 3:
            lo[2] = hi[2] = r0[2] - self.u0
        c = wk[:-1] @ self.phi.T - wk[1:] + self.gam_u * self.u0 + self.gam_g + d * self.gam_d
        lo[self.c_dyn:self.c_thr] = hi[self.c_dyn:self.c_thr] = c.reshape(-1)
        floor = lo[self.c_floor:self.c_slack]
        floor[:] = -np.inf
        floor[:max(min(k_touch - 1, N), 0)] = 0.0
        term_lo, term_hi = lo[self.c_term:self.nc], hi[self.c_term:self.nc]
        term_lo[:], term_hi[:] = -np.inf, np.inf
        if 1 <= k_touch <= N:
            term_lo[k_touch - 1] = term_hi[k_touch - 1] = v_touch
        return q, lo, hi

    def planned_states(self) -> np.ndarray:
        """The last solution's relative states (N + 1, n): [h, h', (U_a)].

        Returns:
            A copy, shape (N + 1, n): height (m), rate (m/s) and, with lag, actuator state
            (m/s^2).
        """
        r = self.x[:self.n * (self.N + 1)].reshape(self.N + 1, self.n).copy()
        if self.n == 3:
            r[:, 2] += self.u0
        return r
