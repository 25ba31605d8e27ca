"""``pid``: PID on the relative height, tracking the suite's descent reference.

Owns: :class:`PIDController`, the classical baseline (one-episode ``act`` and the batched
``act_batch``). It uses only the altimeter (relative height h = z - z_w) and, for the drag
feed-forward, the own-velocity sensor; it has no model of the deck. Does not own the
reference (``dockbench.reference``) or latency handling beyond comparing like with like
(below).

Control law, with e = h_ref(t_m) - h_m the error at the measured instant t_m = t - L dt
(the sensors are L periods old, so the measurement is compared with the reference *of its
own time*, not with where the reference is now)::

    U = U_0 + c_v v_m + h_ref''(t) + kp e + kd (h_ref'(t_m) - h_f') + ki I

* U_0 + c_v v_m: gravity (nominal hover) and drag feed-forward; h_ref'': the reference's
  acceleration.
* h_f': derivative on the filtered measurement -- the backward-Euler "dirty derivative"
  s / (Tf s + 1) of h, so the reference never kicks it and the noise (sigma_h / dt = 0.4 m/s
  raw at 2 cm, 20 Hz) is cut to about sigma_h sqrt(2 / (dt Tf)) ~ 0.2 m/s at Tf = 0.2 s.
  It carries the deck's velocity as part of h', which is what matters for a soft contact.
* I = integral of e: removes the hover-thrust offset of an unknown mass (+-5 % mass is
  +-0.5 m/s^2). Anti-windup by conditional integration: I is frozen while the command is
  saturated in the direction e would push it, and clamped to +-``integral_limit``.

Tuning (defaults): kp = 6 1/s^2, kd = 6 1/s, ki = 1 1/s^3, Tf = 0.05 s (one control
period: with the 50 ms actuator lag and one period of latency already in the loop, every
extra 0.1 s of derivative filtering costs more phase than its noise reduction buys). Chosen
by ``benchmarks/tune_baselines.py pid`` on the offshore suite's *training* scenarios (grids
kp 1-8, kd 3-8, Tf 0.05-0.3; worst condition's p95 |impact| with failures counted as 1 m/s,
then the mean). The prototype's kp 4 / kd 8 / Tf 0.2, tuned without lag or latency, lands
only 30-55 % of the training episodes here. Expect ~95 % success and p95 ~0.5 m/s at the
higher sea states: the filtered altimeter rate (noise ~0.3 m/s) is the weak link.
"""

from __future__ import annotations

from dockbench.controller import EpisodeSpec, Observation

from . import options
from .models import Descent

__all__ = ["PIDController"]


class PIDController:
    """PID with gravity/drag feed-forward, filtered derivative and conditional anti-windup.

    Batched path: ``reset_batch(specs)`` / ``act_batch(obs)`` (used by
    ``dockbench.batch.run_batch``) run this law for many episodes at once. The per-episode
    state -- last measured instant and height, filtered rate, integral, the descent anchored
    at the first height (``batched.BatchDescent``) -- is kept in arrays over episodes and
    selected with ``obs.index``; the law, the filter and the anti-windup are the same
    expressions as :meth:`act` evaluated elementwise in the same order (no sums over rows).
    A row's command is therefore bit-for-bit the same in any batch, and equal to ``act()``'s.
    """

    name = "pid"

    def __init__(self, *, kp: float = 6.0, kd: float = 6.0, ki: float = 1.0,
                 derivative_filter_s: float = 0.05, integral_limit: float = 2.0):
        """Args (all >= 0; units for U in m/s^2 and h in m):
            kp: proportional gain on the height error, 1/s^2.
            kd: gain on the rate error, 1/s.
            ki: integral gain, 1/s^3 (0 disables the integrator).
            derivative_filter_s: time constant Tf of the derivative filter, s (> 0).
            integral_limit: clamp of the integral term ki I, m/s^2.

        Raises:
            ConfigError: an option is not a finite number, is negative, or
                (``derivative_filter_s``) is not > 0.
        """
        self.kp = options.number("pid.kp", kp, ge=0.0)
        self.kd = options.number("pid.kd", kd, ge=0.0)
        self.ki = options.number("pid.ki", ki, ge=0.0)
        self.tf = options.number("pid.derivative_filter_s", derivative_filter_s, gt=0.0)
        self.i_max = options.number("pid.integral_limit", integral_limit, ge=0.0)
        self._spec: EpisodeSpec | None = None

    def reset(self, spec: EpisodeSpec) -> None:
        """Start an episode: clear the filter, the integral and the descent's anchor.

        Args:
            spec: The episode's spec.
        """
        self._spec = spec
        self._descent = Descent(spec.reference)
        self._u0 = spec.plant.hover_thrust(0.0)
        self._cv = spec.plant.c_v
        self._lag_s = spec.latency_steps * spec.dt_s
        self._m_last = -1       # measured instant (step index) of the previous sample
        self._h_last = 0.0
        self._rate = 0.0        # filtered dh/dt
        self._integral = 0.0    # ki * integral of e (kept in m/s^2 so the clamp is physical)

    def act(self, obs: Observation) -> float:
        """The thrust command for ``obs`` (the first call anchors the descent at its height).

        Args:
            obs: The measurements at this instant.

        Returns:
            U, thrust per nominal mass, m/s^2, clipped to [u_min, u_max].
        """
        spec = self._spec
        if self._m_last < 0:
            self._descent.start(obs.height_m)
        m = max(obs.step - spec.latency_steps, 0)
        self._filter_rate(obs.height_m, m)
        t_m = max(obs.t_s - self._lag_s, 0.0)
        h_ref, v_ref, _ = self._descent.at(t_m)
        a_ref = self._descent.at(obs.t_s)[2]
        e = h_ref - obs.height_m
        u_pd = (self._u0 + self._cv * obs.velocity_mps + a_ref
                + self.kp * e + self.kd * (v_ref - self._rate))
        u = u_pd + self._integral
        lo, hi = spec.u_min_mps2, spec.u_max_mps2
        pushing_out = (u >= hi and e > 0.0) or (u <= lo and e < 0.0)
        if not pushing_out:
            i = self._integral + self.ki * e * spec.dt_s
            self._integral = min(max(i, -self.i_max), self.i_max)
        return min(max(u, lo), hi)

    def _filter_rate(self, h: float, m: int) -> None:
        """Dirty derivative s/(Tf s + 1), advanced once per *new* measured instant."""
        if self._m_last < 0:
            self._h_last, self._m_last = h, m
            return
        steps = m - self._m_last
        if steps <= 0:  # a second sample of the same instant (start-up with latency): skip
            return
        dt = steps * self._spec.dt_s
        self._rate = (self.tf * self._rate + (h - self._h_last)) / (self.tf + dt)
        self._h_last, self._m_last = h, m

    # -- batched path (dockbench.batch.run_batch) ------------------------------------------
    def reset_batch(self, specs: list[EpisodeSpec]) -> None:
        """Forget every episode; ``specs[e]`` is episode e of the coming ``act_batch`` calls.

        Args:
            specs: One spec per episode.

        Raises:
            ValueError: the specs differ in control period, latency, thrust limits or
                reference (``run_batch`` then runs them as batches of one).
        """
        import numpy as np

        from .batched import BatchDescent, shared

        n = len(specs)
        self._bspec = dict(dt=shared(specs, "dt_s"), latency=shared(specs, "latency_steps"),
                           lo=shared(specs, "u_min_mps2"), hi=shared(specs, "u_max_mps2"))
        self._bdescent = BatchDescent(shared(specs, "reference"), n)
        self._bu0 = np.array([s.plant.hover_thrust(0.0) for s in specs])
        self._bcv = np.array([s.plant.c_v for s in specs])
        self._blag = self._bspec["latency"] * self._bspec["dt"]
        self._bm_last = np.full(n, -1)
        self._bh_last = np.zeros(n)
        self._brate = np.zeros(n)
        self._bintegral = np.zeros(n)

    def act_batch(self, obs):
        """:meth:`act` for every row of a ``BatchObservation`` (elementwise, row-independent).

        Args:
            obs: The measurements of the running episodes (``obs.index`` names them).

        Returns:
            U per row, m/s^2, clipped to [u_min, u_max], shape (rows,).
        """
        import numpy as np

        sp, e, h = self._bspec, obs.index, obs.height_m
        if not self._bdescent.started:
            h0 = np.zeros(self._bu0.size)
            h0[e] = h
            self._bdescent.start(h0)
        m = max(obs.step - sp["latency"], 0)
        m_last = self._bm_last[e]
        first = m_last < 0
        steps = m - m_last
        advance = ~first & (steps > 0)
        rate = self._brate[e]
        h_last = self._bh_last[e]
        dt = steps * sp["dt"]
        rate = np.where(advance, (self.tf * rate + (h - h_last)) / (self.tf + dt), rate)
        moved = first | advance
        self._brate[e] = rate
        self._bh_last[e] = np.where(moved, h, h_last)
        self._bm_last[e] = np.where(moved, m, m_last)
        t_m = max(obs.t_s - self._blag, 0.0)
        h_ref, v_ref, _ = self._bdescent.at(t_m, e)
        a_ref = self._bdescent.at(obs.t_s, e)[2]
        err = h_ref - h
        u_pd = (self._bu0[e] + self._bcv[e] * obs.velocity_mps + a_ref
                + self.kp * err + self.kd * (v_ref - rate))
        integral = self._bintegral[e]
        u = u_pd + integral
        lo, hi = sp["lo"], sp["hi"]
        pushing_out = ((u >= hi) & (err > 0.0)) | ((u <= lo) & (err < 0.0))
        i_new = np.minimum(np.maximum(integral + self.ki * err * sp["dt"], -self.i_max), self.i_max)
        self._bintegral[e] = np.where(pushing_out, integral, i_new)
        return np.minimum(np.maximum(u, lo), hi)
