"""Sea-state summaries: what a spectrum promises and what a synthesized record delivers.

Owns: record statistics (4 std, Welch peak period, zero-up-crossing period, heave-rate
sigma) beside the spectrum's own, for ``dockbench waves`` and the reports. Does not own the
spectrum or the synthesis (``dockbench.waves``) or figures (``dockbench.reports.plots``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dockbench.waves import DeckMotion, SpectrumStats, jonswap_spectrum, spectrum_stats

__all__ = ["record_stats", "describe_sea_state", "WaveRecord", "synthesize_record"]


@dataclass(frozen=True)
class WaveRecord:
    """A sampled deck record with the spectrum it came from.

    ``t_s`` (s), ``z_m`` (m) and ``vz_mps`` (m/s) are the record's samples, shape (n,);
    ``f_hz`` (Hz) and ``s_m2phz`` (m^2/Hz) the JONSWAP spectrum on the record's band; ``hs_m``
    (m), ``tp_s`` (s) and ``gamma`` its parameters.
    """

    t_s: np.ndarray
    z_m: np.ndarray
    vz_mps: np.ndarray
    f_hz: np.ndarray
    s_m2phz: np.ndarray
    hs_m: float
    tp_s: float
    gamma: float


def synthesize_record(hs_m: float, tp_s: float, gamma: float = 3.3, *, seed: int = 0,
                      duration_s: float = 1800.0, dt_s: float = 0.05,
                      f_max_factor: float = 4.0) -> WaveRecord:
    """A deck record and the spectrum on the same band (cut at ``f_max_factor`` f_p).

    Args:
        hs_m: Significant wave height, m.
        tp_s: Peak period, s.
        gamma: JONSWAP peak-enhancement factor.
        seed: Seed of the synthesis.
        duration_s: Length of the record, s.
        dt_s: Sample interval, s.
        f_max_factor: Upper end of the band, in multiples of the peak frequency 1/tp_s.

    Returns:
        The record, sampled at ``arange(0, duration_s, dt_s)``, with the spectrum at 4000
        frequencies in [0, f_max_factor / tp_s].
    """
    deck = DeckMotion.from_jonswap(hs_m, tp_s, gamma, duration_s=duration_s, seed=seed,
                                   f_max_factor=f_max_factor)
    t = np.arange(0.0, duration_s, dt_s)
    f = np.linspace(0.0, f_max_factor / tp_s, 4000)
    return WaveRecord(t, deck.position(t), deck.velocity(t), f, jonswap_spectrum(f, hs_m, tp_s, gamma),
                      hs_m, tp_s, gamma)


def record_stats(t_s: np.ndarray, z_m: np.ndarray, vz_mps: np.ndarray) -> SpectrumStats:
    """Hs, Tp (Welch peak), Tz (zero up-crossings) and heave-rate sigma of a record.

    Args:
        t_s: Sample times, s, evenly spaced, shape (n,).
        z_m: Deck position, m, shape (n,).
        vz_mps: Deck velocity, m/s, shape (n,).

    Returns:
        The record's statistics (Hs = 4 std of z, Tp, Tz -- inf with fewer than two
        up-crossings -- and the heave-rate and heave-acceleration sigmas).
    """
    from scipy.signal import welch

    dt = float(t_s[1] - t_s[0])
    z = z_m - np.mean(z_m)
    nper = min(len(z), int(round(600.0 / dt)))
    f, p = welch(z, fs=1.0 / dt, nperseg=nper)
    fpk = f[1:][int(np.argmax(p[1:]))]
    up = np.flatnonzero((z[:-1] < 0) & (z[1:] >= 0))
    tz = (t_s[up[-1]] - t_s[up[0]]) / (len(up) - 1) if len(up) > 1 else math.inf
    acc = np.gradient(vz_mps, dt)
    return SpectrumStats(hs_m=4.0 * float(np.std(z)), tp_s=1.0 / float(fpk), tz_s=float(tz),
                         heave_rate_sigma_mps=float(np.std(vz_mps)),
                         heave_accel_sigma_mps2=float(np.std(acc)))


def describe_sea_state(*, hs_m: float, tp_s: float, gamma: float, seed: int,
                       duration_s: float) -> WaveRecord:
    """Print spectrum vs record statistics; return the record (for an optional figure).

    Args:
        hs_m: Significant wave height, m, in a suite condition's range.
        tp_s: Peak period, s, in a suite condition's range.
        gamma: JONSWAP peak-enhancement factor.
        seed: Seed of the synthesis, in a suite's range.
        duration_s: Length of the record, s, in [60, 36000].

    Returns:
        The synthesized record (sampled at 0.05 s).

    Raises:
        ConfigError: ``duration_s``, ``hs_m``, ``tp_s`` or ``seed`` is out of its range.
    """
    from dockbench.config import check_field
    from dockbench.errors import ConfigError
    from dockbench.suites import Condition, SuiteMeta

    if not (math.isfinite(duration_s) and 60.0 <= duration_s <= 36000.0):
        raise ConfigError(f"--duration-s must be in [60, 36000] s, got {duration_s!r}")
    # the ranges a suite's sea state and seed have (beyond them the synthesis overflows, or
    # its number of sines, which grows as 1/Tp, does not fit in memory)
    hs_m = check_field(Condition, "hs_m", hs_m, "hs_m")
    tp_s = check_field(Condition, "tp_s", tp_s, "tp_s")
    seed = check_field(SuiteMeta, "seed", seed, "--seed")
    rec = synthesize_record(hs_m, tp_s, gamma, seed=seed, duration_s=duration_s)
    spec = spectrum_stats(rec.f_hz, rec.s_m2phz)
    got = record_stats(rec.t_s, rec.z_m, rec.vz_mps)
    print(f"JONSWAP Hs {hs_m:g} m, Tp {tp_s:g} s, gamma {gamma:g} (DNV-RP-C205 form, band 0.5-4 f_p)")
    print(f"{'':24}{'spectrum':>10}{'record':>10}")
    rows = [("Hs = 4 sqrt(m0) [m]", spec.hs_m, got.hs_m), ("Tp [s]", spec.tp_s, got.tp_s),
            ("Tz [s]", spec.tz_s, got.tz_s),
            ("heave-rate sigma [m/s]", spec.heave_rate_sigma_mps, got.heave_rate_sigma_mps),
            ("heave-accel sigma [m/s2]", spec.heave_accel_sigma_mps2, got.heave_accel_sigma_mps2)]
    for label, a, b in rows:
        print(f"{label:<24}{a:>10.3f}{b:>10.3f}")
    print(f"record: {duration_s:g} s at 20 Hz, seed {seed}")
    return rec
