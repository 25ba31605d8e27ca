"""The nominal models the baselines design and estimate on, and the descent they track.

Owns: the UAV's nominal model augmented with an unknown-acceleration state, two linear
stochastic deck models (a kinematic constant-velocity one and a bank of damped oscillators
around the spectral peak), the joint UAV + deck model the estimators filter on -- all
discretized exactly at the control period -- the bridging of sensor latency by replaying
the commands sent since the measured instant (:class:`CommandHistory`) and the descent
reference as a controller sees it (:class:`Descent`). Does not own: the true plant
(``dockbench.dynamics``), the filters (``observers``, ``kalman``) or control laws.

UAV (inertial, up positive), x_u = [z, z', (U_a,) d]::

    z'' = U_a - g - c_v z' + d + w_v,   U_a' = (U - U_a) / tau,   d' = w_d

U_a exists when the nominal plant has actuator lag tau. ``d`` collects what the nominal
model cannot know: the hidden mass draw makes the thrust gain b = m_nom/m_true, so
d ~ (b - 1) U_a ~ +-0.5 m/s^2 at +-5 % mass, plus the drag error (+-20 % of c_v z').

Deck, x_w, with z_w = c' x_w:

* ``constant-velocity``: x_w = [z_w, z_w'], z_w'' = white noise -- no wave model at all,
  what an alpha-beta filter assumes.
* ``oscillators``: z_w = sum_i x_i with x_i'' + 2 zeta w_i x_i' + w_i^2 x_i = q_i w_i(t),
  frequencies w_i = r_i w_p around the nominal peak w_p = 2 pi / Tp. A white-noise-driven
  oscillator has variance q^2 / (4 zeta w^3), so q_i = sqrt(4 zeta w_i^3 m0_i) gives it the
  share m0_i of the nominal heave variance m0 = (Hs/4)^2 (``weights="fit"``, the default:
  non-negative least squares of the bank's spectrum to the JONSWAP rate spectrum;
  ``"band"``: the JONSWAP variance of each oscillator's band; ``"equal"``: m0/n each). This
  is the nominal sea state a wave forecast gives (EpisodeSpec.hs_m, tp_s, gamma): the
  filters are *told* Tp and Hs; they do not estimate them. On a floating platform with a
  heave RAO (``EpisodeSpec.rao``) the deck's spectrum is |H(w)|^2 S(w): the bank is fitted
  to it and m0 is its variance.

Sensors (the measured instant m, L periods old): y = [z - z_w, z, z'] + noise with the
nominal sigmas. Because every model is linear with U held over a step, the joint state
obeys x+ = F x + B [U, 1] + noise exactly (the matrix exponential of the augmented matrix;
van Loan's method for the noise covariance).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.linalg

from dockbench.dynamics import PlantParams, discretize
from dockbench.reference import DescentReference, ReferenceConfig, soft_start

__all__ = ["augmented_model", "discretize", "DiscreteModel", "discrete_model", "DeckModel",
           "constant_velocity_deck", "oscillator_bank", "JointModel", "joint_model",
           "CommandHistory", "Descent"]


def augmented_model(plant: PlantParams) -> tuple[np.ndarray, np.ndarray]:
    """Continuous (A, B) of x' = A x + B [U, 1] for x = [z, z', (U_a,) d].

    Args:
        plant: The nominal plant.

    Returns:
        (A, B): shapes (n, n) and (n, 2), n = 3, or 4 with actuator lag.
    """
    a0, b0 = plant.continuous()
    n = a0.shape[0]
    a = np.zeros((n + 1, n + 1))
    a[:n, :n] = a0
    a[1, n] = 1.0  # the unknown acceleration enters the velocity equation
    b = np.zeros((n + 1, 2))
    b[:n] = b0
    return a, b


def van_loan(a: np.ndarray, g: np.ndarray, dt_s: float) -> np.ndarray:
    """Q = integral_0^dt e^(A s) G G' e^(A' s) ds (van Loan 1978; as filterpy's helper)."""
    n = a.shape[0]
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n], m[:n, n:], m[n:, n:] = -a * dt_s, g @ g.T * dt_s, a.T * dt_s
    e = scipy.linalg.expm(m)
    phi = e[n:, n:].T
    q = phi @ e[:n, n:]
    return 0.5 * (q + q.T)


def _readonly(*arrays: np.ndarray) -> None:
    for arr in arrays:
        arr.setflags(write=False)


@dataclass(frozen=True)
class DiscreteModel:
    """The augmented UAV model at one control period (arrays are read-only)."""

    phi: np.ndarray
    """(n, n) state transition."""
    gamma: np.ndarray
    """(n, 2) input matrix for [U, 1] (thrust command, gravity)."""
    dt_s: float
    has_lag: bool

    @property
    def n(self) -> int:
        """Number of states."""
        return self.phi.shape[0]


@lru_cache(maxsize=64)
def discrete_model(plant: PlantParams, dt_s: float) -> DiscreteModel:
    """The cached :class:`DiscreteModel` of ``plant`` (hashable) at ``dt_s``.

    Args:
        plant: The nominal plant.
        dt_s: Control period, s.

    Returns:
        The exact ZOH model, shared between callers (its arrays are read-only).
    """
    phi, gamma = discretize(*augmented_model(plant), dt_s)
    _readonly(phi, gamma)
    return DiscreteModel(phi, gamma, float(dt_s), plant.actuator_tau_s > 0)


@dataclass(frozen=True)
class DeckModel:
    """x_w' = A x_w + G w (unit white w); position/velocity/acceleration are rows of x_w."""

    kind: str
    a: np.ndarray
    g: np.ndarray
    pos: np.ndarray
    """Row c with z_w = c x_w."""
    vel: np.ndarray
    """Row with z_w' = vel x_w."""
    p0: np.ndarray
    """Prior covariance of x_w before any measurement (the stationary one where it exists)."""
    omegas: tuple[float, ...] = ()

    @property
    def n(self) -> int:
        """Number of deck states."""
        return self.a.shape[0]

    @property
    def acc(self) -> np.ndarray:
        """Row with the expected z_w'' = vel A x_w (the noise-free part)."""
        return self.vel @ self.a


@lru_cache(maxsize=64)
def constant_velocity_deck(accel_noise: float, sigma_z_m: float, sigma_v_mps: float) -> DeckModel:
    """[z_w, z_w'] with white acceleration of intensity accel_noise^2 (m^2/s^3).

    Args:
        accel_noise: Square root of the white acceleration's intensity.
        sigma_z_m: Prior standard deviation of the heave, m.
        sigma_v_mps: Prior standard deviation of the heave rate, m/s.

    Returns:
        The two-state deck model.
    """
    a = np.array([[0.0, 1.0], [0.0, 0.0]])
    g = np.array([[0.0], [accel_noise]])
    p0 = np.diag([sigma_z_m**2, sigma_v_mps**2])
    return DeckModel("constant-velocity", a, g, np.array([1.0, 0.0]), np.array([0.0, 1.0]), p0)


def _deck_spectrum(hs_m: float, tp_s: float, gamma: float, rao: tuple[float, float] | None
                   ) -> tuple[np.ndarray, np.ndarray, float]:
    """(w, S_deck(w) per rad/s, m0) on the bank's fitting grid: the JONSWAP spectrum, times
    |H|^2 of the heave RAO if there is one. m0 is (Hs/4)^2 without an RAO, else the integral
    of S_deck over the grid (0.05-8 w_p; the records span 0.5-4 w_p)."""
    from dockbench.waves import HeaveRAO, jonswap_spectrum

    wp = 2.0 * math.pi / tp_s
    w = np.linspace(0.05 * wp, 8.0 * wp, 4000)
    s = jonswap_spectrum(w / (2.0 * math.pi), hs_m, tp_s, gamma) / (2.0 * math.pi)  # per rad/s
    if rao is None:
        return w, s, (hs_m / 4.0) ** 2
    s = s * np.abs(HeaveRAO(*rao).response(w / (2.0 * math.pi))) ** 2
    return w, s, float(np.trapezoid(s, w))


def deck_moment_ratios(hs_m: float, tp_s: float, gamma: float, rao: tuple[float, float] | None
                       ) -> tuple[float, float]:
    """The deck's heave and heave-rate variances over the wave surface's, (1, 1) without an RAO."""
    if rao is None:
        return 1.0, 1.0
    w, s, m0 = _deck_spectrum(hs_m, tp_s, gamma, rao)
    _, s_wave, _ = _deck_spectrum(hs_m, tp_s, gamma, None)
    return m0 / (hs_m / 4.0) ** 2, float(np.trapezoid(w * w * s, w) / np.trapezoid(w * w * s_wave, w))


def _band_variances(hs_m: float, tp_s: float, gamma: float, ratios: tuple[float, ...],
                    damping: float, weights: str, rao: tuple[float, float] | None = None) -> np.ndarray:
    """Share of m0 each oscillator carries (``weights``: "equal", "band" or "fit").

    "band": the deck spectrum's variance between the geometric midpoints of neighbouring ratios.
    "fit": non-negative least squares of the bank's spectrum sum_i m0_i psi_i(w) (psi_i the
    unit-variance spectrum of oscillator i) to the deck spectrum S(w), weighted by w^2 -- i.e.
    matching the *heave-rate* spectrum, the quantity a landing controller needs most.
    """
    w, s, m0 = _deck_spectrum(hs_m, tp_s, gamma, rao)
    wp = 2.0 * math.pi / tp_s
    if weights == "equal":
        return np.full(len(ratios), m0 / len(ratios))
    if weights == "band":
        r = np.asarray(ratios)
        edges = np.concatenate([[0.0], np.sqrt(r[:-1] * r[1:]), [np.inf]]) * wp
        var = np.array([np.trapezoid(s * ((w >= lo) & (w < hi)), w)
                        for lo, hi in zip(edges[:-1], edges[1:])])
    else:
        from scipy.optimize import nnls

        cols = []
        for r in ratios:
            wi = r * wp
            psi = 1.0 / np.abs(wi * wi - w * w + 2j * damping * wi * w) ** 2
            cols.append(psi / np.trapezoid(psi, w))
        weight = (w / wp) ** 2
        var, _ = nnls(np.array(cols).T * weight[:, None], s * weight)
    var = np.maximum(var, 1e-9 * m0)  # keep every oscillator observable (P0 > 0)
    return var * (m0 / var.sum())


DEFAULT_RATIOS = tuple(round(float(r), 4) for r in np.geomspace(0.7, 4.0, 12))
"""Twelve oscillators from 0.7 to 4 w_p (the records' band is 0.5-4 f_p), log-spaced."""


@lru_cache(maxsize=64)
def oscillator_bank(hs_m: float, tp_s: float, gamma: float, ratios: tuple[float, ...] = DEFAULT_RATIOS,
                    damping: float = 0.013, weights: str = "fit",
                    rao: tuple[float, float] | None = None) -> DeckModel:
    """Damped oscillators at ratios * w_p sharing the nominal deck heave variance (module doc);
    ``rao`` = (natural period s, damping ratio) of the platform's heave RAO, or None.

    Args:
        hs_m: Nominal significant wave height, m.
        tp_s: Nominal peak period, s.
        gamma: Nominal JONSWAP peak-enhancement factor.
        ratios: Oscillator frequencies over the peak frequency w_p.
        damping: Damping ratio of every oscillator.
        weights: ``"equal"``, ``"band"`` or ``"fit"`` (how the variance is shared).
        rao: See above.

    Returns:
        The deck model, two states (heave, rate) per oscillator.
    """
    wp = 2.0 * math.pi / tp_s
    var = _band_variances(hs_m, tp_s, gamma, ratios, damping, weights, rao)
    n = 2 * len(ratios)
    a, g, p0 = np.zeros((n, n)), np.zeros((n, len(ratios))), np.zeros((n, n))
    for i, (r, v) in enumerate(zip(ratios, var)):
        w = r * wp
        a[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[0.0, 1.0], [-w * w, -2.0 * damping * w]]
        g[2 * i + 1, i] = math.sqrt(4.0 * damping * w**3 * v)
        p0[2 * i, 2 * i], p0[2 * i + 1, 2 * i + 1] = v, w * w * v
    pos, vel = np.zeros(n), np.zeros(n)
    pos[0::2], vel[1::2] = 1.0, 1.0
    return DeckModel("oscillators", a, g, pos, vel, p0, tuple(r * wp for r in ratios))


@dataclass(frozen=True)
class JointModel:
    """UAV + deck, discretized: x+ = F x + B [U, 1] + w, cov(w) = Q; y = H x + v, cov R."""

    f: np.ndarray
    b: np.ndarray
    q: np.ndarray
    h: np.ndarray
    r: np.ndarray
    n_own: int
    """States [z, z', (U_a,) d] come first; the deck's follow."""
    deck: DeckModel
    own_p0: np.ndarray

    @property
    def n(self) -> int:
        """Number of joint states."""
        return self.f.shape[0]

    def prior(self, y: np.ndarray, u0: float) -> tuple[np.ndarray, np.ndarray]:
        """(x0, P0) before the first update: own state near the first measurement, deck
        at its prior, actuator at hover u0.

        Args:
            y: The first measurements [height, altitude, velocity] (m, m, m/s).
            u0: Hover thrust, m/s^2.

        Returns:
            (x0, P0): shapes (n,) and (n, n).
        """
        x0 = np.zeros(self.n)
        x0[0], x0[1] = y[1], y[2]
        if self.n_own == 4:
            x0[2] = u0
        p0 = scipy.linalg.block_diag(self.own_p0, self.deck.p0)
        return x0, p0


def joint_model(plant: PlantParams, dt_s: float, deck: DeckModel, *, sigmas: tuple[float, float, float],
                own_accel_noise: float, bias_noise: float, bias_sigma0: float) -> JointModel:
    """The joint model of the module docstring (sigmas: height, altitude, velocity noise).

    Args:
        plant: The nominal plant.
        dt_s: Control period, s.
        deck: The deck model.
        sigmas: Noise standard deviations of height (m), altitude (m) and velocity (m/s);
            each is floored at 1e-3.
        own_accel_noise: Unmodelled UAV acceleration (sqrt intensity), m/s^2/sqrt(Hz).
        bias_noise: Random walk of the unknown acceleration d (sqrt intensity),
            m/s^3/sqrt(Hz).
        bias_sigma0: Prior standard deviation of d, m/s^2.

    Returns:
        The joint model (its arrays are read-only).
    """
    a_u, b_u = augmented_model(plant)
    nu, nw = a_u.shape[0], deck.n
    a = scipy.linalg.block_diag(a_u, deck.a)
    b = np.vstack([b_u, np.zeros((nw, 2))])
    g = np.zeros((nu + nw, 2 + deck.g.shape[1]))
    g[1, 0], g[nu - 1, 1] = own_accel_noise, bias_noise
    g[nu:, 2:] = deck.g
    f, bd = discretize(a, b, dt_s)
    q = van_loan(a, g, dt_s)
    h = np.zeros((3, nu + nw))
    h[0, 0], h[0, nu:] = 1.0, -deck.pos
    h[1, 0] = 1.0
    h[2, 1] = 1.0
    r = np.diag([max(s, 1e-3) ** 2 for s in sigmas])  # a floor keeps noise-free suites regular
    own_p0 = np.diag([1.0, 1.0] + ([1e-6] if nu == 4 else []) + [bias_sigma0**2])
    _readonly(f, bd, q, h, r, own_p0)
    return JointModel(f, bd, q, h, r, nu, deck, own_p0)


class CommandHistory:
    """The commands applied so far, to bridge sensor latency with the nominal model.

    At decision k the sensors report the instant m = max(k - L, 0); an estimator filters up
    to m and :meth:`replay` carries its estimate to k with the commands U_m .. U_(k-1).
    """

    def __init__(self) -> None:
        self.u: list[float] = []

    def clear(self) -> None:
        """Forget every command (a new episode)."""
        self.u.clear()

    def append(self, u: float) -> None:
        """Remember the command just sent.

        Args:
            u: The command, m/s^2.
        """
        self.u.append(u)

    def replay(self, x: np.ndarray, f: np.ndarray, b: np.ndarray, start: int) -> np.ndarray:
        """x carried from step ``start`` to now through the commands sent since then.

        Args:
            x: The state at step ``start``, shape (n,).
            f: State transition, shape (n, n).
            b: Input matrix for [U, 1], shape (n, 2).
            start: The step ``x`` refers to.

        Returns:
            The state now, shape (n,).
        """
        for u in self.u[start:]:
            x = f @ x + b[:, 0] * u + b[:, 1]
        return x


def _first_crossing(taus: np.ndarray, h: np.ndarray) -> float:
    """Offset at which the sampled h first reaches 0 (linear interpolation; inf if never)."""
    below = np.flatnonzero(h <= 0.0)
    if below.size == 0:
        return math.inf
    j = int(below[0])
    if j == 0:
        return float(taus[0])
    return float(taus[j - 1] + (taus[j] - taus[j - 1]) * h[j - 1] / (h[j - 1] - h[j]))


class Descent:
    """The suite's descent reference as a trajectory in time and as a velocity field.

    ``at(t)`` is the trajectory h_ref(t) started from the first measured height; ``plan``
    re-anchors it at the current estimated height (the same profile, shifted so that it
    passes through (t, h)): tracking the re-anchored plan follows the reference's velocity
    field dh/dt = v_des(t, h), so a UAV that fell behind is not asked to catch up -- and
    catching up near the deck is what turns into hard impacts.
    """

    def __init__(self, config: ReferenceConfig):
        self.config = config
        self.ref: DescentReference | None = None
        self.contact_time_s = float("nan")

    def start(self, h0_m: float) -> None:
        """Anchor the trajectory at the first measured height.

        Args:
            h0_m: The start height, m (a negative height counts as 0).
        """
        self.ref = DescentReference(max(h0_m, 0.0), self.config)
        self.contact_time_s = self.ref.contact_time_s()

    def at(self, t_s: float) -> tuple[float, float, float]:
        """(h_ref, dh_ref/dt, d2h_ref/dt2) at t (the reference must have been started).

        Args:
            t_s: Time since the start of the episode, s.

        Returns:
            Height (m), velocity (m/s) and acceleration (m/s^2) of the reference.
        """
        return self.ref.at(t_s)

    def field(self, t_s: float, h_m: float) -> tuple[float, float]:
        """(v_des, dv_des/dt along the field) at (t, h): the re-anchored plan's rate and
        acceleration now.

        Args:
            t_s: Time since the start of the episode, s.
            h_m: The current (estimated) height, m.

        Returns:
            (v_des in m/s, dv_des/dt in m/s^2).
        """
        cfg = self.config
        if cfg.shape != "exponential":
            dt = 1e-3
            v0 = cfg.desired_velocity(t_s, h_m)
            return v0, (cfg.desired_velocity(t_s + dt, h_m + dt * v0) - v0) / dt
        lam, vf = cfg.decay_rate_1ps, cfg.final_speed_mps
        s, ds, _ = soft_start(max(t_s, 0.0), cfg.soft_start_s)
        c = vf + lam * max(h_m, 0.0)
        v = -s * c
        return v, -ds * c + (s * s * lam * c if h_m > 0.0 else 0.0)

    def plan(self, t_s: float, h_m: float, taus: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """(h, dh/dt) of the profile through (t, h) at t + taus, and its time to reach 0.

        Args:
            t_s: Time since the start of the episode, s.
            h_m: The current (estimated) height, m.
            taus: Offsets from t, s, shape (k,).

        Returns:
            (h in m, dh/dt in m/s, each shape (k,); the offset in s at which h first
            reaches 0, inf if never within ``taus``).
        """
        cfg = self.config
        if cfg.shape != "exponential":
            return self._plan_numeric(t_s, h_m, taus)
        lam, vf, tsoft = cfg.decay_rate_1ps, cfg.final_speed_mps, cfg.soft_start_s
        t = t_s + taus
        if tsoft > 0:
            e = np.exp(-t / tsoft)
            s, big_s = 1.0 - e, t - tsoft * (1.0 - e)
            s_now = t_s - tsoft * (1.0 - math.exp(-t_s / tsoft))
        else:
            s, big_s, s_now = np.ones_like(t), t, t_s
        ds = big_s - s_now
        if h_m <= 0.0:  # at or below the deck: the profile's tail, -v_f s(t)
            return h_m - vf * ds, -s * vf, float(taus[0])
        c = h_m + vf / lam
        ds_star = math.log(c * lam / vf) / lam  # S-distance to h = 0
        above = ds <= ds_star
        h = np.where(above, c * np.exp(-lam * ds) - vf / lam, -vf * (ds - ds_star))
        v = np.where(above, -s * lam * c * np.exp(-lam * ds), -s * vf)
        return h, v, _first_crossing(taus, h)

    def _plan_numeric(self, t_s: float, h_m: float, taus: np.ndarray):
        """Integrate v_des(t, h) (RK2, four sub-steps per sample) for non-exponential shapes."""
        h, t, out_h, out_v = h_m, t_s, [], []
        prev = 0.0
        for tau in taus:
            sub = (tau - prev) / 4.0
            for _ in range(4 if tau > prev else 0):
                k1 = self.config.desired_velocity(t, h)
                k2 = self.config.desired_velocity(t + sub, h + sub * k1)
                h, t = h + 0.5 * sub * (k1 + k2), t + sub
            prev = tau
            out_h.append(h)
            out_v.append(self.config.desired_velocity(t, h))
        h_arr = np.array(out_h)
        return h_arr, np.array(out_v), _first_crossing(taus, h_arr)
