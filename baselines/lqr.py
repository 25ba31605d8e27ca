"""``lqr``: discrete LQR tracking the descent reference, with a model-free relative observer.

Owns: :class:`LQRController` (one-episode ``act`` and the batched ``act_batch``) and
:func:`tracking_gain`, the LQR design both LQR baselines use (``kf-lqr`` reuses it). Does
not own the estimate of the relative state (``observers.SteadyStateObserver``) or the
reference (``models.Descent``).

Design. The error state e = [h - h_ref, h' - h_ref', U_a - U_ff] (the actuator term only
when the nominal plant has lag) obeys the nominal model exactly discretized at the control
period, e+ = Phi e + Gamma (U - U_ff), with Phi, Gamma the ZOH of the nominal plant
(``models.discretize``). ``control.dlqr(Phi, Gamma, Q, R)`` gives the gain K minimising
sum e' Q e + R (U - U_ff)^2 with Q = diag(q_h, q_v, 0); the law is

    U = U_ff - K e,     U_ff = U_0 + c_v z_hat' + h_ref'' - a_hat

with U_0 the nominal hover thrust, c_v z_hat' the drag at the estimated UAV rate, h_ref'' the
reference's acceleration and a_hat the observer's unexplained relative acceleration (the
mass/drag error and the deck's acceleration, as a slow random walk): offset-free tracking
without an integrator. The observer (``observers.SteadyStateObserver``) fuses the three
sensors with a kinematic deck model (no wave model) and bridges the sensor latency with the
nominal model and the commands sent. (The gain is designed on the nominal model with its
drag term, which the feed-forward cancels; at c_v = 0.1 1/s beside a rate gain ~8 the
difference is negligible.)

Tuning (defaults): Q = diag(400, 40), R = 1 -- the prototype's weights, kept: the actuator
state gets weight 0, so the gain acts on the lag rather than fighting it -- and the
observer's deck-acceleration intensity 3 m/s^2/sqrt(Hz). ``benchmarks/tune_baselines.py lqr``
on the training scenarios (deck_accel_noise 0.3-12, q_rate 20-100, q_height 100-400, both
reference modes): lower intensities smooth the deck rate but lag the waves (hard impacts at
Hs >= 1.9 m), higher ones pass altimeter noise; the time trajectory beats the re-anchored
field here because the kinematic rate estimate is too noisy to anchor on. Without a wave
model the deck-rate error stays ~0.15 m/s: expect p95 ~0.5 m/s and a few hard impacts.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from dockbench.controller import EpisodeSpec, Observation
from dockbench.dynamics import PlantParams
from dockbench.errors import ConfigError

from . import options
from .models import Descent, discrete_model
from .observers import SteadyStateObserver

__all__ = ["LQRController", "tracking_gain", "dlqr_gain"]


def dlqr_gain(phi: np.ndarray, gamma: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """K of u = -K x minimising sum x'Qx + u'Ru for x+ = Phi x + Gamma u (``control.dlqr``).

    Args:
        phi: State transition Phi, shape (n, n).
        gamma: Input matrix Gamma, shape (n, m).
        q: State weight Q, shape (n, n).
        r: Input weight R, shape (m, m).

    Returns:
        The gain K, shape (m, n).
    """
    import control  # ~1.2 s to import: only when a gain is designed

    k, _, _ = control.dlqr(phi, gamma, q, r)
    return np.asarray(k, dtype=float)


@lru_cache(maxsize=32)
def tracking_gain(plant: PlantParams, dt_s: float, q_h: float, q_v: float, r: float) -> np.ndarray:
    """K (1-D, one entry per error state) of ``control.dlqr`` on the exact ZOH error model.

    Args:
        plant: The nominal plant.
        dt_s: Control period, s.
        q_h: Weight of the height error squared.
        q_v: Weight of the rate error squared.
        r: Weight of the thrust deviation squared.

    Returns:
        K, shape (2,) or (3,) with actuator lag; read-only (results are cached).
    """
    model = discrete_model(plant, dt_s)
    n = model.n - 1  # drop the unknown-acceleration state: it is fed forward, not controlled
    phi, gam = model.phi[:n, :n], model.gamma[:n, :1]
    q = np.zeros((n, n))
    q[0, 0], q[1, 1] = q_h, q_v
    k = dlqr_gain(phi, gam, q, np.array([[r]])).reshape(-1).copy()
    k.setflags(write=False)
    return k


LQR_OPTIONS = ("q_height", "q_rate", "r_thrust", "reference", "flare_height_m", "deck_accel_noise")


class LQRController:
    """DLQR on [height error, rate error, (actuator error)] with observer and feed-forward.

    Batched path: ``reset_batch(specs)`` / ``act_batch(obs)`` (used by
    ``dockbench.batch.run_batch``) run the same law for many episodes at once: the gain is
    the same cached ``tracking_gain`` per episode, the observer is
    ``batched.BatchSteadyStateObserver`` (the scalar observer's design; per row the same
    predict / fixed-gain update / latency bridge) and the reference is
    ``batched.BatchDescent``. Everything is elementwise numpy over rows, and each product
    over the (6-dimensional) observer state is a sum in a fixed order
    (``batched.OrderedMatrix``), never a BLAS call over the batch, so a row's command is
    bit-for-bit the same in any batch. Against ``act()`` (BLAS ``@``) only the summation
    order differs: whole episodes agree to ~1e-13 relative. Subclasses supply
    ``_make_batch_estimator`` / ``_estimate_batch`` as they supply ``_estimate``.
    """

    name = "lqr"
    _prefix = "lqr"

    def __init__(self, *, q_height: float = 400.0, q_rate: float = 40.0, r_thrust: float = 1.0,
                 reference: str = "trajectory", flare_height_m: float = 0.0,
                 deck_accel_noise: float = 3.0, **estimator_options):
        """Args:
            q_height: weight of (h - h_ref)^2, >= 0.
            q_rate: weight of (h' - h_ref')^2, >= 0.
            r_thrust: weight of (U - U_ff)^2, > 0.
            reference: "trajectory" (h_ref(t) from the start) or "field" (re-anchored at the
                estimated height every step: only the rate error is fed back).
            flare_height_m: "field" only -- the profile is shifted up by this much, so the
                closing speed v_f is reached at that height and held to contact, m.
            deck_accel_noise: the observer's white deck acceleration (sqrt intensity), > 0.

        Raises:
            ConfigError: an option is out of its range, ``q_height`` and ``q_rate`` are both
                0, ``reference`` is unknown, or an option is not one of the controller's.
        """
        p = self._prefix
        self.q_h = options.number(f"{p}.q_height", q_height, ge=0.0)
        self.q_v = options.number(f"{p}.q_rate", q_rate, ge=0.0)
        self.r = options.number(f"{p}.r_thrust", r_thrust, gt=0.0)
        if self.q_h == 0.0 and self.q_v == 0.0:
            raise ConfigError(f"{p}.q_height and {p}.q_rate must not both be 0, got 0 and 0")
        self.reference = options.choice(f"{p}.reference", reference, ("trajectory", "field"))
        self.flare_m = options.number(f"{p}.flare_height_m", flare_height_m, ge=0.0, le=1.0)
        self.estimator = self._make_estimator(deck_accel_noise, estimator_options)

    def _make_estimator(self, deck_accel_noise: float, extra: dict):
        options.reject_unknown(self._prefix, extra, LQR_OPTIONS)
        q = options.number(f"{self._prefix}.deck_accel_noise", deck_accel_noise, gt=0.0)
        return SteadyStateObserver(deck_accel_noise=q)

    def reset(self, spec: EpisodeSpec) -> None:
        """Start an episode: the gain for ``spec``'s plant, a fresh observer and descent.

        Args:
            spec: The episode's spec.
        """
        self._spec = spec
        self.k = tracking_gain(spec.plant, spec.dt_s, self.q_h, self.q_v, self.r)
        self.estimator.reset(spec)
        self._descent = Descent(spec.reference)
        self._u0, self._cv = spec.plant.hover_thrust(0.0), spec.plant.c_v
        self._started = False

    def act(self, obs: Observation) -> float:
        """The thrust command for ``obs`` (the first call anchors the descent at its height).

        Args:
            obs: The measurements at this instant.

        Returns:
            U, thrust per nominal mass, m/s^2, clipped to [u_min, u_max].
        """
        if not self._started:
            self._descent.start(obs.height_m)
            self._started = True
        h, v, z_rate, u_a, d, a_w = self._estimate(obs)
        if self.reference == "trajectory":
            h_ref, v_ref, a_ref = self._descent.at(obs.t_s)
        else:
            h_ref = h
            v_ref, a_ref = self._descent.field(obs.t_s, h - self.flare_m)
        u_ff = self._u0 + self._cv * z_rate + a_ref + a_w - d
        k = self.k
        u = u_ff - k[0] * (h - h_ref) - k[1] * (v - v_ref)
        if k.size == 3:
            u -= k[2] * (u_a - u_ff)
        u = min(max(float(u), self._spec.u_min_mps2), self._spec.u_max_mps2)
        self.estimator.record(u)
        return u

    def _estimate(self, obs: Observation) -> tuple[float, ...]:
        """(h, h', z', U_a, d, deck acceleration fed forward) now."""
        x = self.estimator.update(obs)
        i = self.estimator.i_zw
        u_a = x[2] if i == 4 else 0.0
        return x[0] - x[i], x[1] - x[i + 1], x[1], u_a, x[i - 1], 0.0

    # -- batched path (dockbench.batch.run_batch) ------------------------------------------
    def reset_batch(self, specs: list[EpisodeSpec]) -> None:
        """Forget every episode; ``specs[e]`` is episode e of the coming ``act_batch`` calls.

        Args:
            specs: One spec per episode.

        Raises:
            ValueError: the specs' gains differ in size, or the specs differ in thrust limits
                or reference (``run_batch`` then runs them as batches of one).
        """
        from .batched import BatchDescent, shared

        n = len(specs)
        gains = [tracking_gain(s.plant, s.dt_s, self.q_h, self.q_v, self.r) for s in specs]
        if len({k.size for k in gains}) != 1:
            raise ValueError("a batch needs one error-state dimension for all episodes")
        self._bk = np.array(gains).T.copy()  # (error states, episodes)
        self._blim = (shared(specs, "u_min_mps2"), shared(specs, "u_max_mps2"))
        self._bdescent = BatchDescent(shared(specs, "reference"), n)
        self._bu0 = np.array([s.plant.hover_thrust(0.0) for s in specs])
        self._bcv = np.array([s.plant.c_v for s in specs])
        self._bestimator = self._make_batch_estimator(specs)

    def _make_batch_estimator(self, specs):
        from .batched import BatchSteadyStateObserver

        return BatchSteadyStateObserver(self.estimator, specs)

    def act_batch(self, obs) -> np.ndarray:
        """:meth:`act` for every row of a ``BatchObservation`` (elementwise, row-independent).

        Args:
            obs: The measurements of the running episodes (``obs.index`` names them).

        Returns:
            U per row, m/s^2, clipped to [u_min, u_max], shape (rows,).
        """
        e = obs.index
        if not self._bdescent.started:
            h0 = np.zeros(self._bu0.size)
            h0[e] = obs.height_m
            self._bdescent.start(h0)
        h, v, z_rate, u_a, d, a_w = self._estimate_batch(obs)
        if self.reference == "trajectory":
            h_ref, v_ref, a_ref = self._bdescent.at(obs.t_s, e)
        else:
            h_ref = h
            v_ref, a_ref = self._bdescent.field(obs.t_s, h - self.flare_m)
        u_ff = self._bu0[e] + self._bcv[e] * z_rate + a_ref + a_w - d
        k = self._bk
        u = u_ff - k[0][e] * (h - h_ref) - k[1][e] * (v - v_ref)
        if k.shape[0] == 3:
            u -= k[2][e] * (u_a - u_ff)
        u = np.minimum(np.maximum(u, self._blim[0]), self._blim[1])
        self._bestimator.record(e, u)
        return u

    def _estimate_batch(self, obs) -> tuple[np.ndarray, ...]:
        """:meth:`_estimate` per row: (h, h', z', U_a, d, deck acceleration fed forward)."""
        y = np.stack([obs.height_m, obs.altitude_m, obs.velocity_mps], axis=1)
        x = self._bestimator.update(obs.step, obs.index, y)
        i = self._bestimator.i_zw
        u_a = x[:, 2] if i == 4 else 0.0
        return x[:, 0] - x[:, i], x[:, 1] - x[:, i + 1], x[:, 1], u_a, x[:, i - 1], 0.0
