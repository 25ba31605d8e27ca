"""Ocean wave spectra and the deck heave they drive.

Owns: the JONSWAP spectrum (DNV-RP-C205 form and the Phillips alpha form), spectral moments
and the sea-state statistics derived from them, an optional second-order heave RAO for a
floating platform, and :class:`DeckMotion` -- a random-phase sum of sines whose position,
velocity and acceleration are analytic at any time. Does not own: where the deck is used
(dynamics, scenarios) or any randomness beyond the generator it is handed.

Conventions: f in Hz, S(f) in m^2/Hz, moments m_n = integral f^n S(f) df, "Hs" means
H_m0 = 4 sqrt(m0). The seed paper writes the Phillips prefactor as alpha g^2 / k_w^4 with
"k_w = 0.016 (von Karman constant)": that is a garbled (2 pi)^4 -- read literally it makes S
about 2.4e10 times too large (docs/suites.md, the spectrum). We implement (2 pi)^-4.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from dockbench.errors import ConfigError

__all__ = [
    "G",
    "check_sea_state",
    "jonswap_spectrum",
    "jonswap_alpha_spectrum",
    "spectral_moment",
    "SpectrumStats",
    "spectrum_stats",
    "HeaveRAO",
    "DeckMotion",
    "DeckBatch",
]

G = 9.81
"""Standard gravity used throughout dockbench, m/s^2."""

_CHUNK_ELEMENTS = 1 << 20
SIGMA_BELOW = 0.07
SIGMA_ABOVE = 0.09


def _require(name: str, value: float, ok: bool, rule: str, unit: str = "") -> None:
    if not ok or not math.isfinite(value):
        unit = f" {unit}" if unit else ""
        raise ConfigError(f"{name} must be {rule}{unit}, got {value!r}")


def _peak_enhancement(f: np.ndarray, fp: float, gamma: float) -> np.ndarray:
    sigma = np.where(f <= fp, SIGMA_BELOW, SIGMA_ABOVE)
    r = np.exp(-((f - fp) ** 2) / (2.0 * sigma**2 * fp**2))
    return gamma**r


GAMMA_RANGE = (1.0, 7.0)
"""JONSWAP's peak enhancement as DNV-RP-C205 gives it: within it A_g keeps 4 sqrt(m0) = Hs to
0.9 %, beyond it Hs falls short (3.5 % at 10). ``dockbench.suites`` repeats the bounds so that
reading a suite does not import numpy."""


def _check_gamma(gamma: float) -> None:
    lo, hi = GAMMA_RANGE
    _require("gamma", gamma, lo <= gamma <= hi, f"in [{lo:g}, {hi:g}]")


def check_sea_state(hs_m: float, tp_s: float, gamma: float) -> None:
    """Raise :class:`ConfigError` naming the first invalid sea-state parameter.

    Args:
        hs_m: Significant wave height, m; must be finite and > 0.
        tp_s: Peak period, s; must be finite and > 0.
        gamma: Peak enhancement factor; must be in :data:`GAMMA_RANGE`.

    Raises:
        ConfigError: A parameter is out of its range or not finite.
    """
    _require("hs_m", hs_m, hs_m > 0, "> 0", "m")
    _require("tp_s", tp_s, tp_s > 0, "> 0", "s")
    _check_gamma(gamma)


def jonswap_spectrum(f_hz, hs_m: float, tp_s: float, gamma: float = 3.3) -> np.ndarray:
    """JONSWAP variance density S(f), m^2/Hz, in the DNV-RP-C205 (Hs, Tp, gamma) form.

    S(f) = A_g (5/16) Hs^2 fp^4 f^-5 exp(-5/4 (f/fp)^-4) gamma^r,
    r = exp(-(f - fp)^2 / (2 sigma^2 fp^2)), sigma = 0.07 (f <= fp) / 0.09 (f > fp),
    A_g = 1 - 0.287 ln(gamma). gamma = 1 is Pierson-Moskowitz. A_g makes 4 sqrt(m0) = Hs to
    within 0.12 % for 1 <= gamma <= 5 (0.9 % at gamma = 7). S(0) = 0.

    Args:
        f_hz: frequencies, Hz, any shape, >= 0.
        hs_m: significant wave height H_m0, m, > 0.
        tp_s: peak period, s, > 0.
        gamma: peak enhancement factor, 1 <= gamma <= 7 (DNV-RP-C205's range; beyond it A_g
            leaves Hs short, 3.5 % at gamma = 10).

    Returns:
        S(f) in m^2/Hz, the shape of ``f_hz``; 0 where f <= 0.

    Raises:
        ConfigError: ``hs_m``, ``tp_s`` or ``gamma`` is out of range (:func:`check_sea_state`).
    """
    check_sea_state(hs_m, tp_s, gamma)
    f = np.asarray(f_hz, dtype=float)
    fp = 1.0 / tp_s
    out = np.zeros_like(f)
    pos = f > 0
    fpos = f[pos]
    pm = (5.0 / 16.0) * hs_m**2 * fp**4 * fpos**-5 * np.exp(-1.25 * (fpos / fp) ** -4)
    out[pos] = (1.0 - 0.287 * math.log(gamma)) * pm * _peak_enhancement(fpos, fp, gamma)
    return out


def jonswap_alpha_spectrum(f_hz, alpha: float, fp_hz: float, gamma: float = 3.3) -> np.ndarray:
    """JONSWAP in the Hasselmann/Phillips form, m^2/Hz.

    S(f) = alpha g^2 (2 pi)^-4 f^-5 exp(-5/4 (fp/f)^4) gamma^r. With a fixed alpha (0.0081)
    Hs is tied to Tp (Pierson-Moskowitz: Hs = 0.04 Tp^2); prefer :func:`jonswap_spectrum`.
    The seed paper's ``k_w^4`` with ``k_w = 0.016`` is a typo for ``(2 pi)^4``.

    Args:
        f_hz: frequencies, Hz, any shape, >= 0.
        alpha: Phillips constant, > 0 (0.0081 for Pierson-Moskowitz).
        fp_hz: peak frequency, Hz, > 0.
        gamma: peak enhancement factor, in :data:`GAMMA_RANGE`.

    Returns:
        S(f) in m^2/Hz, the shape of ``f_hz``; 0 where f <= 0.

    Raises:
        ConfigError: ``alpha``, ``fp_hz`` or ``gamma`` is out of range or not finite.
    """
    _require("alpha", alpha, alpha > 0, "> 0")
    _require("fp_hz", fp_hz, fp_hz > 0, "> 0", "Hz")
    _check_gamma(gamma)
    f = np.asarray(f_hz, dtype=float)
    out = np.zeros_like(f)
    pos = f > 0
    fpos = f[pos]
    out[pos] = (alpha * G**2 * (2 * math.pi) ** -4 * fpos**-5 * np.exp(-1.25 * (fp_hz / fpos) ** 4)
                * _peak_enhancement(fpos, fp_hz, gamma))
    return out


def spectral_moment(f_hz: np.ndarray, s: np.ndarray, n: int) -> float:
    """m_n = integral f^n S(f) df (trapezoidal rule on the given grid), in m^2 Hz^n.

    Args:
        f_hz: Frequency grid, Hz, shape ``(k,)``, increasing.
        s: S(f) on that grid, m^2/Hz, shape ``(k,)``.
        n: Order of the moment.

    Returns:
        The moment m_n, in m^2 Hz^n.
    """
    f = np.asarray(f_hz, dtype=float)
    return float(np.trapezoid(f**n * np.asarray(s, dtype=float), f))


@dataclass(frozen=True)
class SpectrumStats:
    """Sea-state statistics of a spectrum (or of a record, from its sample moments)."""

    hs_m: float
    """Significant wave height 4 sqrt(m0), m."""
    tp_s: float
    """Peak period 1/f_peak, s."""
    tz_s: float
    """Mean zero-up-crossing period sqrt(m0/m2), s."""
    heave_rate_sigma_mps: float
    """Standard deviation of the heave rate, 2 pi sqrt(m2), m/s."""
    heave_accel_sigma_mps2: float
    """Standard deviation of the heave acceleration, (2 pi)^2 sqrt(m4), m/s^2 (depends on the cutoff)."""


def spectrum_stats(f_hz: np.ndarray, s: np.ndarray) -> SpectrumStats:
    """Hs, Tp, Tz and heave-rate/acceleration sigmas of a one-sided spectrum S(f).

    Args:
        f_hz: Frequency grid, Hz, shape ``(k,)``, increasing.
        s: S(f) on that grid, m^2/Hz, shape ``(k,)``.

    Returns:
        The statistics from the moments m0, m2, m4 (trapezoidal rule); Tp is 1/f of the
            grid's largest S (inf if that is at f = 0), Tz inf if m2 = 0.
    """
    m0, m2, m4 = (spectral_moment(f_hz, s, n) for n in (0, 2, 4))
    fpk = float(np.asarray(f_hz)[int(np.argmax(s))])
    return SpectrumStats(
        hs_m=4.0 * math.sqrt(m0),
        tp_s=1.0 / fpk if fpk > 0 else math.inf,
        tz_s=math.sqrt(m0 / m2) if m2 > 0 else math.inf,
        heave_rate_sigma_mps=2 * math.pi * math.sqrt(m2),
        heave_accel_sigma_mps2=(2 * math.pi) ** 2 * math.sqrt(m4),
    )


@dataclass(frozen=True)
class HeaveRAO:
    """Second-order heave response of a floating platform to wave elevation.

    H(s) = wn^2 / (s^2 + 2 zeta wn s + wn^2): unity gain on long waves (the platform corks),
    a resonance near the natural period, and roll-off as w^-2 on short waves. A small pad that
    follows the surface has no RAO (deck = wave elevation). Use zeta of 0.2-0.5 for hulls:
    lightly damped heave near Tp is unphysical for a hull (docs/suites.md).

    Raises:
        ConfigError: ``natural_period_s`` is not > 0 or ``damping_ratio`` not in (0, 2].
    """

    natural_period_s: float
    """Natural heave period 2 pi / wn, s, > 0."""
    damping_ratio: float
    """Damping ratio zeta, in (0, 2]."""

    def __post_init__(self) -> None:
        _require("rao.natural_period_s", self.natural_period_s, self.natural_period_s > 0, "> 0", "s")
        _require("rao.damping_ratio", self.damping_ratio, 0 < self.damping_ratio <= 2, "in (0, 2]")

    def response(self, f_hz: np.ndarray) -> np.ndarray:
        """Complex transfer function H(i 2 pi f) from wave elevation to deck heave.

        Args:
            f_hz: Frequencies, Hz, any shape.

        Returns:
            Complex array of the shape of ``f_hz`` (dimensionless: m of heave per m of wave).
        """
        wn = 2 * math.pi / self.natural_period_s
        s = 2j * math.pi * np.asarray(f_hz, dtype=float)
        return wn**2 / (s**2 + 2 * self.damping_ratio * wn * s + wn**2)


class DeckMotion:
    """Deck heave z_w(t) = sum_k a_k cos(2 pi f_k t + phi_k), analytic at any t.

    The record is a random-phase sum of sines (the seed paper's method: phases uniform on
    [0, 2 pi), amplitudes sqrt(2 S(f_k) df)); random Rayleigh amplitudes are an option
    (Tucker et al. 1984: the Gaussian process, at the price of +-7-10 % energy per record).
    Frequencies sit in equal bins on [f_min, f_max]; with ``jitter`` each is drawn uniformly
    inside its bin, so the record has no period at all; without it the record repeats only
    after 1/df, which :meth:`from_spectrum` keeps longer than the requested duration.
    Velocity and acceleration are the exact derivatives of position.

    The arrays are copied and made read-only. Build records with :meth:`from_spectrum` or
    :meth:`from_jonswap`.

    Args:
        freqs_hz: Component frequencies f_k, Hz, shape ``(K,)``.
        amplitudes_m: Component amplitudes a_k, m, shape ``(K,)``.
        phases_rad: Component phases phi_k, rad, shape ``(K,)``.
        repeat_period_s: Period after which the record repeats, s (inf: never).

    Raises:
        ConfigError: The three arrays are not 1-D of one length.
    """

    __slots__ = ("freqs_hz", "amplitudes_m", "phases_rad", "repeat_period_s", "start_position_m", "_w", "_aw",
                 "_aw2")

    def __init__(self, freqs_hz, amplitudes_m, phases_rad, *, repeat_period_s: float = math.inf):
        self.freqs_hz = np.array(freqs_hz, dtype=float)  # own copies, made read-only below
        self.amplitudes_m = np.array(amplitudes_m, dtype=float)
        self.phases_rad = np.array(phases_rad, dtype=float)
        if not (self.freqs_hz.shape == self.amplitudes_m.shape == self.phases_rad.shape) \
                or self.freqs_hz.ndim != 1:
            raise ConfigError(
                "DeckMotion: freqs_hz, amplitudes_m and phases_rad must be 1-D of one length, got "
                f"{self.freqs_hz.shape}, {self.amplitudes_m.shape}, {self.phases_rad.shape}")
        self._own(self.freqs_hz, self.amplitudes_m, self.phases_rad,
                  *_derived(self.freqs_hz, self.amplitudes_m), repeat_period_s)

    def copy(self) -> DeckMotion:
        """The same record with arrays of its own (read-only too): what a privileged controller
        is handed, so that nothing it does to it reaches the record the simulation uses.

        Returns:
            A new record equal to this one.
        """
        new = object.__new__(type(self))
        new._own(*(a.copy() for a in (self.freqs_hz, self.amplitudes_m, self.phases_rad, self._w, self._aw,
                                      self._aw2)), self.repeat_period_s)
        return new

    def _own(self, freqs, amplitudes, phases, w, aw, aw2, repeat_period_s: float, cos_phases=None) -> None:
        """Take arrays no one else holds: the record's, and its w = 2 pi f, a w and a w^2;
        ``cos_phases``, cos(phases) if the caller has it."""
        self.freqs_hz, self.amplitudes_m, self.phases_rad = freqs, amplitudes, phases
        self._w, self._aw, self._aw2 = w, aw, aw2
        self.repeat_period_s = float(repeat_period_s)
        # position(0.0), bit for bit (w 0 + phi = phi): every scenario needs it, some twice
        self.start_position_m = float(np.dot(amplitudes, np.cos(phases) if cos_phases is None else cos_phases))
        # read-only: one record is shared by every controller of a run (and handed to the
        # privileged ones), so no controller can change the sea the next one lands on
        for a in (freqs, amplitudes, phases, w, aw, aw2):
            a.setflags(write=False)

    @classmethod
    def from_spectrum(
        cls,
        spectrum,
        *,
        fp_hz: float,
        duration_s: float,
        rng: np.random.Generator,
        n_components: int = 200,
        f_min_factor: float = 0.5,
        f_max_factor: float = 4.0,
        jitter: bool = True,
        amplitudes: str = "deterministic",
        rao: HeaveRAO | None = None,
    ) -> DeckMotion:
        """Synthesize a record from a spectrum function ``spectrum(f_hz) -> S``.

        Args:
            spectrum: callable mapping frequencies (Hz) to S(f) (m^2/Hz).
            fp_hz: peak frequency; the band is [f_min_factor fp, f_max_factor fp]. The upper
                cutoff matters for deck acceleration (omega^4 S ~ omega^-1): record it.
            duration_s: the record must not repeat within this time.
            rng: the generator of the wave stream (phases, jitter, Rayleigh draws).
            n_components: number of sines; raised automatically so that df <= 1/duration_s.
            f_min_factor: lower band edge as a multiple of ``fp_hz``, in [0, f_max_factor).
            f_max_factor: upper band edge as a multiple of ``fp_hz``.
            jitter: draw each frequency uniformly inside its bin (the record has no period);
                False puts them at integer multiples of df (it repeats after 1/df).
            amplitudes: "deterministic" (sqrt(2 S df)) or "rayleigh".
            rao: optional platform heave response applied to each component.

        Returns:
            The record.

        Raises:
            ConfigError: ``duration_s`` is not > 0, ``f_min_factor`` is out of range,
                ``amplitudes`` is neither name, or ``spectrum`` does not return one value per
                frequency.
        """
        return cls.many_from_spectrum(
            spectrum, fp_hz=fp_hz, duration_s=duration_s, rngs=[rng], n_components=n_components,
            f_min_factor=f_min_factor, f_max_factor=f_max_factor, jitter=jitter,
            amplitudes=amplitudes, rao=rao)[0]

    @classmethod
    def many_from_spectrum(
        cls,
        spectrum,
        *,
        fp_hz: float,
        duration_s: float,
        rngs: Iterable[np.random.Generator],
        n_components: int = 200,
        f_min_factor: float = 0.5,
        f_max_factor: float = 4.0,
        jitter: bool = True,
        amplitudes: str = "deterministic",
        rao: HeaveRAO | None = None,
    ) -> list[DeckMotion]:
        """``[from_spectrum(spectrum, rng=r, ...) for r in rngs]`` bit for bit, built together.

        Each record draws from its own generator exactly as :meth:`from_spectrum` does, and
        is done drawing before the next generator is taken from ``rngs`` (so an iterator may
        hand out one generator re-seeded each time). The spectrum, the amplitudes and the
        RAO are then evaluated once on the stacked frequencies (``spectrum`` must accept a
        2-D array when there is more than one generator): they are elementwise, and numpy
        computes an element the same whatever the array's shape (``tests/test_scenarios.py``
        holds the records of a batch to the one-at-a-time ones).

        Args:
            spectrum: callable mapping frequencies (Hz) to S(f) (m^2/Hz), elementwise.
            fp_hz: peak frequency, Hz, as in :meth:`from_spectrum`.
            duration_s: the records must not repeat within this time, s.
            rngs: one generator per record, taken one at a time.
            n_components: as in :meth:`from_spectrum`.
            f_min_factor: as in :meth:`from_spectrum`.
            f_max_factor: as in :meth:`from_spectrum`.
            jitter: as in :meth:`from_spectrum`.
            amplitudes: as in :meth:`from_spectrum`.
            rao: as in :meth:`from_spectrum`.

        Returns:
            One record per generator, in order (empty if ``rngs`` is).

        Raises:
            ConfigError: as :meth:`from_spectrum`.
        """
        _require("duration_s", duration_s, duration_s > 0, "> 0", "s")
        _require("f_min_factor", f_min_factor, 0 <= f_min_factor < f_max_factor, f"in [0, {f_max_factor})")
        if amplitudes not in ("deterministic", "rayleigh"):
            raise ConfigError(f"amplitudes must be 'deterministic' or 'rayleigh', got {amplitudes!r}")
        f_lo, f_hi = f_min_factor * fp_hz, f_max_factor * fp_hz
        n = max(int(n_components), math.ceil((f_hi - f_lo) * duration_s) + 1)
        df = (f_hi - f_lo) / n
        # Each record draws, in this order: the jitter inside each bin, uniform on [0, 1), and
        # the phases, uniform on [0, 2 pi) (n each), then with "rayleigh" n exponentials.
        # Generator.uniform(lo, hi) is lo + (hi - lo) x the generator's next double, one 64-bit
        # output per value, so one random(2n) gives both, bit for bit (0 + 1 u = u, 0 + 2 pi u
        # = 2 pi u for u >= 0) at a third of two uniform calls' cost; the arithmetic then runs
        # on the stack of records (elementwise: each row as alone).
        units, chis = [], []
        for rng in rngs:
            units.append(rng.random(2 * n if jitter else n))
            if amplitudes == "rayleigh":
                chis.append(rng.exponential(1.0, n))
        m = len(units)
        if not m:
            return []
        u = np.array(units)
        if jitter:
            freqs = f_lo + (np.arange(n) + u[:, :n]) * df
        else:  # integer multiples of df (as an inverse FFT): the record repeats exactly after 1/df
            freqs = np.tile((max(1, round(f_lo / df)) + np.arange(n)) * df, (m, 1))
        phases = (2 * math.pi) * (u[:, n:] if jitter else u)
        # one record's spectrum gets the 1-D frequencies, so a 1-D spectrum function still works
        s = np.asarray(spectrum(freqs[0] if m == 1 else freqs), dtype=float)
        if s.size != m * n:
            raise ConfigError(f"spectrum must return one value per frequency ({n}), got shape {s.shape}")
        s = s.reshape(m, n)
        amp = np.sqrt(2.0 * s * df)
        if amplitudes == "rayleigh":
            chi = np.array(chis)
            # |X| with X complex Gaussian, E[a^2] = 2 S df (Tucker, Challenor & Carter 1984)
            amp = amp * np.sqrt(chi)
        if rao is not None:
            h = rao.response(freqs)
            amp = amp * np.abs(h)
            phases = np.mod(phases + np.angle(h), 2 * math.pi)
        period = math.inf if jitter else 1.0 / df
        w, aw, aw2 = _derived(freqs, amp)  # elementwise: each row as __init__ makes it
        cos_phases = np.cos(phases)  # for the start positions, elementwise as well
        out = []
        for i in range(m):
            deck = cls.__new__(cls)
            deck._own(freqs[i].copy(), amp[i].copy(), phases[i].copy(), w[i].copy(), aw[i].copy(), aw2[i].copy(),
                      period, cos_phases[i])
            out.append(deck)
        return out

    @classmethod
    def from_jonswap(
        cls,
        hs_m: float,
        tp_s: float,
        gamma: float = 3.3,
        *,
        duration_s: float,
        seed: int | np.random.SeedSequence | np.random.Generator,
        **kwargs,
    ) -> DeckMotion:
        """A deck record from a JONSWAP sea state (DNV form); ``kwargs`` as :meth:`from_spectrum`.

        Args:
            hs_m: significant wave height, m, > 0.
            tp_s: peak period, s, > 0.
            gamma: peak enhancement factor, in :data:`GAMMA_RANGE`.
            duration_s: the record must not repeat within this time, s.
            seed: a generator (used as is), or a seed for ``np.random.default_rng``.
            **kwargs: further options of :meth:`from_spectrum`.

        Returns:
            The record.

        Raises:
            ConfigError: the sea state is invalid (:func:`check_sea_state`), or as
                :meth:`from_spectrum`.
        """
        check_sea_state(hs_m, tp_s, gamma)
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        return cls.from_spectrum(
            lambda f: jonswap_spectrum(f, hs_m, tp_s, gamma),
            fp_hz=1.0 / tp_s, duration_s=duration_s, rng=rng, **kwargs)

    def _sum(self, t, fn, weights: np.ndarray, sign: float):
        if np.ndim(t) == 0:
            return float(sign * np.dot(weights, fn(self._w * t + self.phases_rad)))
        t = np.asarray(t, dtype=float)
        flat = t.reshape(-1)
        out = np.empty(flat.shape)
        step = max(1, _CHUNK_ELEMENTS // max(1, self._w.size))  # bound the temporary array
        for i in range(0, flat.size, step):
            out[i:i + step] = fn(np.multiply.outer(flat[i:i + step], self._w) + self.phases_rad) @ weights
        return sign * out.reshape(t.shape)

    def position(self, t):
        """Deck heave z_w(t), m; ``t`` scalar or array (s).

        Args:
            t: Time, s: a scalar or an array of any shape.

        Returns:
            A float for a scalar ``t``, else an array of the shape of ``t``, m.
        """
        return self._sum(t, np.cos, self.amplitudes_m, 1.0)

    def velocity(self, t):
        """Deck heave rate dz_w/dt, m/s.

        Args:
            t: Time, s: a scalar or an array of any shape.

        Returns:
            A float for a scalar ``t``, else an array of the shape of ``t``, m/s.
        """
        return self._sum(t, np.sin, self._aw, -1.0)

    def acceleration(self, t):
        """Deck heave acceleration d2z_w/dt2, m/s^2.

        Args:
            t: Time, s: a scalar or an array of any shape.

        Returns:
            A float for a scalar ``t``, else an array of the shape of ``t``, m/s^2.
        """
        return self._sum(t, np.cos, self._aw2, -1.0)

    def state(self, t: float) -> tuple[float, float]:
        """(position, velocity) at a scalar t, computed with one pass of the phases.

        Args:
            t: Time, s.

        Returns:
            ``(z_w, dz_w/dt)`` in m and m/s.
        """
        arg = self._w * t + self.phases_rad
        return float(np.dot(self.amplitudes_m, np.cos(arg))), float(-np.dot(self._aw, np.sin(arg)))

    def on_grid(self, t0: float, dt: float, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, acceleration) at t0 + k dt, k = 0..n-1, by phasor rotation.

        See :func:`dockbench.kernels.deck_grid`: two cosines and sines per component and
        ~2 sqrt(n) rotations instead of n x K cosines; the start is exact, the rotations add
        ~n x 1e-16 relative error.

        Args:
            t0: Time of the first point, s.
            dt: Spacing of the grid, s.
            n: Number of points, >= 0.

        Returns:
            ``(z, v, a)``, each of shape ``(n,)``, in m, m/s and m/s^2.

        Raises:
            ValueError: ``n`` is negative.
        """
        z, v, a = decks_on_grid([self], t0, dt, n)[0]
        return z, v, a

    def jerk_bound(self) -> float:
        """An upper bound on |d3 z_w / dt3| at any time: sum a_k (2 pi f_k)^3, m/s^3.

        Returns:
            The bound, m/s^3.
        """
        return float(np.sum(np.abs(self._aw2 * self._w)))

    def acceleration_bound(self) -> float:
        """An upper bound on |acceleration| at any time: sum a_k (2 pi f_k)^2, m/s^2.

        Returns:
            The bound, m/s^2.
        """
        return float(np.sum(np.abs(self._aw2)))

    def variance_m2(self) -> float:
        """Ensemble variance of the heave, sum a_k^2 / 2, m^2.

        Returns:
            The variance, m^2.
        """
        return float(0.5 * np.sum(self.amplitudes_m**2))


def _derived(freqs: np.ndarray, amplitudes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A record's w = 2 pi f, a w and a w^2 (elementwise, so rows of a stack alike)."""
    w = 2 * math.pi * freqs
    aw = amplitudes * w
    return w, aw, aw * w


def _rotations(w: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of w dt, (m, K) each: :func:`dockbench.kernels.deck_rotation`."""
    from dockbench.kernels import deck_rotation

    rot_r, rot_i = np.empty(w.shape), np.empty(w.shape)
    deck_rotation(w, float(dt), rot_r, rot_i)
    return rot_r, rot_i


def _deck_grid(w: np.ndarray, ph: np.ndarray, amp: np.ndarray, rot: tuple[np.ndarray, np.ndarray],
               rows: np.ndarray, t0: float, n: int, velocity: bool) -> np.ndarray:
    """:func:`dockbench.kernels.deck_grid` of records ``rows`` of a stack, (rows, 3, n): the one
    call both :func:`decks_on_grid` and :class:`DeckBatch` make, with the same argument types."""
    from dockbench.kernels import deck_grid

    q = math.isqrt(n - 1) + 1 if n > 1 else 1  # inner powers of the rotations (and ~n/q outer)
    return deck_grid(w, ph, amp, rot[0], rot[1], rows, float(t0), int(n), q, bool(velocity),
                     np.empty((rows.size, 3, n)))


def decks_on_grid(decks: list[DeckMotion], t0: float, dt: float, n: int, *,
                  velocity: bool = True) -> np.ndarray:
    """``[d.on_grid(t0, dt, n) for d in decks]`` bit for bit, as one (m, 3, n) array (row 1,
    the velocity, left unset without ``velocity``).

    Records of one component count are stacked into one call of the compiled
    :func:`dockbench.kernels.deck_grid`, which computes each record as it computes it alone.
    """
    if n < 0:
        raise ValueError(f"a grid needs n >= 0 points, got {n}")
    out = np.empty((len(decks), 3, n))
    if n == 0:
        return out
    groups: dict[int, list[int]] = {}
    for i, d in enumerate(decks):
        groups.setdefault(d.freqs_hz.size, []).append(i)
    for rows in groups.values():
        w = np.array([decks[i]._w for i in rows])
        out[rows] = _deck_grid(w, np.array([decks[i].phases_rad for i in rows]),
                               np.array([decks[i].amplitudes_m for i in rows]), _rotations(w, dt),
                               np.arange(len(rows)), t0, n, velocity)
    return out


class DeckBatch:
    """Records of one component count evaluated together on a grid, for the batched core.

    :meth:`on_grid` gives, row by row and bit for bit, the position and acceleration of
    :meth:`DeckMotion.on_grid`: both are the compiled :func:`dockbench.kernels.deck_grid`,
    whose arithmetic per record does not depend on the other records of the call
    (``tests/test_batch.py`` holds the two paths to identical rows).

    Args:
        decks: The records, all with the same number of components.
        dt: Spacing of every grid, s.

    Raises:
        ValueError: The records differ in component count (or there are none).
    """

    def __init__(self, decks: list[DeckMotion], dt: float):
        sizes = {d.freqs_hz.size for d in decks}
        if len(sizes) != 1:
            raise ValueError(f"DeckBatch needs records of one component count, got {sorted(sizes)}")
        self.dt = float(dt)
        self._w = np.array([d._w for d in decks])
        self._ph = np.array([d.phases_rad for d in decks])
        self._amp = np.array([d.amplitudes_m for d in decks])
        self._rot = _rotations(self._w, self.dt)  # once for every block

    def on_grid(self, rows: np.ndarray, t0: float, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(position, acceleration) of records ``rows`` at t0 + k dt, k = 0..n-1: (rows, n) each.

        Args:
            rows: Indices of the records (in the order given to the constructor), shape ``(r,)``.
            t0: Time of the first point, s.
            n: Number of points.

        Returns:
            ``(z, a)``, each of shape ``(r, n)``, in m and m/s^2.
        """
        g = _deck_grid(self._w, self._ph, self._amp, self._rot, np.asarray(rows, dtype=np.intp), t0, n, False)
        return g[:, 0], g[:, 2]
