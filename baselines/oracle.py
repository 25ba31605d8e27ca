"""``oracle-mpc``: the privileged bound -- MPC that knows the exact future deck motion.

Owns: :class:`OracleMPCController`: a free-touchdown-time trajectory optimisation (CasADi
``nlpsol`` + ipopt, solved at the first decision and re-planned sparsely) tracked by the same
landing QP as ``kf-mpc`` (``qp.LandingQP`` on OSQP, or CasADi's ``conic`` for the other
QP solvers) with the exact deck over the horizon. Does not own the QP's structure (``qp``) or the deck
(``dockbench.waves.DeckMotion``, handed over in ``EpisodeSpec.deck_oracle``).

It is a bound on what *deck knowledge* is worth, not on everything: the UAV's own state is
still estimated from the same noisy, delayed sensors (a filterpy Kalman filter on
[z, z', (U_a,) d] whose altimeter channel becomes a second altitude measurement,
y_h + z_w(t_m), because the deck is known), and the nominal model still errs by the hidden
mass and drag draw. Flagged ``privileged = True``: reports show it as the bound.

Plan (ipopt, nonlinear because the touchdown time T is free). From the current estimate
x_0 at t_0, over K intervals of length T/K (the nominal model's exact zero-order-hold
transition with d held, e^(Z T/K) by scaling and squaring -- RK4, used before, was stable
only for T/K below ~2.8 actuator time constants and damped the lag wrongly near it):

    min  sum_k (T/K) (U_k - U_0)^2 + r_du sum_k (U_k - U_(k-1))^2 + w_time T
    s.t. U_min <= U_k <= U_max,   z_k - z_w(t_0 + k T/K) >= 0   (k < K),
         at T: z = z_w,  z' - z_w' = -v_f,  z'' - z_w'' = 0

-- the least thrust effort and time that meets the deck at the closing speed v_f (0.1 m/s by
default, softer than any shipped baseline aims for)
with zero relative acceleration (a flat arrival, so a timing error does not become a speed
error). The UAV flies in inertial space and meets the deck only at T, wherever the
deck's motion makes that cheapest: this is where "free touchdown time" pays. The plan is
re-solved every ``replan_s`` seconds while touchdown is more than 1.5 s away (primal warm
start from the last plan; one parametrized ipopt problem per plant, built once); each
decision then tracks it with the landing QP (N steps, the exact deck forecast, no contact
before T, closing speed v_f at T).

Cost (this machine): the tracking QP on OSQP directly (P and A fixed, a fresh instance per
episode so that no warm start crosses episodes; ``qp_solver="qrqp"|"highs"`` go through
CasADi's ``conic`` instead, ~1 ms a call) ~0.5 ms p50 per decision; ipopt ~17 ms per
(re-)plan, a few per episode (~0.1 s of wall time per episode in all; the first plan of a
worker also builds the parametrized NLP, ~0.3 s). The oracle is slower
than the real-time baselines and says so; it is a bound, not a competitor. Its touchdowns
come ~1.5 s earlier than the reference's (free T trades time against thrust effort).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.sparse as sp
from filterpy.kalman import KalmanFilter

from dockbench.controller import EpisodeSpec, Observation
from dockbench.errors import ConfigError

from . import options
from .lqr import tracking_gain
from .models import CommandHistory, augmented_model, discretize, van_loan
from .qp import OSQP_SETTINGS, LandingQP, MPCWeights

__all__ = ["OracleMPCController"]


def _casadi_matrix(m: sp.spmatrix):
    import casadi as ca

    m = sp.csc_matrix(m)
    return ca.DM(ca.Sparsity(m.shape[0], m.shape[1], m.indptr.tolist(), m.indices.tolist()),
                 m.data.tolist())


class _OwnStateFilter:
    """filterpy KF on [z, z', (U_a,) d]; sensors y_h + z_w(t_m), y_z, y_v (deck known)."""

    def __init__(self, spec: EpisodeSpec):
        a, b = augmented_model(spec.plant)
        n = a.shape[0]
        g = np.zeros((n, 2))
        g[1, 0], g[n - 1, 1] = 0.05, 0.03  # as the Kalman deck predictor's own-state noise
        self.f, self.b = discretize(a, b, spec.dt_s)
        self.kf = KalmanFilter(dim_x=n, dim_z=3, dim_u=2)
        self.kf.F, self.kf.B, self.kf.Q = self.f, self.b, van_loan(a, g, spec.dt_s)
        h = np.zeros((3, n))
        h[0, 0] = h[1, 0] = h[2, 1] = 1.0
        self.kf.H = h
        self.kf.R = np.diag([max(s, 1e-3) ** 2 for s in
                             (spec.height_noise_m, spec.altitude_noise_m, spec.velocity_noise_mps)])
        self.n, self.latency, self.dt = n, spec.latency_steps, spec.dt_s
        self.deck, self.u0 = spec.deck_oracle, spec.plant.hover_thrust(0.0)
        self.history, self.m = CommandHistory(), -1
        self._u = np.array([[0.0], [1.0]])

    def update(self, obs: Observation) -> np.ndarray:
        m = max(obs.step - self.latency, 0)
        y = np.array([obs.height_m + self.deck.position(m * self.dt), obs.altitude_m, obs.velocity_mps])
        kf = self.kf
        if self.m < 0:
            x0 = np.zeros(self.n)
            x0[0], x0[1] = y[1], y[2]
            if self.n == 4:
                x0[2] = self.u0
            kf.x = x0.reshape(-1, 1)
            kf.P = np.diag([1.0, 1.0] + ([1e-6] if self.n == 4 else []) + [0.25])
            self.m = 0
        while self.m < m:
            self._u[0, 0] = self.history.u[self.m]
            kf.predict(u=self._u)
            self.m += 1
        kf.update(y)
        return self.history.replay(kf.x[:, 0], self.f, self.b, m)


class OracleMPCController:
    """Free-time trajectory optimisation (ipopt) tracked by a QP (CasADi conic), exact deck."""

    name = "oracle-mpc"
    privileged = True

    def __init__(self, *, horizon: int = 30, plan_intervals: int = 40, replan_s: float = 1.0,
                 w_time: float = 1.0, r_slew: float = 0.05, qp_solver: str = "osqp",
                 q_height: float = 100.0, q_rate: float = 20.0, w_terminal: float = 100.0,
                 closing_speed_mps: float | None = 0.1):
        """``closing_speed_mps``: the closing speed the plan meets the deck with (None: the
        suite's reference v_f). 0.1 m/s is softer than every shipped baseline aims for
        (``kf-mpc`` 0.13, the others the suite's 0.2), so the oracle stays a bound on impact
        velocity; what a softer aim costs in time shows in the report's trade-off view.

        Raises:
            ConfigError: an option is out of its range or not one of its choices.
        """
        p = "oracle-mpc"
        self.closing_speed = (None if closing_speed_mps is None else
                              options.number(f"{p}.closing_speed_mps", closing_speed_mps, gt=0.0, le=5.0))
        self.horizon = options.integer(f"{p}.horizon", horizon, ge=1)
        self.k_plan = options.integer(f"{p}.plan_intervals", plan_intervals, ge=4, le=400)
        self.replan_s = options.number(f"{p}.replan_s", replan_s, gt=0.0)
        self.w_time = options.number(f"{p}.w_time", w_time, ge=0.0)
        self.r_slew = options.number(f"{p}.r_slew", r_slew, ge=0.0)
        self.qp_solver = options.choice(f"{p}.qp_solver", qp_solver, ("osqp", "qrqp", "highs"))
        self.weights = MPCWeights(q_height=q_height, q_rate=q_rate, r_thrust=0.01, r_slew=r_slew,
                                  w_terminal=w_terminal).checked(p)
        self._qps: dict[tuple, tuple] = {}
        self._plans: dict[tuple, _PlanNLP] = {}

    # -- episode ---------------------------------------------------------------------------
    def reset(self, spec: EpisodeSpec) -> None:
        """Start an episode on ``spec``'s exact deck motion, with a fresh solver.

        Args:
            spec: The episode's spec; ``deck_oracle`` must be set.

        Raises:
            ConfigError: ``spec.deck_oracle`` is None (not run as a privileged controller).
        """
        if spec.deck_oracle is None:
            raise ConfigError("oracle-mpc needs the exact deck motion (EpisodeSpec.deck_oracle is "
                              "None): run it as a privileged controller (privileged=True)")
        self._spec, self._deck = spec, spec.deck_oracle
        self._vf = spec.reference.final_speed_mps if self.closing_speed is None else self.closing_speed
        key = (spec.plant, spec.dt_s, spec.u_min_mps2, spec.u_max_mps2)
        if key not in self._qps:
            self._qps[key] = self._build_tracker(spec)
        self.qp, self._h, self._a = self._qps[key]
        # a fresh solver per episode: no warm start crosses episodes
        if self.qp_solver == "osqp":
            self.qp.reset()
            self._conic = None
        else:
            self._conic = self._new_conic()
        w = self.weights
        self._k_fallback = tracking_gain(spec.plant, spec.dt_s, w.q_height, w.q_rate,
                                         w.r_thrust + w.r_slew)
        self.filter = _OwnStateFilter(spec)
        self._u0, self._u_prev = spec.plant.hover_thrust(0.0), spec.plant.hover_thrust(0.0)
        self._taus = spec.dt_s * np.arange(self.horizon + 1)
        self._plan = None
        self._next_plan_s = 0.0
        self.fallbacks = self.plan_failures = 0

    def episode_info(self) -> dict:
        """Facts of the episode just run.

        Returns:
            ``{"solver_fallbacks": n, "plan_failures": m}``: n counts tracker fallbacks and
            failed plans together, m the failed plans alone.
        """
        return {"solver_fallbacks": self.fallbacks + self.plan_failures,
                "plan_failures": self.plan_failures}

    def _build_tracker(self, spec: EpisodeSpec):
        qp = LandingQP(spec.plant, spec.dt_s, self.horizon, self.weights,
                       (spec.u_min_mps2, spec.u_max_mps2), OSQP_SETTINGS)
        if self.qp_solver == "osqp":
            return qp, None, None
        p_full = qp.P + qp.P.T - sp.diags(qp.P.diagonal())  # conic wants the whole Hessian
        return qp, _casadi_matrix(p_full), _casadi_matrix(qp.A)

    def _new_conic(self):
        import casadi as ca

        opts = {"error_on_fail": False}  # osqp is solved directly (LandingQP), not through conic
        if self.qp_solver == "qrqp":
            opts.update(print_iter=False, print_header=False, print_info=False)
        else:
            opts["highs"] = {"output_flag": False}
        return ca.conic("oracle_tracker", self.qp_solver,
                        {"h": self._h.sparsity(), "a": self._a.sparsity()}, opts)

    # -- decision --------------------------------------------------------------------------
    def act(self, obs: Observation) -> float:
        """The tracker's command for ``obs`` (replanning when due; the LQR fallback's if the
        tracking QP fails).

        Args:
            obs: The measurements at this instant.

        Returns:
            U, thrust per nominal mass, m/s^2, clipped to [u_min, u_max].
        """
        x = self.filter.update(obs)
        t = obs.t_s
        d = float(x[-1])
        if self._plan is None or (t >= self._next_plan_s and self._plan[0] - t > 1.5):
            self._replan(t, x, d)
        deck = self._deck
        tk = t + self._taus
        pos, vel = deck.position(tk), deck.velocity(tk)
        h_ref, v_ref, u_ref, k_touch = self._reference(tk, pos, vel)
        r0 = np.array([x[0] - pos[0], x[1] - vel[0], *x[2:-1]])
        args = (r0, pos, vel, d, h_ref[1:], v_ref[1:], u_ref, self._u_prev, k_touch, -self._vf)
        u = None
        if self._conic is None:  # OSQP directly: P and A fixed, warm-started within the episode
            plan = self.qp.solve(*args)
            if plan is not None:
                u = float(plan[0])
        else:
            q, lo, hi = self.qp.vectors(*args)
            sol = self._conic(h=self._h, g=q, a=self._a, lba=lo, uba=hi)
            xs = np.asarray(sol["x"]).reshape(-1)
            if self._conic.stats()["success"] and _violation(self.qp.A @ xs, lo, hi) <= 1e-6:
                u = float(xs[self.qp.i_u]) + self.qp.u0
        if u is None:
            self.fallbacks += 1
            k = self._k_fallback
            u = u_ref[0] - k[0] * (r0[0] - h_ref[0]) - k[1] * (r0[1] - v_ref[0])
            if k.size == 3:
                u -= k[2] * (r0[2] - u_ref[0])
        u = min(max(float(u), self._spec.u_min_mps2), self._spec.u_max_mps2)
        self._u_prev = u
        self.filter.history.append(u)
        return u

    def _reference(self, tk: np.ndarray, pos: np.ndarray, vel: np.ndarray):
        """The plan at the horizon's times, relative to the exact deck; after T, -v_f."""
        t_touch, tp, zp, vp, up = self._plan
        vf = self._vf
        z = np.interp(tk, tp, zp)
        v = np.interp(tk, tp, vp)
        u = np.interp(tk[:-1], tp[:-1], up, right=self._u0)
        h_ref, v_ref = z - pos, v - vel
        after = tk > t_touch
        h_ref[after] = -vf * (tk[after] - t_touch)
        v_ref[after] = -vf
        k_touch = int(round((t_touch - tk[0]) / self._spec.dt_s))
        return h_ref, v_ref, u, k_touch

    def _replan(self, t: float, x: np.ndarray, d: float) -> None:
        self._next_plan_s = t + self.replan_s
        try:
            plan = self._solve_plan(t, x, d)
        except RuntimeError:
            plan = None
        if plan is None:
            self.plan_failures += 1
            if self._plan is None:
                self._plan = self._hover_down_plan(t, x)
            return
        self._plan = plan

    def _hover_down_plan(self, t: float, x: np.ndarray):
        """A last resort when the first ipopt solve fails: the suite's reference timing."""
        from dockbench.reference import DescentReference

        h0 = x[0] - self._deck.position(t)
        ref = DescentReference(h0, dataclasses.replace(self._spec.reference, final_speed_mps=self._vf))
        ts = t + np.linspace(0.0, ref.contact_time_s(), 50)
        zw = self._deck.position(ts)
        hv = np.array([ref.at(s - t)[:2] for s in ts])
        return (float(ts[-1]), ts, zw + hv[:, 0], self._deck.velocity(ts) + hv[:, 1],
                np.full(len(ts) - 1, self._u0))

    def _solve_plan(self, t0: float, x0: np.ndarray, d: float):
        spec, deck = self._spec, self._deck
        key = (spec.plant, spec.u_min_mps2, spec.u_max_mps2, deck.freqs_hz.size, spec.time_limit_s)
        plan = self._plans.get(key)
        if plan is None:  # T <= max(time limit - 0.5, 1) s (the plan's bound below)
            plan = self._plans[key] = _PlanNLP(spec.plant, self.k_plan, deck.freqs_hz.size,
                                               self._u0, self.w_time, self.r_slew,
                                               t_max=max(spec.time_limit_s - 0.5, 1.0))
        n, K = plan.n, self.k_plan
        T0, X0, U0 = self._initial_guess(t0, x0, n)
        t_left = spec.time_limit_s - t0
        lbx = np.concatenate([[0.5], np.full(n * (K + 1), -np.inf), np.full(K, spec.u_min_mps2)])
        ubx = np.concatenate([[max(t_left - 0.5, 1.0)], np.full(n * (K + 1), np.inf), np.full(K, spec.u_max_mps2)])
        params = np.concatenate([[t0, d, self._vf], x0[:n], 2 * math.pi * deck.freqs_hz,
                                 deck.amplitudes_m, deck.phases_rad])
        w0 = np.concatenate([[T0], X0.reshape(-1, order="F"), U0])
        sol = plan.solver(x0=w0, p=params, lbx=lbx, ubx=ubx, lbg=plan.lbg, ubg=plan.ubg)
        if not plan.solver.stats()["success"]:
            return None
        w = np.asarray(sol["x"]).reshape(-1)
        t_touch = float(w[0])
        xs = w[1:1 + n * (K + 1)].reshape((n, K + 1), order="F")
        ts = t0 + np.linspace(0.0, t_touch, K + 1)
        return (t0 + t_touch, ts, xs[0], xs[1], w[1 + n * (K + 1):].copy())

    def _initial_guess(self, t0: float, x0: np.ndarray, n: int):
        """(T, X (n, K+1), U (K)) to start ipopt from (unset states start at 0)."""
        K = self.k_plan
        X = np.zeros((n, K + 1))
        if self._plan is not None:  # warm start: the remaining part of the last plan
            t_touch, tp, zp, vp, up = self._plan
            rem = max(t_touch - t0, 0.6)
            ts = t0 + np.linspace(0.0, rem, K + 1)
            X[0], X[1] = np.interp(ts, tp, zp), np.interp(ts, tp, vp)
            U = np.interp(ts[:-1], tp[:-1], up)
            if n == 3:
                X[2] = np.interp(ts, tp[:-1], up, right=up[-1])
            return rem, X, U
        h0 = x0[0] - self._deck.position(t0)
        t_guess = max(2.0, 1.5 * math.sqrt(max(h0, 0.1)))
        ts = t0 + np.linspace(0.0, t_guess, K + 1)
        zg = self._deck.position(ts) + np.linspace(h0, 0.0, K + 1)
        X[0], X[1] = zg, np.gradient(zg, ts)
        if n == 3:
            X[2] = self._u0
        return t_guess, X, np.full(K, self._u0)


class _PlanNLP:
    """The free-time plan as one parametrized CasADi ``nlpsol`` (ipopt), built once per plant.

    Decision vector [T, vec(X) (column-major, n x (K+1)), U (K)]; parameters
    [t0, d, v_f, x0 (n), omega (M), amplitude (M), phase (M)] -- the deck's M components are
    parameters, so one symbolic build (SX, ~0.1 s) serves every episode and re-plan. The
    problem is the one in the module docstring; building it per solve with ``Opti`` cost
    ~0.17 s a plan, most of an oracle episode.
    """

    def __init__(self, plant, K: int, m: int, u0: float, w_time: float, r_slew: float, t_max: float = 30.0):
        import casadi as ca

        a_c, b_c = augmented_model(plant)
        n = self.n = a_c.shape[0] - 1
        a_m, b_m, f_col = ca.DM(a_c[:n, :n]), ca.DM(b_c[:n]), ca.DM(a_c[:n, n])
        T = ca.SX.sym("T")
        X = ca.SX.sym("X", n, K + 1)
        U = ca.SX.sym("U", K)
        t0, d, vf = ca.SX.sym("t0"), ca.SX.sym("d"), ca.SX.sym("vf")
        x0 = ca.SX.sym("x0", n)
        om, amp, ph = ca.SX.sym("om", m), ca.SX.sym("amp", m), ca.SX.sym("ph", m)

        def zw(tt):
            return ca.dot(amp, ca.cos(om * tt + ph))

        def vw(tt):
            return -ca.dot(amp * om, ca.sin(om * tt + ph))

        def aw(tt):
            return -ca.dot(amp * om * om, ca.cos(om * tt + ph))

        def f(xx, uu):
            return a_m @ xx + b_m @ ca.vertcat(uu, 1.0) + f_col * d

        dt = T / K
        squarings = _zoh_squarings(a_c[:n, :n], t_max / K)
        phi, gam_u, gam_c = _zoh_transition(a_m, b_m, f_col, d, dt, squarings)
        eq, ineq = [X[:, 0] - x0], []
        for k in range(K):
            xk = X[:, k]
            eq.append(X[:, k + 1] - (phi @ xk + gam_u * U[k] + gam_c))
            if k > 0:
                ineq.append(X[0, k] - zw(t0 + k * dt))
        t_end = t0 + T
        eq += [X[0, K] - zw(t_end), X[1, K] - vw(t_end) + vf, f(X[:, K], U[K - 1])[1] - aw(t_end)]
        g_eq, g_in = ca.vertcat(*eq), ca.vertcat(*ineq)
        effort = ca.sumsqr(U - u0) * dt + r_slew * ca.sumsqr(U[1:] - U[:-1])
        nlp = {"x": ca.vertcat(T, ca.vec(X), U), "p": ca.vertcat(t0, d, vf, x0, om, amp, ph),
               "f": effort + w_time * T, "g": ca.vertcat(g_eq, g_in)}
        self.lbg = np.zeros(g_eq.numel() + g_in.numel())
        self.ubg = np.concatenate([np.zeros(g_eq.numel()), np.full(g_in.numel(), np.inf)])
        self.solver = ca.nlpsol("oracle_plan", "ipopt", nlp, {
            "print_time": False, "error_on_fail": False,
            "ipopt": {"print_level": 0, "max_iter": 300, "tol": 1e-6, "sb": "yes"}})


ZOH_TERMS = 12
"""e^(Z dt) = (sum_j (Z dt / 2^s)^j / j!)^(2^s), with s (:func:`_zoh_squarings`) such that
the scaled plant matrix has norm <= 1/2 at the longest step: 12 terms then leave < 1e-13;
a test holds it to scipy's expm over actuator lags and step lengths."""


def _zoh_squarings(a: np.ndarray, dt_max: float) -> int:
    """Squarings s with |A dt_max / 2^s|_1 <= 1/2 (the input columns of Z do not feed back)."""
    norm = float(np.abs(a).sum(axis=0).max()) * float(dt_max)
    return max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0


def _zoh_transition(a_m, b_m, f_col, d, dt, squarings: int):
    """(Phi, Gamma_u, gamma_c) of x+ = Phi x + Gamma_u U + gamma_c over a step ``dt`` with U
    and the unknown acceleration ``d`` held: blocks of e^(Z dt), Z = [[A, b_u, b_1 + f d],
    [0, 0, 0]]. ``dt`` and ``d`` may be CasADi symbols (the plan's free time, a parameter)."""
    import casadi as ca

    n = a_m.shape[0]
    z = ca.SX.zeros(n + 2, n + 2) if isinstance(dt, ca.SX) or isinstance(d, ca.SX) else ca.DM.zeros(n + 2, n + 2)
    z[:n, :n] = a_m
    z[:n, n] = b_m[:, 0]
    z[:n, n + 1] = b_m[:, 1] + f_col * d
    y = z * (dt / 2 ** squarings)
    term = ca.DM.eye(n + 2)
    e = ca.DM.eye(n + 2)
    for j in range(1, ZOH_TERMS + 1):
        term = term @ y / j
        e = e + term
    for _ in range(squarings):
        e = e @ e
    return e[:n, :n], e[:n, n], e[:n, n + 1]


def _violation(ax: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """Largest constraint violation of a QP solution (qrqp can report success on an
    infeasible iterate: 0.27 was seen, with the thrust saturated)."""
    return float(np.max(np.maximum(np.maximum(lo - ax, ax - hi), 0.0), initial=0.0))
