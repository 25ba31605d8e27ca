"""Oracles for the spectrum and the deck record: closed forms and moments a correct JONSWAP
implementation reproduces (the checks docs/suites.md describes)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dockbench.errors import ConfigError
from dockbench.waves import (
    DeckBatch,
    DeckMotion,
    HeaveRAO,
    jonswap_alpha_spectrum,
    jonswap_spectrum,
    spectral_moment,
    spectrum_stats,
)

F = np.linspace(0.0, 5.0, 200_001)


@pytest.mark.parametrize("gamma", [1.0, 2.0, 3.3, 5.0])
def test_m0_matches_hs(gamma):
    s = jonswap_spectrum(F, 2.0, 8.0, gamma)
    m0 = spectral_moment(F, s, 0)
    assert m0 == pytest.approx(2.0**2 / 16, rel=5e-3)


def test_pierson_moskowitz_moments_closed_form():
    # S_PM(f) = (5/16) Hs^2 fp^4 f^-5 exp(-5/4 (f/fp)^-4): substituting x = (f/fp)^-4 gives
    # m0 = Hs^2/16 and m2 = Hs^2 fp^2 sqrt(5 pi)/64 (= Hs^2/16 * fp^2 * Gamma(1/2) sqrt(5/4)).
    hs, tp = 3.0, 10.0
    fp = 1 / tp
    f = np.linspace(1e-6, 60 * fp, 2_000_001)
    s = jonswap_spectrum(f, hs, tp, 1.0)
    assert spectral_moment(f, s, 0) == pytest.approx(hs**2 / 16, rel=1e-6)
    m2_exact = hs**2 / 16 * fp**2 * math.sqrt(5 / 4) * math.sqrt(math.pi)
    assert spectral_moment(f, s, 2) == pytest.approx(m2_exact, rel=1e-3)


def test_peak_at_tp_and_gamma_one_is_pm():
    s = jonswap_spectrum(F, 2.0, 8.0, 3.3)
    assert F[np.argmax(s)] == pytest.approx(1 / 8.0, abs=1e-4)
    pm = jonswap_spectrum(F, 2.0, 8.0, 1.0)
    # DNV form at gamma = 1 has no enhancement: S = (5/16) Hs^2 fp^4 f^-5 exp(...)
    f = 0.2
    expected = 5 / 16 * 4.0 * (1 / 8) ** 4 * f**-5 * math.exp(-1.25 * (f * 8) ** -4)
    assert jonswap_spectrum(np.array([f]), 2.0, 8.0, 1.0)[0] == pytest.approx(expected)
    assert pm[0] == 0.0


def test_alpha_form_has_two_pi_to_the_minus_four():
    # With alpha = 0.0081 and gamma = 1 the Phillips form is PM with Hs = 0.0400 Tp^2 (waves.md)
    tp = 8.0
    s = jonswap_alpha_spectrum(F, 0.0081, 1 / tp, 1.0)
    hs = 4 * math.sqrt(spectral_moment(F, s, 0))
    assert hs == pytest.approx(0.0400 * tp**2, rel=0.01)


@pytest.mark.parametrize("field,args,msg", [
    ("hs_m", (0.0, 8.0, 3.3), "hs_m must be > 0 m, got 0.0"),
    ("tp_s", (2.0, -3.0, 3.3), "tp_s must be > 0 s, got -3.0"),
    ("gamma", (2.0, 8.0, 0.5), "gamma must be in [1, 7], got 0.5"),
    ("hs_m", (float("nan"), 8.0, 3.3), "hs_m must be > 0 m, got nan"),
])
def test_bad_parameters_name_the_field(field, args, msg):
    with pytest.raises(ConfigError) as exc:
        jonswap_spectrum(F, *args)
    assert str(exc.value) == msg


def test_full_period_record_variance_is_exact_and_matches_hs():
    # On an integer frequency grid, one full period makes the sines orthogonal: the sample
    # variance equals sum a^2/2 to rounding, and the 0.5-4 fp band holds ~99.5 % of m0.
    deck = DeckMotion.from_jonswap(2.0, 8.0, 3.3, duration_s=1800, seed=0, n_components=800,
                                   jitter=False)
    period = deck.repeat_period_s
    t = np.arange(0, period, period / 40000)
    z = deck.position(t)
    assert np.var(z) == pytest.approx(deck.variance_m2(), rel=1e-9)
    assert 4 * np.std(z) == pytest.approx(2.0, rel=5e-3)


def test_long_record_statistics():
    deck = DeckMotion.from_jonswap(2.0, 8.0, 3.3, duration_s=1800, seed=0, n_components=1000)
    t = np.arange(0, 1800, 0.05)
    z = deck.position(t)
    assert deck.variance_m2() == pytest.approx(2.0**2 / 16, rel=0.01)
    from scipy.signal import welch

    f, p = welch(z, fs=20, nperseg=12000)
    assert 1 / f[np.argmax(p)] == pytest.approx(8.0, rel=0.08)
    assert abs(float(np.mean(((z - z.mean()) / z.std()) ** 3))) < 0.15  # Gaussian: no skew
    # a jittered record's window variance scatters around m0; the ensemble mean does not
    hs = [4 * np.std(DeckMotion.from_jonswap(2.0, 8.0, duration_s=600, seed=s).position(t[:12000]))
          for s in range(40)]
    assert np.mean(hs) == pytest.approx(2.0, rel=0.03)


def test_derivatives_are_consistent():
    deck = DeckMotion.from_jonswap(1.0, 6.0, duration_s=60, seed=3)
    t = np.linspace(0, 60, 6001)
    h = 1e-5
    fd_v = (deck.position(t + h) - deck.position(t - h)) / (2 * h)
    fd_a = (deck.velocity(t + h) - deck.velocity(t - h)) / (2 * h)
    np.testing.assert_allclose(deck.velocity(t), fd_v, atol=1e-6)
    np.testing.assert_allclose(deck.acceleration(t), fd_a, atol=1e-5)
    assert deck.position(1.3) == pytest.approx(deck.position(np.array([1.3]))[0])
    z, v = deck.state(2.7)
    assert (z, v) == pytest.approx((deck.position(2.7), deck.velocity(2.7)))


def test_determinism_by_seed():
    a = DeckMotion.from_jonswap(2.0, 8.0, duration_s=30, seed=11)
    b = DeckMotion.from_jonswap(2.0, 8.0, duration_s=30, seed=11)
    c = DeckMotion.from_jonswap(2.0, 8.0, duration_s=30, seed=12)
    t = np.linspace(0, 30, 301)
    np.testing.assert_array_equal(a.position(t), b.position(t))
    assert not np.allclose(a.position(t), c.position(t))


def test_record_does_not_repeat_within_duration():
    # Without jitter the record is periodic with 1/df; from_spectrum keeps that beyond the duration
    deck = DeckMotion.from_jonswap(2.0, 8.0, duration_s=2000, seed=0, n_components=50, jitter=False)
    assert deck.repeat_period_s >= 2000
    df = np.diff(deck.freqs_hz)
    assert np.allclose(df, df[0])
    # and the periodicity is real: one period later the record is identical
    t = np.linspace(0, 50, 501)
    np.testing.assert_allclose(deck.position(t), deck.position(t + deck.repeat_period_s), atol=1e-8)
    assert DeckMotion.from_jonswap(2.0, 8.0, duration_s=30, seed=0).repeat_period_s == math.inf


def test_rayleigh_amplitudes_keep_energy_on_average():
    v = [DeckMotion.from_jonswap(2.0, 8.0, duration_s=60, seed=s, amplitudes="rayleigh").variance_m2()
         for s in range(200)]
    assert np.mean(v) == pytest.approx(0.25 * 0.995, rel=0.05)
    assert np.std(v) > 0.005  # they do vary, unlike deterministic amplitudes


def test_rao_unity_at_low_frequency_and_filters_short_waves():
    rao = HeaveRAO(natural_period_s=4.0, damping_ratio=0.3)
    f = np.array([1e-4, 0.25, 2.0])
    r = f * 4.0
    closed_form = 1 / np.sqrt((1 - r**2) ** 2 + (2 * 0.3 * r) ** 2)
    np.testing.assert_allclose(np.abs(rao.response(f)), closed_form, rtol=1e-12)
    assert abs(rao.response(f)[1]) == pytest.approx(1 / 0.6)  # resonance peak 1/(2 zeta)
    assert abs(rao.response(f)[2]) < 0.02
    with pytest.raises(ConfigError, match="rao.damping_ratio must be in"):
        HeaveRAO(4.0, 0.0)


def test_spectrum_stats_of_reference_case():
    st = spectrum_stats(F, jonswap_spectrum(F, 2.0, 8.0, 3.3))
    assert st.hs_m == pytest.approx(2.0, rel=3e-3)
    assert st.tp_s == pytest.approx(8.0, rel=1e-3)


def test_grid_sampling_by_rotation_matches_the_analytic_record():
    deck = DeckMotion.from_jonswap(3.25, 9.5, duration_s=40, seed=5)
    t0, dt, n = 12.8, 0.05, 64
    t = t0 + dt * np.arange(n)
    z, v, a = deck.on_grid(t0, dt, n)
    np.testing.assert_allclose(z, deck.position(t), atol=1e-12, rtol=0)
    np.testing.assert_allclose(v, deck.velocity(t), atol=1e-12, rtol=0)
    np.testing.assert_allclose(a, deck.acceleration(t), atol=1e-12, rtol=0)
    jerk = np.abs(np.gradient(deck.acceleration(np.linspace(0, 40, 40001)), 0.001))
    assert jerk.max() <= deck.jerk_bound()


def test_deck_batch_equals_each_records_grid_bit_for_bit():
    """The batched core's deck values are on_grid's, whatever rows, order, or revisits."""
    decks = [DeckMotion.from_jonswap(hs, tp, duration_s=30, seed=i)
             for i, (hs, tp) in enumerate([(1.0, 6.0), (2.5, 8.0), (3.25, 9.5), (4.0, 11.0)] * 10)]
    dt, n = 0.05, 64
    bank = DeckBatch(decks, dt)
    rng = np.random.default_rng(0)
    rows = np.concatenate([[35, 0, 7, 7], rng.permutation(40)[:33]])  # a row twice
    for t0, sub in ((0.0, rows), (64 * dt, rows[5:]), (3 * 64 * dt, rows[::-1])):
        z, a = bank.on_grid(sub, t0, n)
        for i, r in enumerate(sub):
            zr, _, ar = decks[r].on_grid(t0, dt, n)
            np.testing.assert_array_equal(z[i], zr)
            np.testing.assert_array_equal(a[i], ar)
    z1, _ = bank.on_grid(np.array([9]), 0.0, 5)
    np.testing.assert_array_equal(z1[0], decks[9].on_grid(0.0, dt, 5)[0])
    with pytest.raises(ValueError, match="one component count"):
        DeckBatch([decks[0], DeckMotion.from_jonswap(1.0, 6.0, duration_s=30, seed=1, n_components=50)], dt)


@pytest.mark.parametrize("n", [1, 2, 5, 61, 64, 65])
def test_grid_sampling_is_the_analytic_record_for_any_length(n):
    """The split rotation (j = pQ + q) for block lengths that are and are not squares."""
    deck = DeckMotion.from_jonswap(3.25, 9.5, duration_s=40, seed=7)
    for t0, dt in ((0.0, 0.05), (27.3, 0.02), (3.0, 0.2)):
        t = t0 + dt * np.arange(n)
        z, v, a = deck.on_grid(t0, dt, n)
        assert z.shape == v.shape == a.shape == (n,)
        np.testing.assert_allclose(z, deck.position(t), atol=1e-12, rtol=0)
        np.testing.assert_allclose(v, deck.velocity(t), atol=1e-12, rtol=0)
        np.testing.assert_allclose(a, deck.acceleration(t), atol=1e-12, rtol=0)


def test_suites_and_waves_accept_the_same_gamma_range():
    """suites.Condition repeats waves.GAMMA_RANGE (to stay numpy-free): the two must agree."""
    import pytest

    from dockbench.errors import ConfigError
    from dockbench.suites import parse_suite
    from dockbench.waves import GAMMA_RANGE, check_sea_state

    def suite(gamma):
        return parse_suite({"suite": {"name": "g"}, "conditions": [{"name": "c", "hs_m": 1.0, "tp_s": 8.0,
                                                                     "gamma": gamma}]})
    for g in GAMMA_RANGE:
        check_sea_state(1.0, 8.0, g)
        suite(g)
    for g in (GAMMA_RANGE[0] - 0.01, GAMMA_RANGE[1] + 0.01):
        with pytest.raises(ConfigError, match="gamma"):
            check_sea_state(1.0, 8.0, g)
        with pytest.raises(ConfigError, match="gamma"):
            suite(g)


@pytest.mark.parametrize("n", [0, 700, 3001])
def test_long_grids_stay_within_the_rotation_error_bound(n):
    """The grid's rotations err ~n x 1e-16 relative (the rounding of exp(i w dt) repeats at
    every step): still far below anything physical on long grids, and n = 0 is empty."""
    deck = DeckMotion.from_jonswap(3.25, 9.5, duration_s=400, seed=4)
    z, v, a = deck.on_grid(1.0, 0.01, n)
    t = 1.0 + 0.01 * np.arange(n)
    scale = float(np.sum(np.abs(deck.amplitudes_m)))
    for got, want, s in ((z, deck.position(t), scale), (v, deck.velocity(t), scale * deck._w.max()),
                         (a, deck.acceleration(t), scale * deck._w.max() ** 2)):
        assert got.shape == (n,)
        if n:
            assert np.max(np.abs(got - want)) <= 4 * n * 1e-16 * s


@pytest.mark.parametrize("options", [{}, {"jitter": False}, {"amplitudes": "rayleigh"},
                                     {"rao": HeaveRAO(8.0, 0.3)}])
def test_the_start_position_is_the_position_at_zero_bit_for_bit(options):
    """DeckMotion.start_position_m, made when a record is (for a stack of records at once by
    many_from_spectrum), is position(0.0) to the bit: scenarios take their start heights from it."""
    rngs = [np.random.default_rng(s) for s in range(40)]
    spectrum = lambda f: jonswap_spectrum(f, 3.0, 9.0, 3.3)  # noqa: E731
    decks = DeckMotion.many_from_spectrum(spectrum, fp_hz=1 / 9.0, duration_s=60.0, rngs=rngs, **options)
    decks.append(DeckMotion.from_spectrum(spectrum, fp_hz=1 / 9.0, duration_s=60.0,
                                          rng=np.random.default_rng(99), **options))
    decks.append(DeckMotion(decks[0].freqs_hz, decks[0].amplitudes_m, decks[0].phases_rad))
    for d in decks:
        assert type(d.start_position_m) is float
        assert d.start_position_m == d.position(0.0)
        assert not d.freqs_hz.flags.writeable and not d._aw2.flags.writeable
