"""Scenarios are pure functions of their key; streams are independent; splits disjoint."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from dockbench.errors import ConfigError
from dockbench.scenarios import make_scenario, scenario_keys


def _fingerprint(sc):
    return (sc.z0_m, sc.plant.mass_kg, sc.plant.drag_coeff, sc.controller_seed,
            sc.deck.phases_rad.tobytes(), sc.noise.tobytes())


def test_same_key_same_scenario(offshore_suite):
    a = make_scenario(offshore_suite, "ss4", 7)
    b = make_scenario(offshore_suite, "ss4", 7)
    assert _fingerprint(a) == _fingerprint(b)


def test_order_does_not_matter(offshore_suite):
    first = [_fingerprint(make_scenario(offshore_suite, k.condition, k.index))
             for k in scenario_keys(offshore_suite, episodes=3)]
    backwards = [_fingerprint(make_scenario(offshore_suite, k.condition, k.index))
                 for k in reversed(scenario_keys(offshore_suite, episodes=3))]
    assert first == backwards[::-1]


def test_named_streams_are_independent(offshore_suite):
    # Turning sensor noise off (or changing it) must not move the waves or the dynamics draw.
    quiet = dataclasses.replace(offshore_suite, sensors=dataclasses.replace(
        offshore_suite.sensors, height_noise_m=0.0, velocity_noise_mps=0.1))
    a, b = make_scenario(offshore_suite, "ss3", 2), make_scenario(quiet, "ss3", 2)
    np.testing.assert_array_equal(a.deck.phases_rad, b.deck.phases_rad)
    assert (a.plant.mass_kg, a.z0_m) == (b.plant.mass_kg, b.z0_m)
    assert np.all(b.noise[:, 0] == 0.0)
    np.testing.assert_allclose(b.noise[:, 1], a.noise[:, 1])
    np.testing.assert_allclose(b.noise[:, 2], 2 * a.noise[:, 2])


def test_conditions_and_indices_differ(offshore_suite):
    a = make_scenario(offshore_suite, "ss4", 0)
    b = make_scenario(offshore_suite, "ss4", 1)
    c = make_scenario(offshore_suite, "ss5", 0)
    assert len({a.deck.phases_rad[0], b.deck.phases_rad[0], c.deck.phases_rad[0]}) == 3


def test_train_and_eval_never_share_a_scenario(offshore_suite):
    evals = {_fingerprint(make_scenario(offshore_suite, "ss4", i, "eval"))[4] for i in range(50)}
    trains = {_fingerprint(make_scenario(offshore_suite, "ss4", i, "train"))[4] for i in range(50)}
    assert not evals & trains


def test_hidden_draws_are_hidden(offshore_suite):
    sc = make_scenario(offshore_suite, "ss4", 5)
    spec = sc.episode_spec()
    assert spec.plant.mass_kg == offshore_suite.dynamics.mass_kg != sc.plant.mass_kg
    assert spec.deck_oracle is None
    oracle = sc.episode_spec(privileged=True).deck_oracle  # the exact deck, as a copy of its own
    assert oracle is not sc.deck and oracle.state(3.7) == sc.deck.state(3.7)
    assert oracle.start_position_m == sc.deck.start_position_m
    lo = offshore_suite.randomization.mass_rel
    assert abs(sc.plant.mass_kg / offshore_suite.dynamics.mass_kg - 1) <= lo
    assert 2.5 <= sc.h0_m <= 3.5


def test_seed_changes_everything(offshore_suite):
    other = offshore_suite.with_overrides(seed=1)
    assert _fingerprint(make_scenario(other, "ss4", 0)) != _fingerprint(make_scenario(offshore_suite, "ss4", 0))


def test_bad_keys(offshore_suite):
    with pytest.raises(ConfigError, match="split must be one of eval, train, got 'test'"):
        make_scenario(offshore_suite, "ss4", 0, "test")
    with pytest.raises(ConfigError, match="scenario index must be an integer >= 0, got -1"):
        make_scenario(offshore_suite, "ss4", -1)


def test_the_deck_record_is_read_only_but_the_callers_arrays_are_not(smoke_suite):
    """Scenarios are shared by every controller of a run and the deck is handed to privileged
    ones: none may change the sea the next controller lands on."""
    import numpy as np
    import pytest

    from dockbench.waves import DeckMotion

    sc = make_scenario(smoke_suite, "ss3", 0)
    deck = sc.episode_spec(privileged=True).deck_oracle
    for name in ("freqs_hz", "amplitudes_m", "phases_rad"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(deck, name)[:] = 0.0
    f = np.array([0.1, 0.2])
    DeckMotion(f, [1.0, 2.0], [0.0, 1.0])
    f[0] = 0.3  # the record took a copy


def test_sensor_noise_drawn_as_needed_equals_drawing_it_all(smoke_suite):
    """Rows drawn a block at a time are the rows of one full draw from the sensors stream,
    and a short episode draws a fraction of them."""
    import numpy as np

    from dockbench.episode import run_episode
    from dockbench.scenarios import _stream
    from tests.fixtures.user_controllers import SimplePD

    sc = make_scenario(smoke_suite, "ss5", 1)
    s = smoke_suite.sensors
    full = _stream(smoke_suite, "eval", "ss5", 1, "sensors").standard_normal((smoke_suite.max_steps + 1, 3))
    full *= np.array([s.height_noise_m, s.altitude_noise_m, s.velocity_noise_mps])
    lazy = make_scenario(smoke_suite, "ss5", 1).sensor_noise
    parts = [lazy.block(0, 5), lazy.block(5, 200), lazy.head(smoke_suite.max_steps + 1)[205:]]
    assert np.array_equal(np.concatenate(parts), full)
    assert np.array_equal(sc.noise, full) and not sc.noise.flags.writeable
    tail = lazy.block(smoke_suite.max_steps - 1, 4)
    assert np.array_equal(tail[:2], full[-2:]) and np.isnan(tail[2:]).all()
    fresh = make_scenario(smoke_suite, "ss5", 1)
    res = run_episode(fresh, SimplePD())
    assert res.landed and fresh.sensor_noise._drawn.shape[0] < smoke_suite.max_steps + 1


def test_an_interrupted_noise_draw_leaves_the_stream_where_it_was(smoke_suite):
    """The episode's wall-clock alarm can land inside a draw; the scenario is cached for the
    next controller, whose noise must still be the full draw's."""
    import numpy as np
    import pytest

    from dockbench.scenarios import SensorNoise

    sc = make_scenario(smoke_suite, "ss3", 2)
    real = sc.sensor_noise._rng

    class Interrupted:  # advances the stream, then is interrupted
        bit_generator = real.bit_generator

        def standard_normal(self, shape):
            real.standard_normal(shape)
            raise KeyboardInterrupt

    noise = SensorNoise(Interrupted(), sc.sensor_noise._sigma, sc.sensor_noise.rows)
    with pytest.raises(KeyboardInterrupt):
        noise.head(10)
    noise._rng = real
    assert np.array_equal(noise.head(300), make_scenario(smoke_suite, "ss3", 2).noise[:300])


@pytest.mark.parametrize("seed", [0, 1, 2**32 - 1, 2**32 + 5, 2**63 - 1])
@pytest.mark.parametrize("index", [0, 7, 2**32 + 1])
def test_streams_are_the_documented_seed_sequences(offshore_suite, seed, index):
    """The streams are built from entropy words (faster than numpy's spawn-key path); they
    must be the generators of ``SeedSequence(seed, spawn_key=(split, crc32, index, stream))``
    that the module documents, or every stored run would silently change its scenarios."""
    import zlib

    from dockbench.scenarios import SPLITS, STREAMS, _stream

    suite = offshore_suite.with_overrides(seed=seed)
    for split in SPLITS:
        for stream in STREAMS:
            key = (SPLITS[split], zlib.crc32(b"ss4"), index, STREAMS[stream])
            documented = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))
            ours = _stream(suite, split, "ss4", index, stream)
            assert ours.bit_generator.state == documented.bit_generator.state, (split, stream)
            assert np.array_equal(ours.random(4), documented.random(4))


def _everything(sc):
    d = sc.deck
    return (sc.key, sc.condition, sc.plant, sc.nominal, sc.z0_m, sc.vz0_mps, sc.controller_seed,
            d.repeat_period_s, *(a.tobytes() for a in (d.freqs_hz, d.amplitudes_m, d.phases_rad, d._w, d._aw, d._aw2)),
            sc.sensor_noise.head(7).tobytes(), sc.noise.tobytes())


@pytest.mark.parametrize("section, changes", [
    (None, {}), ("waves", {"jitter": False}), ("waves", {"amplitudes": "rayleigh"}),
    ("waves", {"rao_natural_period_s": 8.0, "rao_damping_ratio": 0.3}),
    ("initial", {"reference": "msl", "height_m": (9.0, 12.0)}), ("seed", {"seed": 2**63 - 1})])
def test_scenarios_built_together_are_the_ones_built_alone(offshore_suite, section, changes):
    """make_scenarios seeds the streams with its own vectorised SeedSequence and evaluates
    each sea state's spectrum once: every field must still be make_scenario's, bit for bit
    (the batched harness builds its scenarios this way, the one-episode path the other)."""
    from dockbench.scenarios import ScenarioKey, make_scenarios
    from dockbench.waves import DeckMotion

    suite = offshore_suite
    if section == "seed":
        suite = suite.with_overrides(**changes)
    elif section:
        suite = dataclasses.replace(suite, **{section: dataclasses.replace(getattr(suite, section), **changes)})
    keys = (scenario_keys(suite, episodes=12) + scenario_keys(suite, "train", episodes=3)
            + [ScenarioKey("ss4", 2**32 + 9), ScenarioKey("ss3", 2**64 + 1, "train"), ScenarioKey("ss4", 5)])
    together = make_scenarios(suite, keys)
    alone = [make_scenario(suite, k.condition, k.index, k.split) for k in keys]
    assert [_everything(a) for a in alone] == [_everything(b) for b in together]
    for sc in together[:6]:  # the derived arrays, made in bulk, are DeckMotion's own
        d = sc.deck
        own = DeckMotion(d.freqs_hz, d.amplitudes_m, d.phases_rad, repeat_period_s=d.repeat_period_s)
        assert [a.tobytes() for a in (own._w, own._aw, own._aw2)] == [a.tobytes() for a in (d._w, d._aw, d._aw2)]
    # the sensors stream, kept as a state, goes on drawing the same rows past its first block
    assert np.array_equal(together[0].sensor_noise.head(suite.max_steps + 1), alone[0].noise)
    assert make_scenarios(suite, []) == []


def test_scenarios_built_together_refuse_what_make_scenario_refuses(offshore_suite):
    from dockbench.scenarios import ScenarioKey, make_scenarios

    for key, match in [(ScenarioKey("ss4", -1), "index"), (ScenarioKey("ss9", 0), "ss9"),
                       (ScenarioKey("ss4", 0, "test"), "split")]:
        with pytest.raises(ConfigError, match=match):
            make_scenarios(offshore_suite, [*scenario_keys(offshore_suite, episodes=2), key])  # built together


def test_vectorised_seeding_is_numpys():
    """_pcg64_seeds re-implements SeedSequence's mixing and PCG64's seeding for many
    entropy arrays at once: it must give numpy's generator state for any words."""
    from dockbench.scenarios import _pcg64_seeds, _state_dict

    rng = np.random.default_rng(11)
    for length in (4, 5, 8, 9, 10, 13):
        entropy = rng.integers(0, 2**32, size=(200, length), dtype=np.uint64)
        entropy[:5] = [0] * length  # zero words and the extremes
        entropy[5:10] = [2**32 - 1] * length
        for row, seed in zip(entropy, _pcg64_seeds(entropy)):
            state = _state_dict(*seed)
            assert state == np.random.PCG64(np.random.SeedSequence(row.astype(np.uint32))).state, row
    with pytest.raises(ValueError, match="entropy"):
        _pcg64_seeds(np.zeros((3, 2), dtype=np.uint64))


def test_scenarios_share_their_suites_constants(offshore_suite):
    """The nominal plant and the sensor sigmas' tiling over a noise record (14 kB) are the
    suite's, shared by its scenarios however they are built (one each cost a 10 000-scenario
    batch ~140 MB)."""
    from dockbench.scenarios import make_scenarios

    one_by_one = [make_scenario(offshore_suite, "ss4", i) for i in range(3)]
    together = make_scenarios(offshore_suite, scenario_keys(offshore_suite, episodes=3))
    for sc in one_by_one[1:] + together:
        assert sc.sensor_noise._flat_sigma is one_by_one[0].sensor_noise._flat_sigma
        assert sc.nominal is one_by_one[0].nominal


def test_scalar_draws_are_numpys_generator():
    """_ScalarStream re-implements PCG64's output, numpy's doubles and 32-bit words,
    uniform and integers (Lemire's rejection) for a scenario's few scalar draws: each must be
    the value numpy's Generator gives from the same state, in the same order -- rejections
    (a bound just above 2^31 rejects ~half the words), both halves of a 64-bit output, and
    uniforms after integers included."""
    from dockbench.scenarios import _ScalarStream

    rng = np.random.default_rng(5)
    bounds = [2**31 - 1, 2**31 + 1, 3, 1, 2**32, 2**32 - 1, 1000]
    for case in range(300):
        g = np.random.Generator(np.random.PCG64(rng.integers(0, 2**63)))
        ours = _ScalarStream.of(g)
        lo, hi = sorted(rng.normal(0.0, 10.0 ** rng.integers(-3, 4), 2).tolist())
        ops = rng.integers(0, 3, size=6).tolist()
        for op in ops:
            if op == 0:
                assert ours.uniform(lo, hi, 2) == g.uniform(lo, hi, 2).tolist(), case
            elif op == 1:
                assert ours.uniform(lo, hi, 1)[0] == float(g.uniform(lo, hi)), case
            else:
                high = bounds[case % len(bounds)]
                assert ours.integer(high) == int(g.integers(0, high)), (case, high)
    with pytest.raises(ValueError, match="high"):
        _ScalarStream(1, 1).integer(2**32 + 1)
    g = np.random.Generator(np.random.PCG64(1))
    g.integers(0, 10, dtype=np.uint32)  # leaves half an output buffered
    with pytest.raises(ValueError, match="buffered"):
        _ScalarStream.of(g)


def test_an_interrupted_noise_draw_from_a_state_leaves_the_stream_where_it_was(smoke_suite):
    """A scenario built by make_scenarios keeps its sensors stream as a state: a draw that
    is interrupted must not move it either."""
    from dockbench import scenarios
    from dockbench.scenarios import ScenarioKey, make_scenarios

    sc = make_scenarios(smoke_suite, [ScenarioKey("ss3", i) for i in range(8)])[2]  # together: state kept
    assert sc.sensor_noise._rng is None
    real = scenarios._scratch_generator()

    class Interrupted:  # advances the scratch stream, then is interrupted
        bit_generator = real.bit_generator

        def standard_normal(self, shape):
            real.standard_normal(shape)
            raise KeyboardInterrupt

    scenarios._SCRATCH.generator = Interrupted()
    try:
        with pytest.raises(KeyboardInterrupt):
            sc.sensor_noise.head(10)
    finally:
        scenarios._SCRATCH.generator = real
    assert np.array_equal(sc.sensor_noise.head(300), make_scenario(smoke_suite, "ss3", 2).noise[:300])


def test_noise_drawn_block_by_block_from_a_kept_state_is_the_full_draw(smoke_suite):
    """A kept state is never advanced: each extension draws again from it (the rows drawn
    before come out again), so a batch's blocks, in any order of extension, give the full
    draw's rows, and the state stays the one the scenario was built with."""
    from dockbench.scenarios import ScenarioKey, make_scenarios

    keys = [ScenarioKey("ss5", i) for i in range(8)]
    noise, full = make_scenarios(smoke_suite, keys)[1].sensor_noise, make_scenario(smoke_suite, "ss5", 1).noise
    assert noise._rng is None  # built together: the state is kept
    state = copy.deepcopy(noise._state)
    seen = [noise.block(b * 64, 64) for b in range((smoke_suite.max_steps + 64) // 64)]
    assert noise._drawn.shape[0] == noise.rows and noise._state == state
    got = np.concatenate(seen)
    assert np.array_equal(got[:noise.rows], full) and np.isnan(got[noise.rows:]).all()
    again = make_scenarios(smoke_suite, keys)[1].sensor_noise
    assert np.array_equal(again.block(200, 5), full[200:205])  # one jump past the first 128 rows
    assert np.array_equal(again.head(130), full[:130])


def test_facts_made_together_are_the_facts_made_alone(offshore_suite, smoke_suite):
    """The harness makes the store's facts of a batch of scenarios together: a stored row
    must not depend on whether its scenario was built in a batch or alone (a crashed
    worker's episode gets its facts from the driver, one at a time)."""
    from dockbench.scenarios import make_scenarios, scenario_facts
    from dockbench.waves import decks_on_grid

    other = dataclasses.replace(  # another grid of the facts, another component count
        smoke_suite, success=dataclasses.replace(smoke_suite.success, time_limit_s=17.0),
        waves=dataclasses.replace(smoke_suite.waves, n_components=203))
    scs = make_scenarios(offshore_suite, scenario_keys(offshore_suite, episodes=25))
    scs += make_scenarios(other, scenario_keys(other, episodes=5))
    scs = scs[::2] + scs[1::2]  # the groups interleaved
    assert {sc.deck.freqs_hz.size for sc in scs} == {200, 203}
    assert scenario_facts(scs) == [sc.facts() for sc in scs]
    assert scenario_facts([]) == []
    grid = decks_on_grid([sc.deck for sc in scs[:40]], 0.5, 0.02, 77)  # 40 records in one call
    for sc, g in zip(scs[:40], grid):
        assert np.array_equal(np.array(sc.deck.on_grid(0.5, 0.02, 77)), g)


PINNED = {("ss2", 0): (521485956, "0x1.4719fcd9b073ap+1"), ("ss5", 49): (291237792, "0x1.2a32621be25c1p+0"),
          ("ss4", 3): (434698115, "0x1.6eccd6a989611p+2")}  # made at b41eb53, before make_scenarios
PINNED_PLANTS = {("ss2", 0): ("0x1.6e3abe627d64bp+0", "0x1.32b8f1685725cp-3"),
                 ("ss5", 49): ("0x1.6f2393ef86591p+0", "0x1.500da94074f19p-3"),
                 ("ss4", 3): ("0x1.74cffdd52b8f7p+0", "0x1.4fd3c055c3a66p-3")}  # mass, drag: made at 2dc4867


def test_scenario_draws_are_pinned(offshore_suite):
    """Both builders share the drawing code, so they could drift together: pin a few draws
    that are exact on any machine (integers, and uniform phases times 2 pi)."""
    from dockbench.scenarios import ScenarioKey, make_scenarios

    keys = [ScenarioKey("ss2", 0), ScenarioKey("ss5", 49), ScenarioKey("ss4", 3, "train")]
    together = make_scenarios(offshore_suite, keys + scenario_keys(offshore_suite, episodes=2))[:3]
    for sc in [make_scenario(offshore_suite, k.condition, k.index, k.split) for k in keys] + together:
        assert (sc.controller_seed, sc.deck.phases_rad[0].hex()) == PINNED[(sc.key.condition, sc.key.index)]
        # the dynamics stream's two uniforms, in order (IEEE arithmetic from there: exact anywhere)
        assert (sc.plant.mass_kg.hex(), sc.plant.drag_coeff.hex()) == PINNED_PLANTS[(sc.key.condition, sc.key.index)]


def test_a_spectrum_of_the_wrong_shape_is_refused():
    from dockbench.waves import DeckMotion

    rng = np.random.default_rng(0)
    with pytest.raises(ConfigError, match="one value per frequency"):
        DeckMotion.from_spectrum(lambda f: 1.0, fp_hz=0.1, duration_s=10.0, rng=rng)
    with pytest.raises(ConfigError, match="one value per frequency"):
        DeckMotion.many_from_spectrum(lambda f: f[0], fp_hz=0.1, duration_s=10.0, rngs=[rng, rng])


def test_a_few_keys_are_built_one_at_a_time_and_many_together(offshore_suite):
    """Below _TOGETHER_MIN keys the vectorised seeding costs more than it saves: those are
    make_scenario's own (a generator per stream); from it on, the sensors stream is a state."""
    from dockbench.scenarios import _TOGETHER_MIN, make_scenarios

    few = make_scenarios(offshore_suite, scenario_keys(offshore_suite, episodes=1)[:_TOGETHER_MIN - 1])
    many = make_scenarios(offshore_suite, scenario_keys(offshore_suite, episodes=2)[:_TOGETHER_MIN])
    assert all(sc.sensor_noise._rng is not None for sc in few)
    assert all(sc.sensor_noise._rng is None for sc in many)
