"""Kalman estimation and forecasting of the deck: :class:`KalmanDeckPredictor`.

Owns: a filterpy ``KalmanFilter`` on the joint UAV + deck model of ``models`` (by default
the deck as a bank of damped oscillators around the nominal spectral peak), its start-up
prior, the latency bridge, and forecasts of the deck's heave and heave rate over a horizon.
Does not own the models (``models``) or what a controller does with the forecast
(``kf_controllers``). Its forecast skill against persistence and constant-velocity
forecasts is measured by ``benchmarks/deck_prediction.py``.

Why a joint filter. The sensors are the altimeter y_h = z - z_w, the altitude y_z = z and
the own velocity y_v = z' (each with nominal noise, L periods old). The deck is only seen
through y_z - y_h, whose noise is correlated with y_z's; filtering UAV and deck together
weighs that correctly and lets the UAV's known dynamics (the commands are known) pin z, so
the deck's heave is effectively measured with the altimeter's 2 cm.

Why oscillators. Sea-state heave is narrow-band: a damped oscillator driven by white
noise, x'' + 2 zeta w x' + w^2 x = q w(t), has a spectrum peaked at w, and a few of them at
ratios r_i of the peak frequency w_p shape a JONSWAP-like spectrum (Triantafyllou, Bodson &
Athans, IEEE J. Oceanic Eng. OE-8, 1983, model the sea as such a shaping filter; Reis et al.,
Ocean Eng. 277, 2023, estimate heave with a bank of harmonic oscillators). Such a model knows
that the deck's rate and acceleration follow its heave, which a kinematic (constant-velocity)
model cannot: it is what makes the rate estimate good under 2 cm altimeter noise.

Defaults: 12 oscillators log-spaced over (0.7 .. 4) w_p -- the synthesized records span
0.5-4 f_p -- with damping zeta = 0.013 (each oscillator's half-power band about a seventh of
the spacing to its neighbour) and variance shares fitted to the nominal JONSWAP rate
spectrum (``models.oscillator_bank(weights="fit")``). Chosen on the training split by
``benchmarks/deck_prediction.py --compare-banks``: against the prototype's 4-oscillator bank
(0.7, 1, 1.5, 2.2) w_p, zeta 0.2, equal shares, the deck-rate error after 5 s of data falls
from 0.13-0.14 to 0.07 m/s at Hs 3.25 m -- within ~10 % of the linear-MMSE bound computed from
the exact autocovariance (0.066 m/s with 5 s of 20 Hz data at 2 cm noise). The filter is
*told* Hs, Tp and gamma -- the condition's nominal sea state, what a wave forecast gives
(EpisodeSpec.hs_m, tp_s, gamma) -- it does not estimate them. In this simulator the nominal
sea state is the true one; a lightly damped bank is less forgiving of a wrong Tp than the
prototype's zeta = 0.2 (which tolerated +-25 %), so pass ``damping=0.2, weights="band"`` when
the peak period is uncertain.

Cost: filterpy's predict + update on 28 states and 3 measurements, ~50-60 us per step.
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import KalmanFilter

from dockbench.controller import EpisodeSpec, Observation

from . import options
from .models import (
    DEFAULT_RATIOS,
    CommandHistory,
    DeckModel,
    JointModel,
    constant_velocity_deck,
    joint_model,
    oscillator_bank,
)

__all__ = ["KalmanDeckPredictor", "DeckForecast"]


class DeckForecast:
    """Deck heave, rate and acceleration at now + k dt, k = 0..steps (arrays of steps + 1)."""

    __slots__ = ("position_m", "velocity_mps", "acceleration_mps2")

    def __init__(self, position_m: np.ndarray, velocity_mps: np.ndarray, acceleration_mps2: np.ndarray):
        self.position_m, self.velocity_mps, self.acceleration_mps2 = position_m, velocity_mps, acceleration_mps2


class KalmanDeckPredictor:
    """Joint UAV + deck Kalman filter (filterpy) that forecasts the deck over a horizon."""

    def __init__(self, *, deck_model: str = "oscillators",
                 ratios: tuple[float, ...] = DEFAULT_RATIOS, damping: float = 0.013,
                 weights: str = "fit", deck_accel_noise: float = 0.3,
                 own_accel_noise: float = 0.05, bias_noise: float = 0.03, prefix: str = "kalman"):
        """Args:
            deck_model: "oscillators" (default) or "constant-velocity" (no wave model).
            ratios: oscillator frequencies / nominal peak frequency, each > 0.
            damping: oscillator damping ratio zeta, in (0, 2].
            weights: "fit" (the bank's rate spectrum fitted to JONSWAP), "band" (each
                oscillator the JONSWAP variance of its band) or "equal" shares.
            deck_accel_noise: constant-velocity model's white acceleration (sqrt intensity).
            own_accel_noise: unmodelled UAV acceleration (sqrt intensity), m/s^2/sqrt(Hz).
            bias_noise: random walk of the unknown acceleration d (sqrt intensity), m/s^3/sqrt(Hz).
            prefix: owner shown in error messages (e.g. "kf-mpc").
        """
        p = prefix
        self.deck_model = options.choice(f"{p}.deck_model", deck_model, ("oscillators", "constant-velocity"))
        self.ratios = options.number_tuple(f"{p}.ratios", ratios, gt=0.0)
        self.damping = options.number(f"{p}.damping", damping, gt=0.0, le=2.0)
        self.weights = options.choice(f"{p}.weights", weights, ("fit", "band", "equal"))
        self.deck_accel_noise = options.number(f"{p}.deck_accel_noise", deck_accel_noise, gt=0.0)
        self.own_accel_noise = options.number(f"{p}.own_accel_noise", own_accel_noise, ge=0.0)
        self.bias_noise = options.number(f"{p}.bias_noise", bias_noise, ge=0.0)
        self.history = CommandHistory()
        self._models: dict[tuple, JointModel] = {}
        self._forecasters: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    # -- model -----------------------------------------------------------------------------
    def _deck(self, spec: EpisodeSpec) -> DeckModel:
        if self.deck_model == "constant-velocity":
            return constant_velocity_deck(self.deck_accel_noise, spec.hs_m / 4.0, spec.hs_m / spec.tp_s)
        return oscillator_bank(spec.hs_m, spec.tp_s, spec.gamma, self.ratios, self.damping, self.weights)

    def _model(self, spec: EpisodeSpec) -> JointModel:
        sigmas = (spec.height_noise_m, spec.altitude_noise_m, spec.velocity_noise_mps)
        key = (spec.plant, spec.dt_s, sigmas, spec.hs_m, spec.tp_s, spec.gamma)
        if key not in self._models:
            self._models[key] = joint_model(
                spec.plant, spec.dt_s, self._deck(spec), sigmas=sigmas,
                own_accel_noise=self.own_accel_noise, bias_noise=self.bias_noise, bias_sigma0=0.5)
        return self._models[key]

    # -- episode ---------------------------------------------------------------------------
    def reset(self, spec: EpisodeSpec) -> None:
        """Forget the episode: a fresh filter on the spec's nominal model and sea state."""
        self.model = m = self._model(spec)
        self.latency = spec.latency_steps
        self.u0 = spec.plant.hover_thrust(0.0)
        self.dt_s = spec.dt_s
        self.history.clear()
        self.kf = KalmanFilter(dim_x=m.n, dim_z=3, dim_u=2)
        self.kf.F, self.kf.B, self.kf.Q = m.f, m.b, m.q
        self.kf.H, self.kf.R = m.h, m.r
        self.m = -1              # step index the filter's estimate refers to; -1 = no data yet
        self.now = np.zeros(m.n)
        self.i_zw = m.n_own      # deck states start here
        self.deck_rows = (m.deck.pos, m.deck.vel, m.deck.acc)
        self._u = np.array([[0.0], [1.0]])

    def update(self, obs: Observation) -> np.ndarray:
        """Fold in ``obs`` (measured L periods ago); return the joint state carried to now."""
        y = np.array([obs.height_m, obs.altitude_m, obs.velocity_mps])
        kf, hist = self.kf, self.history
        m = max(obs.step - self.latency, 0)
        if self.m < 0:
            x0, p0 = self.model.prior(y, self.u0)
            kf.x, kf.P = x0.reshape(-1, 1), p0.copy()
            self.m = 0
        while self.m < m:
            self._u[0, 0] = hist.u[self.m]
            kf.predict(u=self._u)
            self.m += 1
        kf.update(y)
        self.now = hist.replay(kf.x[:, 0], self.model.f, self.model.b, m)
        return self.now

    def record(self, u: float) -> None:
        """Remember the (clipped) command just sent: it drives the model's prediction."""
        self.history.append(u)

    # -- what controllers read ---------------------------------------------------------------
    def relative(self) -> tuple[float, float]:
        """(h, h') now: height above the deck and closing rate (negative = closing)."""
        x, i = self.now, self.i_zw
        pos, vel, _ = self.deck_rows
        xw = x[i:]
        return float(x[0] - pos @ xw), float(x[1] - vel @ xw)

    def deck_now(self) -> tuple[float, float, float]:
        """The deck's (heave, rate, expected acceleration) now."""
        xw = self.now[self.i_zw:]
        pos, vel, acc = self.deck_rows
        return float(pos @ xw), float(vel @ xw), float(acc @ xw)

    def forecast(self, steps: int) -> DeckForecast:
        """The deck at now + k dt for k = 0..steps (the noise-free model forecast)."""
        mp, mv, ma = self._forecaster(steps)
        xw = self.now[self.i_zw:]
        return DeckForecast(mp @ xw, mv @ xw, ma @ xw)

    def _forecaster(self, steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        key = (id(self.model), steps)
        if key not in self._forecasters:
            fw = self.model.f[self.i_zw:, self.i_zw:]  # the deck is autonomous: its block
            pos, vel, acc = self.deck_rows
            rows_p, rows_v, rows_a = [], [], []
            power = np.eye(fw.shape[0])
            for _ in range(steps + 1):
                rows_p.append(pos @ power)
                rows_v.append(vel @ power)
                rows_a.append(acc @ power)
                power = fw @ power
            self._forecasters[key] = (np.array(rows_p), np.array(rows_v), np.array(rows_a))
        return self._forecasters[key]
