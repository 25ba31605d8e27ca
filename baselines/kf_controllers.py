"""``kf-lqr`` and ``kf-mpc``: the LQR and the MPC on the Kalman deck predictor.

Owns: :class:`KFLQRController` and :class:`KFMPCController`. Both estimate the UAV and the
deck with :class:`~dockbench.baselines.kalman.KalmanDeckPredictor` (filterpy; the deck as an
oscillator bank at the nominal sea state's peak frequency -- the filter is told Hs and Tp).
Does not own the filter, the LQR design (``lqr.tracking_gain``) or the QP (``qp``).
"""

from __future__ import annotations

import numpy as np

from dockbench.controller import EpisodeSpec, Observation
from dockbench.errors import ConfigError

from . import options
from .kalman import KalmanDeckPredictor
from .lqr import tracking_gain
from .models import Descent
from .mpc import MPC_OPTIONS, MPCController

__all__ = ["KFLQRController", "KFMPCController"]

_KF_OPTIONS = ("deck_model", "ratios", "damping", "weights", "deck_accel_noise", "own_accel_noise",
               "bias_noise")


_LQR_OPTIONS = ("q_height", "q_rate", "r_thrust", "accel_feedforward", "reference")


def _predictor(prefix: str, kf_options: dict, own_options: tuple[str, ...]) -> KalmanDeckPredictor:
    options.reject_unknown(prefix, {k: v for k, v in kf_options.items() if k not in _KF_OPTIONS},
                           sorted({*own_options, *_KF_OPTIONS}))
    return KalmanDeckPredictor(prefix=prefix, **kf_options)


class KFLQRController:
    """DLQR tracking the descent relative to the Kalman-estimated deck.

    Law (as ``lqr``, with the filter's estimates)::

        U = U_ff - K [h - h_ref, h' - h_ref', U_a - U_ff]
        U_ff = U_0 + c_v z' + h_ref'' + f_a z_w'' - d

    h, h' = z - z_w, z' - z_w' from the joint filter, z_w'' its expected deck acceleration
    (fed forward with weight f_a, ``accel_feedforward``), d its estimate of the unknown
    acceleration (mass/drag error). K from ``control.dlqr`` on the exact ZOH error model.
    """

    name = "kf-lqr"

    def __init__(self, *, q_height: float = 400.0, q_rate: float = 40.0, r_thrust: float = 1.0,
                 accel_feedforward: float = 1.0, reference: str = "trajectory", **kf_options):
        """Args: LQR weights as ``lqr``; ``accel_feedforward`` in [0, 1]; ``reference``
        "trajectory" or "field"; the rest go to :class:`KalmanDeckPredictor`."""
        p = "kf-lqr"
        self.q_h = options.number(f"{p}.q_height", q_height, ge=0.0)
        self.q_v = options.number(f"{p}.q_rate", q_rate, ge=0.0)
        self.r = options.number(f"{p}.r_thrust", r_thrust, gt=0.0)
        if self.q_h == 0.0 and self.q_v == 0.0:
            raise ConfigError(f"{p}.q_height and {p}.q_rate must not both be 0, got 0 and 0")
        self.f_a = options.number(f"{p}.accel_feedforward", accel_feedforward, ge=0.0, le=1.0)
        self.reference = options.choice(f"{p}.reference", reference, ("trajectory", "field"))
        self.predictor = _predictor(p, kf_options, _LQR_OPTIONS)

    def reset(self, spec: EpisodeSpec) -> None:
        self._spec = spec
        self.k = tracking_gain(spec.plant, spec.dt_s, self.q_h, self.q_v, self.r)
        self.predictor.reset(spec)
        self._descent = Descent(spec.reference)
        self._u0, self._cv = spec.plant.hover_thrust(0.0), spec.plant.c_v
        self._started = False

    def act(self, obs: Observation) -> float:
        if not self._started:
            self._descent.start(obs.height_m)
            self._started = True
        pr = self.predictor
        x = pr.update(obs)
        h, v = pr.relative()
        a_w = pr.deck_now()[2]
        if self.reference == "trajectory":
            h_ref, v_ref, a_ref = self._descent.at(obs.t_s)
        else:
            h_ref = h
            v_ref, a_ref = self._descent.field(obs.t_s, h)
        u_ff = self._u0 + self._cv * x[1] + a_ref + self.f_a * a_w - x[pr.i_zw - 1]
        k = self.k
        u = u_ff - k[0] * (h - h_ref) - k[1] * (v - v_ref)
        if k.size == 3:
            u -= k[2] * (x[2] - u_ff)
        u = min(max(float(u), self._spec.u_min_mps2), self._spec.u_max_mps2)
        pr.record(u)
        return u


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

    def _make_estimator(self, deck_accel_noise: float, extra: dict):
        return _predictor(self._prefix, dict(extra, deck_accel_noise=deck_accel_noise), MPC_OPTIONS)

    def _state_and_forecast(self, obs: Observation):
        pr = self.estimator
        x = pr.update(obs)
        fc = pr.forecast(self.horizon)
        zw, vw = fc.position_m[0], fc.velocity_mps[0]
        r0 = np.array([x[0] - zw, x[1] - vw, *x[2:pr.i_zw - 1]])
        return r0, fc.position_m, fc.velocity_mps, fc.acceleration_mps2, float(x[pr.i_zw - 1])
