"""Kalman estimation and forecasting of the deck: :class:`KalmanDeckPredictor`.

Owns: a filterpy ``KalmanFilter`` on the joint UAV + deck model of ``models`` (by default
the deck as a bank of damped oscillators around the nominal spectral peak), its start-up
prior, the latency bridge, and forecasts of the deck's heave and heave rate over a horizon;
and the batched counterparts for ``act_batch``: :class:`BatchKalmanFilter` (many filters of
one model in numpy, checked against filterpy) and :class:`BatchKalmanDeckPredictor`.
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
(EpisodeSpec.hs_m, tp_s, gamma) -- and the platform's heave RAO when the suite has one
(EpisodeSpec.rao; the bank then models the deck's spectrum); it does not estimate them. In this simulator the nominal
sea state is the true one; a lightly damped bank is less forgiving of a wrong Tp than the
prototype's zeta = 0.2 (which tolerated +-25 %), so pass ``damping=0.2, weights="band"`` when
the peak period is uncertain.

Cost: filterpy's predict + update on 28 states and 3 measurements, ~50-60 us per step. The
batched filter shares the covariance work among the episodes of a sea state and costs a few
us per episode-step (``benchmarks/bench_batch_controllers.py``).
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import KalmanFilter

from dockbench.controller import EpisodeSpec, Observation
from dockbench.errors import ConfigError

from . import options
from .models import (
    DEFAULT_RATIOS,
    CommandHistory,
    DeckModel,
    JointModel,
    constant_velocity_deck,
    deck_moment_ratios,
    joint_model,
    oscillator_bank,
)

__all__ = ["KalmanDeckPredictor", "DeckForecast"]


class DeckForecast:
    """Deck heave, rate and acceleration at now + k dt, k = 0..steps (arrays of steps + 1).

    Args:
        position_m: Heave, m, shape (steps + 1,).
        velocity_mps: Heave rate, m/s, shape (steps + 1,).
        acceleration_mps2: Heave acceleration, m/s^2, shape (steps + 1,).
    """

    __slots__ = ("position_m", "velocity_mps", "acceleration_mps2")

    def __init__(self, position_m: np.ndarray, velocity_mps: np.ndarray, acceleration_mps2: np.ndarray):
        self.position_m, self.velocity_mps, self.acceleration_mps2 = position_m, velocity_mps, acceleration_mps2


class KalmanDeckPredictor:
    """Joint UAV + deck Kalman filter (filterpy) that forecasts the deck over a horizon.

    For many episodes at once see :class:`BatchKalmanDeckPredictor` (the same model, prior
    and call sequence; the filter in numpy)."""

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

        Raises:
            ConfigError: an option is out of its range or not one of its choices, or
                ``ratios`` is not strictly increasing in (0, 8].
        """
        p = prefix
        self.deck_model = options.choice(f"{p}.deck_model", deck_model, ("oscillators", "constant-velocity"))
        self.ratios = options.number_tuple(f"{p}.ratios", ratios, gt=0.0)
        # the bank is fitted on (0, 8] w_p (the wave band ends at 4 w_p); "band" weighting
        # assigns variance between neighbours, so the order is the frequency order
        if max(self.ratios) > 8.0:
            raise ConfigError(f"{p}.ratios must each be in (0, 8] (multiples of the peak frequency), "
                              f"got {list(ratios)!r}")
        if any(b <= a for a, b in zip(self.ratios, self.ratios[1:])):
            raise ConfigError(f"{p}.ratios must be strictly increasing, got {list(ratios)!r}")
        self.damping = options.number(f"{p}.damping", damping, gt=0.0, le=2.0)
        self.weights = options.choice(f"{p}.weights", weights, ("fit", "band", "equal"))
        self.deck_accel_noise = options.number(f"{p}.deck_accel_noise", deck_accel_noise, gt=0.0)
        self.own_accel_noise = options.number(f"{p}.own_accel_noise", own_accel_noise, ge=0.0)
        self.bias_noise = options.number(f"{p}.bias_noise", bias_noise, ge=0.0)
        self.history = CommandHistory()
        self._models: dict[tuple, JointModel] = {}
        self._forecasters: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._tracks: dict[tuple, _CovarianceTrack] = {}  # the batched path's memoized gains

    # -- model -----------------------------------------------------------------------------
    def _deck(self, spec: EpisodeSpec) -> DeckModel:
        if self.deck_model == "constant-velocity":
            r0, r2 = deck_moment_ratios(spec.hs_m, spec.tp_s, spec.gamma, spec.rao)
            return constant_velocity_deck(self.deck_accel_noise, math.sqrt(r0) * spec.hs_m / 4.0,
                                          math.sqrt(r2) * spec.hs_m / spec.tp_s)
        return oscillator_bank(spec.hs_m, spec.tp_s, spec.gamma, self.ratios, self.damping, self.weights,
                               spec.rao)

    def _model(self, spec: EpisodeSpec) -> JointModel:
        sigmas = (spec.height_noise_m, spec.altitude_noise_m, spec.velocity_noise_mps)
        key = (spec.plant, spec.dt_s, sigmas, spec.hs_m, spec.tp_s, spec.gamma, spec.rao)
        if key not in self._models:
            self._models[key] = joint_model(
                spec.plant, spec.dt_s, self._deck(spec), sigmas=sigmas,
                own_accel_noise=self.own_accel_noise, bias_noise=self.bias_noise, bias_sigma0=0.5)
        return self._models[key]

    # -- episode ---------------------------------------------------------------------------
    def reset(self, spec: EpisodeSpec) -> None:
        """Forget the episode: a fresh filter on the spec's nominal model and sea state.

        Args:
            spec: The episode's spec (nominal plant, sea state, noise levels, latency).
        """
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
        """Fold in ``obs`` (measured L periods ago); return the joint state carried to now.

        Args:
            obs: The measurements; ``obs.step`` is the current step.

        Returns:
            The joint UAV + deck state estimate now, shape (n,).
        """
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
        """Remember the (clipped) command just sent: it drives the model's prediction.

        Args:
            u: The command, m/s^2.
        """
        self.history.append(u)

    # -- what controllers read ---------------------------------------------------------------
    def relative(self) -> tuple[float, float]:
        """(h, h') now: height above the deck and closing rate (negative = closing).

        Returns:
            (h in m, h' in m/s), from the last :meth:`update`.
        """
        x, i = self.now, self.i_zw
        pos, vel, _ = self.deck_rows
        xw = x[i:]
        return float(x[0] - pos @ xw), float(x[1] - vel @ xw)

    def deck_now(self) -> tuple[float, float, float]:
        """The deck's (heave, rate, expected acceleration) now.

        Returns:
            (m, m/s, m/s^2), from the last :meth:`update`.
        """
        xw = self.now[self.i_zw:]
        pos, vel, acc = self.deck_rows
        return float(pos @ xw), float(vel @ xw), float(acc @ xw)

    def forecast(self, steps: int) -> DeckForecast:
        """The deck at now + k dt for k = 0..steps (the noise-free model forecast).

        Args:
            steps: The horizon, in control periods.

        Returns:
            The forecast, arrays of steps + 1 values.
        """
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


# -- the batched path ------------------------------------------------------------------------
class _CovarianceTrack:
    """The data-independent half of a Kalman filter: the gain after each call, memoized.

    P and K never depend on the measurements -- only on (F, Q, H, R), P0 and the sequence of
    predict/update calls -- so filters that start from the same P0 and take the same calls
    share them. The track keeps each call's kind and, for updates, the gain; ``p_end`` is P
    after the last call recorded. The arithmetic is filterpy's, operation for operation, on
    one (n, n) matrix: its result depends on the model and the call number only, never on how
    many filters (episodes) follow the track.
    """

    def __init__(self, f, q, h, r, p0):
        self.f, self.q, self.h, self.r = f, q, h, r
        self.p0 = p0
        self.ops: list[str] = []
        self.gains: list[np.ndarray | None] = []
        self.p_end = p0
        self._eye = np.eye(f.shape[0])

    def predict(self, p: np.ndarray) -> np.ndarray:
        """filterpy ``KalmanFilter.predict``: P = F P F' + Q (alpha = 1)."""
        return 1.0 * np.dot(np.dot(self.f, p), self.f.T) + self.q

    def update(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """filterpy ``KalmanFilter.update``: K = P H' inv(H P H' + R), Joseph-form P."""
        h, r = self.h, self.r
        pht = np.dot(p, h.T)
        s = np.dot(h, pht) + r
        k = np.dot(pht, np.linalg.inv(s))
        i_kh = self._eye - np.dot(k, h)
        return np.dot(np.dot(i_kh, p), i_kh.T) + np.dot(np.dot(k, r), k.T), k

    def step(self, i: int, op: str, p: np.ndarray | None):
        """Call number ``i`` of kind ``op`` ("predict"/"update") from covariance ``p`` (None while
        following the track). Returns (gain or None, own P or None)."""
        if p is None and i < len(self.ops):
            if self.ops[i] == op:
                return self.gains[i], None
            p = self.replay(i)  # a different call sequence: leave the track
        if p is None:  # at the track's end: extend it
            p_new, k = self.update(self.p_end) if op == "update" else (self.predict(self.p_end), None)
            self.ops.append(op)
            self.gains.append(k)
            self.p_end = p_new
            return k, None
        p_new, k = self.update(p) if op == "update" else (self.predict(p), None)
        return k, p_new

    def replay(self, i: int) -> np.ndarray:
        """P after the first ``i`` recorded calls, recomputed from P0 (same arithmetic)."""
        p = self.p0
        for op in self.ops[:i]:
            p = self.update(p)[0] if op == "update" else self.predict(p)
        return p


class BatchKalmanFilter:
    """Many independent linear Kalman filters with one model, stepped together (numpy).

    Hand-written because filterpy has no batch API: its ``KalmanFilter`` is one filter with
    an (n, 1) state, and a loop of them costs filterpy's ~50 us per filter per step. Here the
    filters of one model (F, B, Q, H, R) that start from one P0 and take the same sequence of
    ``predict``/``update`` calls -- the episodes of one sea state in a batch do: every decision
    folds in one measurement at the same step index -- share their covariance and gain,
    because P and K do not depend on the data. They are computed once per call on one
    (n, n) matrix with filterpy's own formulas (Joseph-form update, ``np.linalg.inv`` of S),
    so the gain is filterpy's, and memoized across batches (:class:`_CovarianceTrack`). Only
    the states are per row, stored as ``x`` (filters, n):

        predict:  x = F x + (b0 u + b1)          (B [u, 1], u per row)
        update:   x = x + K (y - H x)

    with the products in a fixed order that does not depend on the number of rows
    (``batched.OrderedMatrix`` for F and H, ``batched.dense_apply`` for K), so a filter's
    state is bit-for-bit the same in a batch of one or of thousands. Against filterpy on the
    same measurements the states agree to ~1e-12 relative (a different summation order than
    BLAS gemv); ``tests/test_baselines_batch.py`` checks both.

    ``rows`` (positions in ``x``) lets a subset step -- the filters that are still running;
    all rows that step must be in the same place of the call sequence (lockstep).
    """

    def __init__(self, f: np.ndarray, b: np.ndarray, q: np.ndarray, h: np.ndarray, r: np.ndarray,
                 track: _CovarianceTrack | None = None):
        from .batched import OrderedMatrix

        self.f, self.b, self.q, self.h, self.r = f, np.asarray(b), q, h, r
        self._f, self._h = OrderedMatrix(f), OrderedMatrix(h)
        self._track = track
        self.x = np.zeros((0, f.shape[0]))

    def reset(self, x0: np.ndarray, p0: np.ndarray) -> None:
        """States x0 (filters, n) and the shared prior covariance P0."""
        self.x = np.array(x0, dtype=float)
        t = self._track
        if t is None or t.p0.shape != p0.shape or not np.array_equal(t.p0, p0):
            t = self._track = _CovarianceTrack(self.f, self.q, self.h, self.r, np.array(p0, dtype=float))
        self._i, self._p, self.K = 0, None, None

    @property
    def P(self) -> np.ndarray:
        """The covariance every filter shares now."""
        return self._p if self._p is not None else (
            self._track.p_end if self._i == len(self._track.ops) else self._track.replay(self._i))

    def _call(self, op: str):
        k, p = self._track.step(self._i, op, self._p)
        self._p = p
        self._i += 1
        return k

    def predict(self, u: np.ndarray, rows=None) -> None:
        """x = F x + B [u, 1] for the rows (u: one command per row)."""
        rows = slice(None) if rows is None else rows
        self._call("predict")
        b = self.b
        self.x[rows] = self._f(self.x[rows]) + (b[:, 0] * np.asarray(u, dtype=float)[:, None] + b[:, 1])

    def update(self, y: np.ndarray, rows=None) -> None:
        """x = x + K (y - H x) for the rows (y: (rows, measurements))."""
        rows = slice(None) if rows is None else rows
        self.K = k = self._call("update")
        self.x[rows] = self._h.correct(self.x[rows], y, k)  # x + dense_apply(k, y - H x), compiled


class BatchKalmanDeckPredictor:
    """:class:`KalmanDeckPredictor`'s ``update``/``relative``/``deck_now`` for a batch.

    Episodes are grouped by their joint model (one per condition: the bank depends on the
    nominal Hs, Tp, gamma); each group is one :class:`BatchKalmanFilter` with the scalar
    predictor's model and prior, its covariance track kept on the scalar predictor so later
    batches reuse it. Per decision, as ``KalmanDeckPredictor.update``: the prior at the first
    measurement, a predict per instant the sensors moved on (with that instant's command),
    one update, and the latency bridge to now; then the deck's heave, rate and expected
    acceleration rows applied in a fixed order (``batched.OrderedMatrix``).
    """

    def __init__(self, predictor: KalmanDeckPredictor, specs):
        from .batched import BatchCommands, Groups, OrderedMatrix, shared

        tracks = predictor._tracks
        keys, models = [], {}
        for spec in specs:
            m = predictor._model(spec)
            keys.append(id(m))
            models[id(m)] = m
        self.groups = Groups(keys)
        self.latency = shared(specs, "latency_steps")
        self.u0 = np.array([s.plant.hover_thrust(0.0) for s in specs])
        self.models = [models[k] for k in self.groups.keys]
        if len({(m.n, m.n_own) for m in self.models}) != 1:
            raise ValueError("a batch needs one Kalman state dimension for all episodes")
        m0 = self.models[0]
        self.n, self.i_zw = m0.n, m0.n_own
        self.filters, self.f, self.deck_rows = [], [], []
        for m, members in zip(self.models, self.groups.members):
            key = (id(m), self.latency)
            kf = BatchKalmanFilter(m.f, m.b, m.q, m.h, m.r, tracks.get(key))
            _, p0 = m.prior(np.zeros(3), 0.0)
            kf.reset(np.zeros((members.size, m.n)), p0)
            tracks[key] = kf._track
            self.filters.append(kf)
            self.f.append(kf._f)
            self.deck_rows.append(OrderedMatrix(np.array([m.deck.pos, m.deck.vel, m.deck.acc])))
        self.history = BatchCommands(len(specs))
        self.m = -1

    def update(self, step: int, index: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Fold in y (rows, 3) of episodes ``index``; return the joint states carried to now
        and remember them for :meth:`relative` / :meth:`deck_now`."""
        first = self.m < 0
        m = max(step - self.latency, 0)
        now = np.empty((index.size, self.n))
        self._rows = self.groups.rows(index)
        for g, rows, loc in self._rows:
            kf, mdl = self.filters[g], self.models[g]
            if first:
                x0 = np.zeros((len(loc), self.n))
                x0[:, 0], x0[:, 1] = y[rows, 1], y[rows, 2]
                if mdl.n_own == 4:
                    x0[:, 2] = self.u0[index[rows]]
                kf.x[loc] = x0
            e = index[rows]
            for j in range(max(self.m, 0), m):
                kf.predict(self.history.u[j][e], loc)
            kf.update(y[rows], loc)
            now[rows] = self.history.replay(kf.x[loc], self.f[g], mdl.b, m, e)
        self.m = m
        self.history.forget_before(m)
        self.now = now
        return now

    def record(self, index: np.ndarray, u: np.ndarray) -> None:
        self.history.append(index, u)

    def deck_now(self) -> np.ndarray:
        """(rows, 3): the deck's heave, rate and expected acceleration now."""
        xw = self.now[:, self.i_zw:]
        out = np.empty((xw.shape[0], 3))
        for g, rows, _ in self._rows:
            out[rows] = self.deck_rows[g](xw[rows])
        return out

    def relative(self) -> tuple[np.ndarray, np.ndarray]:
        """(h, h') now per row: height above the deck and closing rate."""
        w = self.deck_now()
        return self.now[:, 0] - w[:, 0], self.now[:, 1] - w[:, 1]
