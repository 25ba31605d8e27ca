"""``mpc``: linear MPC on OSQP that does not predict the deck.

Owns: :class:`MPCController` -- the receding-horizon loop around ``qp.LandingQP`` (state
estimate -> deck forecast -> reference over the horizon -> warm-started solve -> first
input), its fallback law and its solver-fallback counter. ``kf-mpc`` is this controller
with the Kalman deck forecast instead (``kf_controllers.KFMPCController``). Does not own
the QP (``qp``), the estimators (``observers``, ``kalman``) or the reference (``models``).

Deck assumption (``deck_forecast="still"``, the default): the deck stays where it is over
the horizon -- z_w(t + k dt) = z_w_hat(t), z_w' = 0 -- so the plan's relative velocity is
the UAV's own velocity. This is the naive baseline the issue asks for; it shows what deck
prediction is worth. ``"constant-velocity"`` keeps the estimated deck rate instead.
The state estimate comes from ``observers.SteadyStateObserver`` (all three sensors, a
kinematic deck model, latency bridged with the commands sent).

Every step: anchor the descent reference (``reference="trajectory"``: h_ref(t) from the
start; ``"field"``: the same profile re-anchored at the estimated height), evaluate it at
t + k dt, k = 0..N, and the planned touchdown step k_c where it reaches the deck; the QP
then forbids contact before k_c and asks for the reference's closing speed at k_c.
``flare_height_m`` shifts the profile up by that height, so the closing speed v_f is reached
there and held to contact: the field (v_des = -(v_f + lambda h)) would otherwise ask for
v_f + lambda * (height error) at the moment the UAV actually touches.
If OSQP does not converge (status other than solved, e.g. the iteration limit), the
command is the LQR law of the same weights on the current error (``lqr.tracking_gain``)
and ``episode_info()["solver_fallbacks"]`` counts it.

Tuning (defaults): N = 30 (1.5 s), q_h = 100, q_v = 20, r_u = 0.01, r_du = 0.05 (the
prototype's weights), w_T = 100, the time trajectory; OSQP at eps 1e-3 *with polishing*
(``qp.OSQP_SETTINGS``: unpolished ADMM at that tolerance can leave the first input 1 m/s^2
off the optimum, and the first input is all that is applied). ``benchmarks/tune_baselines.py
mpc`` (training split: reference mode, flare, observer intensity) changes little: holding
the deck still is what limits it -- it lands most episodes at Hs 0.3 m and a minority at
Hs 3.25 m, as the prototype's deck-still MPC did.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dockbench.controller import EpisodeSpec, Observation

from . import options
from .lqr import tracking_gain
from .models import Descent, _first_crossing
from .observers import SteadyStateObserver
from .qp import LandingQP, MPCWeights, check_settings

__all__ = ["MPCController"]

MPC_OPTIONS = ("horizon", "q_height", "q_rate", "r_thrust", "r_slew", "w_terminal", "rho_floor",
               "reference", "flare_height_m", "closing_speed_mps", "deck_forecast", "deck_accel_noise",
               "solver_settings")
"""Keyword options every MPC controller takes (the KF variants add the filter's)."""


class MPCController:
    """Receding-horizon landing on OSQP; the deck is held still over the horizon."""

    name = "mpc"
    _prefix = "mpc"
    _forecasts: tuple[str, ...] = ("still", "constant-velocity")

    def __init__(self, *, horizon: int = 30, q_height: float = 100.0, q_rate: float = 20.0,
                 r_thrust: float = 0.01, r_slew: float = 0.05, w_terminal: float = 100.0,
                 rho_floor: float = 1000.0, reference: str = "trajectory", flare_height_m: float = 0.0,
                 closing_speed_mps: float | None = None,
                 deck_forecast: str | None = None, deck_accel_noise: float = 1.0,
                 solver_settings: dict | None = None, **estimator_options):
        """Args: ``horizon`` N >= 1 steps; cost weights (see ``qp``) >= 0 (r_thrust,
        rho_floor > 0); ``reference`` "trajectory" or "field"; ``closing_speed_mps``: the
        closing speed the controller aims for at contact (None: the suite's reference v_f);
        ``deck_forecast``; ``solver_settings``: OSQP settings over ``qp.OSQP_SETTINGS``.

        Raises:
            ConfigError: an option is out of its range or not one of its choices, a solver
                setting is unknown or bad, or an option is not one of the controller's.
        """
        p = self._prefix
        self.horizon = options.integer(f"{p}.horizon", horizon, ge=1)
        self.weights = MPCWeights(q_height, q_rate, r_thrust, r_slew, w_terminal, rho_floor).checked(p)
        self.reference = options.choice(f"{p}.reference", reference, ("trajectory", "field"))
        self.flare_m = options.number(f"{p}.flare_height_m", flare_height_m, ge=0.0, le=1.0)
        self.closing_speed = (None if closing_speed_mps is None else
                              options.number(f"{p}.closing_speed_mps", closing_speed_mps, gt=0.0, le=5.0))
        self.deck_forecast = options.choice(f"{p}.deck_forecast", deck_forecast or self._forecasts[0],
                                            self._forecasts)
        self.settings = check_settings(p, solver_settings or {})
        self.estimator = self._make_estimator(deck_accel_noise, estimator_options)
        self._qps: dict[tuple, LandingQP] = {}

    def _make_estimator(self, deck_accel_noise: float, extra: dict):
        options.reject_unknown(self._prefix, extra, MPC_OPTIONS)
        q = options.number(f"{self._prefix}.deck_accel_noise", deck_accel_noise, gt=0.0)
        return SteadyStateObserver(deck_accel_noise=q)

    # -- episode ---------------------------------------------------------------------------
    def reset(self, spec: EpisodeSpec) -> None:
        """Start an episode: the QP for ``spec`` (built once per plant, period and limits)
        with a fresh solver state, a fresh observer and descent.

        Args:
            spec: The episode's spec.
        """
        self._spec = spec
        limits = (spec.u_min_mps2, spec.u_max_mps2)
        key = (spec.plant, spec.dt_s, limits)
        if key not in self._qps:
            self._qps[key] = LandingQP(spec.plant, spec.dt_s, self.horizon, self.weights,
                                       limits, self.settings)
        self.qp = self._qps[key]
        self.qp.reset()
        w = self.weights
        self._k_fallback = tracking_gain(spec.plant, spec.dt_s, w.q_height, w.q_rate,
                                         w.r_thrust + w.r_slew)
        self.estimator.reset(spec)
        ref = spec.reference
        if self.closing_speed is not None:  # the controller's own choice of contact speed
            ref = dataclasses.replace(ref, final_speed_mps=self.closing_speed)
        self._descent = Descent(ref)
        self._taus = spec.dt_s * np.arange(self.horizon + 1)
        self._u0, self._cv = spec.plant.hover_thrust(0.0), spec.plant.c_v
        self._u_prev = self._u0
        self._started = False

    def episode_info(self) -> dict:
        """Facts of the episode just run.

        Returns:
            ``{"solver_fallbacks": n}``: the decisions on which the QP failed and the LQR
            fallback acted.
        """
        return {"solver_fallbacks": self.qp.fallbacks}

    def act(self, obs: Observation) -> float:
        """The first command of the horizon's plan for ``obs`` (the LQR fallback's if the QP
        fails; the first call anchors the descent at its height).

        Args:
            obs: The measurements at this instant.

        Returns:
            U, thrust per nominal mass, m/s^2, clipped to [u_min, u_max].
        """
        if not self._started:
            self._descent.start(obs.height_m)
            self._started = True
        r0, pos, vel, acc, d = self._state_and_forecast(obs)
        h_ref, v_ref, k_touch = self._reference(obs.t_s, r0[0])
        a_ref = np.diff(v_ref) / self._spec.dt_s
        u_ff = self._u0 + self._cv * (v_ref[:-1] + vel[:-1]) + a_ref + acc[:-1] - d
        plan = self.qp.solve(r0, pos, vel, d, h_ref[1:], v_ref[1:], u_ff, self._u_prev,
                             k_touch, float(v_ref[min(max(k_touch, 0), self.horizon)]))
        u = self._fallback(r0, h_ref[0], v_ref[0], u_ff[0]) if plan is None else float(plan[0])
        u = min(max(u, self._spec.u_min_mps2), self._spec.u_max_mps2)
        self._u_prev = u
        self.estimator.record(u)
        return u

    # -- pieces kf-mpc overrides or shares ----------------------------------------------------
    def _state_and_forecast(self, obs: Observation):
        """(r0, deck position/velocity/acceleration at k = 0..N, d) from the estimator."""
        x = self.estimator.update(obs)
        ob, n1 = self.estimator, self.horizon + 1
        zw, vw = x[ob.i_zw], x[ob.i_vw]
        if self.deck_forecast == "still":
            vw = 0.0
            pos, vel = np.full(n1, zw), np.zeros(n1)
        else:
            pos, vel = zw + vw * self._taus, np.full(n1, vw)
        r0 = np.array([x[0] - zw, x[1] - vw, *x[2:ob.i_zw - 1]])
        return r0, pos, vel, np.zeros(n1), float(x[ob.i_zw - 1])

    def _reference(self, t_s: float, h_hat: float) -> tuple[np.ndarray, np.ndarray, int]:
        """Reference at k = 0..N and the planned touchdown step."""
        anchor = self._descent.at(t_s)[0] if self.reference == "trajectory" else h_hat
        # the profile, shifted up by the flare height: v_f is reached that high and held down
        h_ref, v_ref, _ = self._descent.plan(t_s, anchor - self.flare_m, self._taus)
        h_ref = h_ref + self.flare_m
        t_zero = _first_crossing(self._taus, h_ref)
        k_touch = int(round(t_zero / self._spec.dt_s)) if np.isfinite(t_zero) else self.horizon + 1
        return h_ref, v_ref, k_touch

    def _fallback(self, r0: np.ndarray, h_ref: float, v_ref: float, u_ff: float) -> float:
        k = self._k_fallback
        u = u_ff - k[0] * (r0[0] - h_ref) - k[1] * (r0[1] - v_ref)
        if k.size == 3:
            u -= k[2] * (r0[2] - u_ff)
        return float(u)
