"""``kf-lqr`` and ``kf-mpc``: the LQR and the MPC on the Kalman deck predictor.

Owns: :class:`KFLQRController` and :class:`KFMPCController` -- ``lqr`` and ``mpc`` with
their kinematic observer replaced by :class:`~dockbench.baselines.kalman.KalmanDeckPredictor`
(filterpy; the deck as a 12-oscillator bank fitted to the nominal JONSWAP spectrum: the
filter is *told* the condition's Hs, Tp and gamma, as a wave forecast would give them; it is
not told the wave phases and does not estimate Tp). Does not own the filter, the LQR design
(``lqr``) or the QP (``qp``).

Nominal information used: the nominal plant (mass, drag, actuator lag), the thrust limits,
the sensor noise sigmas and latency (as the filter's R and the latency bridge), the nominal
sea state, and the suite's descent reference. Never the true mass/drag draw or the deck.

What the Kalman deck buys (training split, offshore suite): the deck-rate error at touchdown
falls from ~0.15 m/s (``lqr``'s constant-velocity observer) to 0.045-0.07 m/s, within ~10 %
of the linear-MMSE bound for 5 s of 2 cm altimeter data (``benchmarks/deck_prediction.py``);
success goes from ~90-95 % to 100 % at every sea state and p95 |impact| from ~0.5 to ~0.35
m/s. That estimation error, not the control law, now sets the spread: kf-lqr and kf-mpc land
within noise of each other (their training p95s differ by < 0.01 m/s), and the privileged
oracle, which has no deck error, reaches p95 ~0.25 m/s with the same own-state noise.

Tuning (both): the reference re-anchored at the estimated height every step ("field": the
UAV follows the reference's velocity field instead of catching up with a schedule) with a
flare -- the profile shifted up by 5 cm (kf-mpc) / 10 cm (kf-lqr), so v_f is reached there
and held to contact. Chosen by ``benchmarks/tune_baselines.py`` on training scenarios; the
weights themselves matter little (all grid points within ~0.02 m/s of p95).
"""

from __future__ import annotations

import numpy as np

from dockbench.controller import Observation

from . import options
from .kalman import KalmanDeckPredictor
from .lqr import LQR_OPTIONS, LQRController
from .mpc import MPC_OPTIONS, MPCController

__all__ = ["KFLQRController", "KFMPCController"]

_KF_OPTIONS = ("deck_model", "ratios", "damping", "weights", "deck_accel_noise", "own_accel_noise",
               "bias_noise")


def _predictor(prefix: str, kf_options: dict, own_options: tuple[str, ...]) -> KalmanDeckPredictor:
    options.reject_unknown(prefix, {k: v for k, v in kf_options.items() if k not in _KF_OPTIONS},
                           sorted({*own_options, *_KF_OPTIONS}))
    return KalmanDeckPredictor(prefix=prefix, **kf_options)


class KFLQRController(LQRController):
    """``lqr`` tracking the descent relative to the Kalman-estimated deck.

    Law (as ``lqr``, with the filter's estimates)::

        U = U_ff - K [h - h_ref, h' - h_ref', U_a - U_ff]
        U_ff = U_0 + c_v z' + h_ref'' + f_a z_w'' - d

    h, h' = z - z_w, z' - z_w' from the joint filter, z_w'' its expected deck acceleration
    (fed forward with weight f_a, ``accel_feedforward``), d its estimate of the unknown
    acceleration (mass/drag error). K from ``control.dlqr`` on the exact ZOH error model.

    Batched path: ``lqr``'s ``reset_batch`` / ``act_batch`` with the filter replaced by
    ``kalman.BatchKalmanDeckPredictor`` -- a hand-written numpy Kalman filter over the batch
    (filterpy has no batch API). Episodes of one sea state share the covariance and gain,
    computed once per step with filterpy's formulas (so the gain is filterpy's, bit for bit);
    the 28 states per episode are propagated and updated with fixed-order sums
    (``batched.OrderedMatrix``), so a row is bit-for-bit the same in any batch and agrees
    with ``act()`` (filterpy, BLAS) to ~1e-12 relative over whole episodes.
    """

    name = "kf-lqr"
    _prefix = "kf-lqr"

    def __init__(self, *, accel_feedforward: float = 1.0, reference: str = "field",
                 flare_height_m: float = 0.1, **options_):
        """Args: ``accel_feedforward`` f_a in [0, 1]; the rest as ``lqr`` and
        :class:`KalmanDeckPredictor`. Tuned defaults (``benchmarks/tune_baselines.py kf-lqr``,
        training split): full deck-acceleration feed-forward, the reference re-anchored at the
        estimated height with a 10 cm flare; the LQR weights as ``lqr``."""
        self.f_a = options.number(f"{self._prefix}.accel_feedforward", accel_feedforward, ge=0.0, le=1.0)
        super().__init__(reference=reference, flare_height_m=flare_height_m, **options_)

    def _make_estimator(self, deck_accel_noise: float, extra: dict):
        return _predictor(self._prefix, dict(extra, deck_accel_noise=deck_accel_noise),
                          (*LQR_OPTIONS, "accel_feedforward"))

    def _estimate(self, obs: Observation) -> tuple[float, ...]:
        pr = self.estimator
        x = pr.update(obs)
        h, v = pr.relative()
        i = pr.i_zw
        u_a = x[2] if i == 4 else 0.0
        return h, v, x[1], u_a, x[i - 1], self.f_a * pr.deck_now()[2]

    # -- batched path (LQRController.reset_batch / act_batch) ---------------------------------
    def _make_batch_estimator(self, specs):
        from .kalman import BatchKalmanDeckPredictor

        return BatchKalmanDeckPredictor(self.estimator, specs)

    def _estimate_batch(self, obs) -> tuple[np.ndarray, ...]:
        """:meth:`_estimate` per row, from the batched Kalman filter."""
        pr = self._bestimator
        y = np.stack([obs.height_m, obs.altitude_m, obs.velocity_mps], axis=1)
        x = pr.update(obs.step, obs.index, y)
        w = pr.deck_now()
        i = pr.i_zw
        u_a = x[:, 2] if i == 4 else 0.0
        return x[:, 0] - w[:, 0], x[:, 1] - w[:, 1], x[:, 1], u_a, x[:, i - 1], self.f_a * w[:, 2]


class KFMPCController(MPCController):
    """``mpc`` with the Kalman forecast of the deck over the horizon.

    The QP's dynamics offsets c_k, its no-penetration floor and its references are all
    relative to the forecast deck w_k = [z_w, z_w'](t + k dt) from the oscillator-bank
    filter; the initial relative state is the filter's [z - z_w, z' - z_w', U_a] carried to
    now, and its unknown-acceleration estimate d is held over the horizon.
    """

    name = "kf-mpc"
    _prefix = "kf-mpc"
    _forecasts = ("kalman",)

    def __init__(self, *, reference: str = "field", flare_height_m: float = 0.05,
                 q_rate: float = 60.0, closing_speed_mps: float | None = 0.13, **options_):
        """Tuned defaults (``benchmarks/tune_baselines.py kf-mpc``, training split): the
        reference re-anchored at the estimated height, a 5 cm flare, q_v = 60; the rest as
        ``mpc`` and :class:`KalmanDeckPredictor`.

        ``closing_speed_mps = 0.13``: aim for 0.13 m/s at contact instead of the suite's
        0.2. The deck-rate estimation error (~0.06 m/s sigma) and a bias towards contact while
        closing faster than estimated put the p95 of |impact| ~0.14 m/s above the aim; on
        training scenarios 100-159 of every offshore sea state (never the evaluation split)
        the worst sea state's p95 went 0.340 -> 0.347 -> 0.337 -> 0.303 m/s for an aim of
        0.20 / 0.17 / 0.15 / 0.13 m/s, with the median time to land 5.6 -> 6.6 s (the issue's
        bound is 7 s). ``closing_speed_mps=None`` restores the suite's v_f."""
        super().__init__(reference=reference, flare_height_m=flare_height_m, q_rate=q_rate,
                         closing_speed_mps=closing_speed_mps, **options_)

    def _make_estimator(self, deck_accel_noise: float, extra: dict):
        return _predictor(self._prefix, dict(extra, deck_accel_noise=deck_accel_noise), MPC_OPTIONS)

    def _state_and_forecast(self, obs: Observation):
        pr = self.estimator
        x = pr.update(obs)
        fc = pr.forecast(self.horizon)
        zw, vw = fc.position_m[0], fc.velocity_mps[0]
        r0 = np.array([x[0] - zw, x[1] - vw, *x[2:pr.i_zw - 1]])
        return r0, fc.position_m, fc.velocity_mps, fc.acceleration_mps2, float(x[pr.i_zw - 1])
