"""Scenarios: a pure function of (suite, condition, index, split).

Owns: turning a suite entry into one concrete landing problem -- the deck record, the hidden
dynamics draw, the start state, the sensor-noise sequence -- from named random streams, and
what a controller is allowed to know about it (:meth:`Scenario.episode_spec`). Does not own:
running it (``dockbench.simulation``, ``dockbench.harness``).

Common random numbers: every controller faces the identical scenario for a key, whatever
the order, process or backend, because each scenario draws from its own
``SeedSequence(suite.seed, spawn_key=(split, crc32(condition), index, stream))``. Streams are
named and numbered once (``STREAMS``): adding a noise source takes a new number and never
shifts the waves. Evaluation and training scenarios differ in the split component, so their
seeds never overlap.
"""

from __future__ import annotations

import functools
import threading
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from dockbench.controller import EpisodeSpec
from dockbench.dynamics import PlantParams
from dockbench.errors import ConfigError
from dockbench.suites import Condition, Suite
from dockbench.waves import DeckMotion, HeaveRAO, decks_on_grid, jonswap_spectrum

__all__ = ["ScenarioKey", "Scenario", "SensorNoise", "make_scenario", "make_scenarios", "scenario_facts",
           "scenario_keys", "STREAMS", "SPLITS"]

SPLITS = {"eval": 0, "train": 1}
"""The splits and their number in a scenario's spawn key (so their seeds never overlap)."""
STREAMS = {"waves": 0, "sensors": 1, "initial": 2, "dynamics": 3, "controller": 4}
"""The named random streams of a scenario and their fixed numbers (a new source takes a new one)."""


def _uint32_words(n: int) -> list[int]:
    """``n`` >= 0 as numpy's SeedSequence reads an int: 32-bit words, least significant first."""
    words = [n & 0xFFFFFFFF]
    n >>= 32
    while n:
        words.append(n & 0xFFFFFFFF)
        n >>= 32
    return words


def _key_words(suite: Suite, split: str, condition: str, index: int) -> list[int]:
    """The entropy words of ``SeedSequence(suite.seed, spawn_key=(split, crc32, index, ...))``
    up to the stream number: the seed padded to the pool's 4 words, then the spawn key.

    ``SeedSequence(words + [stream])`` has the identical pool, hence identical streams (numpy
    assembles exactly this array when a spawn key is given; tested against the spawn_key
    form), and cheaper: numpy coerces a spawn-key tuple element by element in Python.
    """
    seed = _uint32_words(suite.seed)
    seed += [0] * (4 - len(seed))
    return seed + [SPLITS[split], zlib.crc32(condition.encode("utf-8")), *_uint32_words(index)]


def _stream(suite: Suite, split: str, condition: str, index: int, stream: str,
            words: list[int] | None = None) -> np.random.Generator:
    """The generator of ``stream`` (``words``: :func:`_key_words` of the same arguments)."""
    if words is None:
        words = _key_words(suite, split, condition, index)
    entropy = np.array([*words, STREAMS[stream]], dtype=np.uint32)
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(entropy)))


# numpy's SeedSequence (numpy/random/bit_generator.pyx: hashmix, mix, mix_entropy,
# generate_state) and PCG64's seeding (pcg64.h: pcg_setseq_128_srandom_r), vectorised over
# many entropy arrays for :func:`make_scenarios`; held to numpy's own by tests/test_scenarios.py
_INIT_A, _MULT_A, _INIT_B, _MULT_B = 0x43B0D7E5, 0x931E8875, 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R, _POOL = 0xCA01F9DD, 0x4973F715, 4
_PCG_MULT, _M128 = 0x2360ED051FC65DA44385DF649FCCF645, (1 << 128) - 1
_M32 = np.uint64(0xFFFFFFFF)


def _state_dict(state: int, inc: int) -> dict:
    """``PCG64().state`` of a generator at (state, inc) with no buffered 32-bit word."""
    return {"bit_generator": "PCG64", "state": {"state": state, "inc": inc}, "has_uint32": 0, "uinteger": 0}


def _pcg64_seeds(entropy: np.ndarray) -> list[tuple[int, int]]:
    """The (state, increment) of ``PCG64(SeedSequence(row))`` for every row of ``entropy``
    ((m, L) unsigned integers, each a 32-bit word, L >= 4), at ~1 us a row where numpy takes
    ~9 (its SeedSequence and seeding run per generator).

    The 32-bit arithmetic runs in uint64 columns masked to 32 bits (the products of two
    32-bit words fit), so nothing overflows and no error state is touched.
    """
    e = np.asarray(entropy, dtype=np.uint64)
    if e.ndim != 2 or e.shape[1] < _POOL:
        raise ValueError(f"entropy must be (m, >= {_POOL}) words, got shape {e.shape}")
    hc = _INIT_A

    def hashmix(v):
        nonlocal hc
        v = v ^ np.uint64(hc)
        hc = (hc * _MULT_A) & 0xFFFFFFFF
        v = (v * np.uint64(hc)) & _M32
        return v ^ (v >> np.uint64(16))

    def mix(x, y):
        r = (np.uint64(_MIX_L) * x - np.uint64(_MIX_R) * y) & _M32  # wraps mod 2^64, then masked
        return r ^ (r >> np.uint64(16))

    pool = [hashmix(e[:, i]) for i in range(_POOL)]
    for src in range(_POOL):
        for dst in range(_POOL):
            if src != dst:
                pool[dst] = mix(pool[dst], hashmix(pool[src]))
    for src in range(_POOL, e.shape[1]):
        for dst in range(_POOL):
            pool[dst] = mix(pool[dst], hashmix(e[:, src]))
    hb, words = _INIT_B, []
    for i in range(8):  # generate_state(4, uint64): eight 32-bit words, low word first
        v = pool[i % _POOL] ^ np.uint64(hb)
        hb = (hb * _MULT_B) & 0xFFFFFFFF
        v = (v * np.uint64(hb)) & _M32
        words.append(v ^ (v >> np.uint64(16)))
    s0, s1, i0, i1 = ((words[2 * i] | (words[2 * i + 1] << np.uint64(32))).tolist() for i in range(4))
    out = []
    for a, b, c, d in zip(s0, s1, i0, i1):
        inc = ((((c << 64) | d) << 1) | 1) & _M128
        out.append((((inc + ((a << 64) | b)) * _PCG_MULT + inc) & _M128, inc))  # step from 0, add, step
    return out


_M64, _2M53 = (1 << 64) - 1, 1.0 / 9007199254740992.0


class _ScalarStream:
    """The first few draws of a stream whose PCG64 state is (state, inc), the values
    ``Generator.uniform`` and ``Generator.integers`` give, in Python integer arithmetic: a
    scenario's dynamics, start and controller-seed draws are four numbers from three streams,
    where handing each stream's state to a generator and calling it cost ~4-5 us a stream.

    numpy's steps (``pcg64.h``, ``distributions.c``): an output steps the 128-bit LCG and
    rotates the xor of its halves (XSL-RR); a double is ``(x >> 11) / 2^53``; a 32-bit word is
    an output's low half, then its high half; ``uniform(lo, hi)`` is ``lo + (hi - lo) u``;
    ``integers(0, high)`` (high <= 2^32) is Lemire's multiply-and-reject on 32-bit words.
    Both scenario builders draw through this class, so they agree on any machine; held to
    numpy's generator by ``tests/test_scenarios.py``.
    """

    __slots__ = ("_state", "_inc", "_half")

    def __init__(self, state: int, inc: int):
        self._state, self._inc, self._half = state, inc, None

    @classmethod
    def of(cls, rng: np.random.Generator) -> _ScalarStream:
        """The stream of a (PCG64) generator from where it stands; the generator is not moved."""
        st = rng.bit_generator.state
        if st["bit_generator"] != "PCG64" or st["has_uint32"]:
            raise ValueError("_ScalarStream follows a PCG64 generator with no buffered 32-bit word")
        return cls(st["state"]["state"], st["state"]["inc"])

    def _next64(self) -> int:
        s = self._state = (self._state * _PCG_MULT + self._inc) & _M128
        x = ((s >> 64) ^ s) & _M64
        r = s >> 122
        return ((x >> r) | (x << (-r & 63))) & _M64

    def _next32(self) -> int:
        if self._half is not None:
            v, self._half = self._half, None
            return v
        x = self._next64()
        self._half = x >> 32
        return x & 0xFFFFFFFF

    def uniform(self, lo: float, hi: float, n: int) -> list[float]:
        """``Generator.uniform(lo, hi, n).tolist()``."""
        lo, span = float(lo), float(hi) - float(lo)
        return [lo + span * ((self._next64() >> 11) * _2M53) for _ in range(n)]

    def integer(self, high: int) -> int:
        """``int(Generator.integers(0, high))`` for 1 <= high <= 2^32."""
        if not 1 <= high <= 1 << 32:
            raise ValueError(f"integer needs 1 <= high <= 2^32, got {high}")
        rng = high - 1
        if rng == 0:
            return 0
        if rng == 0xFFFFFFFF:
            return self._next32()
        excl = rng + 1
        m = self._next32() * excl
        if (m & 0xFFFFFFFF) < excl:
            threshold = (0xFFFFFFFF - rng) % excl
            while (m & 0xFFFFFFFF) < threshold:
                m = self._next32() * excl
        return m >> 32


_SCRATCH = threading.local()


def _scratch_generator() -> np.random.Generator:
    """This thread's generator for drawing from a stream given by its state (setting a state
    costs ~1 us, making a generator ~7)."""
    g = getattr(_SCRATCH, "generator", None)
    if g is None:
        g = _SCRATCH.generator = np.random.Generator(np.random.PCG64())
    return g


def _at(state: dict) -> np.random.Generator:
    g = _scratch_generator()
    g.bit_generator.state = state
    return g


@dataclass(frozen=True, order=True)
class ScenarioKey:
    """Identifies a scenario within a suite."""

    condition: str
    """Name of the suite's condition (sea state)."""
    index: int
    """Index of the scenario within the condition, >= 0."""
    split: str = "eval"
    """``"eval"`` or ``"train"`` (a key of :data:`SPLITS`)."""

    def __str__(self) -> str:
        base = f"{self.condition}/{self.index}"
        return base if self.split == "eval" else f"{self.split}:{base}"


class SensorNoise:
    """A scenario's measurement errors, drawn from its sensors stream as far as they are used.

    Row k (step k) is [height, altitude, velocity] errors, standard normal times the suite's
    sigmas. numpy fills a standard-normal array value after value from the stream, so the
    first n rows are the same whether n or all max_steps + 1 rows are drawn (tested); an
    episode that lands after 100 steps draws ~128 rows, not 601.
    """

    __slots__ = ("rows", "_rng", "_state", "_sigma", "_flat_sigma", "_drawn")

    def __init__(self, rng: np.random.Generator | dict, sigma: np.ndarray, rows: int,
                 flat_sigma: np.ndarray | None = None):
        """Hold the scenario's sensors stream; nothing is drawn until :meth:`head` asks.

        Args:
            rng: the sensors stream, as a generator or as its ``bit_generator.state`` (then
                drawn through this thread's scratch generator from that state, which is kept
                as it is).
            sigma: Standard deviations of the [height (m), altitude (m), velocity (m/s)]
                errors, shape ``(3,)``.
            rows: Number of rows of the record (max_steps + 1).
            flat_sigma: ``np.tile(sigma, rows)``, if the caller shares one among scenarios.
        """
        self.rows, self._sigma = int(rows), sigma
        self._flat_sigma = np.tile(sigma, self.rows) if flat_sigma is None else flat_sigma
        self._rng, self._state = (None, rng) if isinstance(rng, dict) else (rng, None)
        self._drawn = np.empty((0, 3))

    def head(self, n: int) -> np.ndarray:
        """Rows 0 .. min(n, rows) - 1 (read-only).

        Args:
            n: Number of rows wanted from the start.

        Returns:
            Read-only array of shape ``(min(n, rows), 3)``: errors in m, m, m/s.
        """
        n = min(int(n), self.rows)
        have = self._drawn.shape[0]
        if n > have:
            total = min(self.rows, max(n, 2 * have, 128))
            if self._rng is None:
                # a kept state is never advanced: each extension draws again from it, and
                # since numpy fills value after value the rows drawn before come out again.
                # That costs an episode longer than 128 steps a second draw and saves every
                # episode reading the stream's state back (~1.7 us); an interrupted draw
                # leaves nothing changed
                drawn = _at(self._state).standard_normal(3 * total)  # the (total, 3) array's values, in order
                drawn *= self._flat_sigma[:3 * total]  # row by row times sigma, contiguously
                drawn = drawn.reshape(total, 3)
            else:
                # an interrupted draw (e.g. the episode's wall-clock alarm) leaves the stream
                # where it was, or the cached scenario's next rows would shift
                g, m = self._rng, total - have
                before = g.bit_generator.state
                try:
                    more = g.standard_normal(3 * m)
                    more *= self._flat_sigma[3 * have:3 * total]
                    drawn = np.concatenate([self._drawn, more.reshape(m, 3)])
                except BaseException:
                    g.bit_generator.state = before
                    raise
            drawn.setflags(write=False)
            self._drawn = drawn
        return self._drawn[:n]

    def block(self, start: int, n: int) -> np.ndarray:
        """Rows start .. start + n - 1, NaN past the last row: shape (n, 3).

        Args:
            start: First row (step index).
            n: Number of rows.

        Returns:
            Array of shape ``(n, 3)``: errors in m, m, m/s, NaN past the last row.
        """
        if start + n <= self._drawn.shape[0]:  # drawn already (the batched core's every other block)
            return self._drawn[start:start + n]
        rows = self.head(start + n)[start:]
        if rows.shape[0] == n:
            return rows
        out = np.full((n, 3), np.nan)
        out[:rows.shape[0]] = rows
        return out


@dataclass(frozen=True)
class Scenario:
    """One landing problem. Build with :func:`make_scenario` (or many with :func:`make_scenarios`)."""

    suite: Suite
    key: ScenarioKey
    condition: Condition
    plant: PlantParams
    """True plant of this scenario (hidden from controllers)."""
    nominal: PlantParams
    """What controllers are told."""
    z0_m: float
    """UAV altitude at t = 0, in m above mean sea level."""
    vz0_mps: float
    """UAV vertical velocity at t = 0, in m/s."""
    deck: DeckMotion
    """The deck's heave record (hidden from controllers unless privileged)."""
    sensor_noise: SensorNoise
    """The measurement errors, drawn as the episode reaches them (see :attr:`noise`)."""
    controller_seed: int
    """Seed handed to the controller in its episode spec, in [0, 2^31 - 1)."""

    @property
    def noise(self) -> np.ndarray:
        """(max_steps + 1, 3) measurement errors for [height, altitude, velocity] (row k at
        step k), read-only."""
        return self.sensor_noise.head(self.sensor_noise.rows)

    @property
    def dt_s(self) -> float:
        """The control period, in s (the suite's ``dynamics.dt_s``)."""
        return self.suite.dynamics.dt_s

    @cached_property
    def h0_m(self) -> float:
        """Relative height at t = 0, in m (UAV altitude minus deck position)."""
        return self.z0_m - self.deck.start_position_m

    def episode_spec(self, *, privileged: bool = False) -> EpisodeSpec:
        """What a controller is told at reset (the deck only if ``privileged``): a spec of its
        own each call, holding copies -- a controller that changes what it is handed (frozen
        dataclasses yield to ``object.__setattr__``) changes neither the suite's nominal
        plant and reference, which every scenario shares, nor this scenario's deck.

        Args:
            privileged: Include a copy of the exact deck motion (``deck_oracle``).

        Returns:
            A new spec: the nominal plant, limits, sensor noise levels, sea state, initial
                height (middle of the suite's range), reference, controller seed and, if
                privileged, the deck.
        """
        s = self.suite
        lo, hi = s.initial.height_m
        return EpisodeSpec(
            dt_s=s.dynamics.dt_s, plant=_copied(self.nominal),
            u_min_mps2=s.dynamics.u_min_mps2, u_max_mps2=s.dynamics.u_max_mps2,
            delta_u_mps2=s.dynamics.delta_u_mps2,
            time_limit_s=s.success.time_limit_s,
            impact_velocity_max_mps=s.success.impact_velocity_max_mps,
            height_noise_m=s.sensors.height_noise_m, altitude_noise_m=s.sensors.altitude_noise_m,
            velocity_noise_mps=s.sensors.velocity_noise_mps, latency_steps=s.sensors.latency_steps,
            hs_m=self.condition.hs_m, tp_s=self.condition.tp_s, gamma=self.condition.gamma,
            initial_height_m=0.5 * (lo + hi),
            reference=_copied(s.reference),
            seed=self.controller_seed,
            deck_oracle=self.deck.copy() if privileged else None,
            rao_natural_period_s=s.waves.rao_natural_period_s, rao_damping_ratio=s.waves.rao_damping_ratio,
        )

    def facts(self) -> dict:
        """The store's row of this scenario: its key and :meth:`metadata`.

        Returns:
            ``{"condition", "scenario", "split", **metadata}``.
        """
        return scenario_facts([self])[0]

    def metadata(self) -> dict:
        """Scenario facts for the store (hidden draws included, for analysis after the run).

        Returns:
            ``hs_m``, ``tp_s``, ``gamma``, ``mass_kg``, ``drag_coeff``, ``h0_m``, and the
                standard deviations of the deck's position (``deck_sigma_m``, m) and rate
                (``deck_rate_sigma_mps``, m/s) sampled about every second over the episode's
                time limit.
        """
        return _metadata([self])[0]


def _copied(value):
    """A shallow copy of a dataclass of scalars (``copy.copy``'s result, at a tenth of its
    cost: specs are made per episode)."""
    new = object.__new__(type(value))
    new.__dict__.update(value.__dict__)
    return new


def scenario_facts(scenarios: Sequence[Scenario]) -> list[dict]:
    """``[sc.facts() for sc in scenarios]``, bit for bit, the deck statistics computed
    together (~10x faster than one at a time: the harness makes the facts of every scenario
    it builds).

    Args:
        scenarios: The scenarios, of any suites.

    Returns:
        One dict per scenario, in order, as :meth:`Scenario.facts`.
    """
    return [{"condition": sc.key.condition, "scenario": sc.key.index, "split": sc.key.split, **meta}
            for sc, meta in zip(scenarios, _metadata(scenarios))]


def _metadata(scenarios: Sequence[Scenario]) -> list[dict]:
    # the realized deck over the episode window (short windows are not sea states), sampled
    # every second: a rough standard deviation, but made for every scenario of a run, so it
    # must be cheap (phasor rotation, not 200 cosines per sample). Scenarios of one suite
    # share a grid; np.std along the rows of a stack is np.std of each row (tested)
    out: list[dict | None] = [None] * len(scenarios)
    by_grid: dict[tuple[float, int], list[int]] = {}
    for i, sc in enumerate(scenarios):
        n = max(8, int(sc.suite.success.time_limit_s) + 1)
        by_grid.setdefault((sc.suite.success.time_limit_s / (n - 1), n), []).append(i)
    for (dt, n), rows in by_grid.items():
        grid = decks_on_grid([scenarios[i].deck for i in rows], 0.0, dt, n)
        z_sigma, v_sigma = np.std(grid[:, 0], axis=1).tolist(), np.std(grid[:, 1], axis=1).tolist()
        for r, i in enumerate(rows):
            sc = scenarios[i]
            out[i] = {"hs_m": sc.condition.hs_m, "tp_s": sc.condition.tp_s, "gamma": sc.condition.gamma,
                      "mass_kg": sc.plant.mass_kg, "drag_coeff": sc.plant.drag_coeff, "h0_m": sc.h0_m,
                      "deck_sigma_m": z_sigma[r], "deck_rate_sigma_mps": v_sigma[r]}
    return out


def _checked_key(suite: Suite, condition: str, index, split: str) -> tuple[Condition, int]:
    if split not in SPLITS:
        raise ConfigError(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or index < 0:
        raise ConfigError(f"scenario index must be an integer >= 0, got {index!r}")
    return suite.condition(condition), int(index)


def make_scenario(suite: Suite, condition: str, index: int, split: str = "eval") -> Scenario:
    """The scenario ``index`` of ``condition`` in ``suite`` (``split`` "eval" or "train").

    Args:
        suite: The suite.
        condition: Name of one of its conditions.
        index: Scenario index, an integer >= 0.
        split: ``"eval"`` or ``"train"``.

    Returns:
        The scenario, a pure function of the arguments.

    Raises:
        ConfigError: ``split`` is unknown, ``index`` is not an integer >= 0, ``condition``
            is not one of the suite's, or (with ``initial.reference = "mean_sea_level"``)
            the drawn start height is not above the deck at t = 0.
    """
    cond, index = _checked_key(suite, condition, index, split)
    words = _key_words(suite, split, cond.name, index)

    def rng(stream: str) -> np.random.Generator:
        return _stream(suite, split, cond.name, index, stream, words)

    deck = _decks(suite, cond, [rng("waves")])[0]
    return _assemble(suite, cond, ScenarioKey(cond.name, index, split), lambda stream: _ScalarStream.of(rng(stream)),
                     deck, rng("sensors"))


def make_scenarios(suite: Suite, keys: Sequence[ScenarioKey]) -> list[Scenario]:
    """``[make_scenario(suite, k.condition, k.index, k.split) for k in keys]``, bit for bit,
    built together: the streams' seeding is vectorised over the keys (:func:`_pcg64_seeds`)
    and each sea state's spectrum is evaluated once for all its records. ~2x faster than one
    at a time from a few dozen keys on; below ``_TOGETHER_MIN`` keys, where the vectorised
    seeding's fixed cost (~0.25 ms) dominates, they are built one at a time. The harness
    builds its scenarios this way.

    Args:
        suite: The suite.
        keys: The scenarios to build.

    Returns:
        One scenario per key, in order.

    Raises:
        ConfigError: as :func:`make_scenario`, for any key.
    """
    if len(keys) < _TOGETHER_MIN:
        return [make_scenario(suite, k.condition, k.index, k.split) for k in keys]
    checked = [_checked_key(suite, k.condition, k.index, k.split) for k in keys]
    keys = [ScenarioKey(c.name, i, k.split) for (c, i), k in zip(checked, keys)]
    names = list(STREAMS)
    entropy = [[*words, STREAMS[n]] for words in (_key_words(suite, k.split, k.condition, k.index) for k in keys)
               for n in names]
    seeds: list[tuple[int, int] | None] = [None] * len(entropy)
    by_length: dict[int, list[int]] = {}
    for i, e in enumerate(entropy):  # an index past 2^32 adds a word
        by_length.setdefault(len(e), []).append(i)
    for rows in by_length.values():
        for i, seed in zip(rows, _pcg64_seeds(np.array([entropy[i] for i in rows], dtype=np.uint64))):
            seeds[i] = seed

    def seed(j: int, stream: str) -> tuple[int, int]:
        return seeds[j * len(names) + STREAMS[stream]]

    def state(j: int, stream: str) -> dict:
        return _state_dict(*seed(j, stream))

    decks: list[DeckMotion | None] = [None] * len(keys)
    by_condition: dict[str, list[int]] = {}
    for j, k in enumerate(keys):
        by_condition.setdefault(k.condition, []).append(j)
    for rows in by_condition.values():
        made = _decks(suite, checked[rows[0]][0], (_at(state(j, "waves")) for j in rows))
        for j, deck in zip(rows, made):
            decks[j] = deck
    constants = _suite_constants(suite)
    return [_assemble(suite, cond, k, lambda stream, j=j: _ScalarStream(*seed(j, stream)),
                      decks[j], state(j, "sensors"), constants)
            for j, ((cond, _), k) in enumerate(zip(checked, keys))]


_TOGETHER_MIN = 6
"""Fewest keys :func:`make_scenarios` builds together (measured per offshore scenario: 1 key
~330 us together vs ~115 alone, 8 keys ~85 vs ~115)."""


def _decks(suite: Suite, cond: Condition, rngs) -> list[DeckMotion]:
    """The deck records of ``cond`` drawn from the waves streams ``rngs`` (one each, in order)."""
    d, w = suite.dynamics, suite.waves
    duration = suite.success.time_limit_s + (suite.sensors.latency_steps + 2) * d.dt_s
    rao = HeaveRAO(w.rao_natural_period_s, w.rao_damping_ratio) if w.rao_natural_period_s > 0 else None
    return DeckMotion.many_from_spectrum(
        lambda f: jonswap_spectrum(f, cond.hs_m, cond.tp_s, cond.gamma),
        fp_hz=1.0 / cond.tp_s, duration_s=duration, rngs=rngs,
        n_components=w.n_components, f_min_factor=w.f_min_factor, f_max_factor=w.f_max_factor,
        jitter=w.jitter, amplitudes=w.amplitudes, rao=rao)


@functools.lru_cache(maxsize=32)
def _suite_constants(suite: Suite) -> tuple[PlantParams, np.ndarray, np.ndarray]:
    """What every scenario of ``suite`` shares: the nominal plant, the sensor sigmas and
    their tiling over the rows of a noise record (immutable or read-only). Kept per suite
    (a suite is a frozen, hashable value), so scenarios built one at a time share them too:
    the tiling is 14 kB on the offshore suite, 140 MB over 10 000 scenarios if each had its own."""
    d = suite.dynamics
    nominal = PlantParams(mass_kg=d.mass_kg, drag_coeff=d.drag_coeff, drag_model=d.drag_model,
                          thrust_gain=1.0, actuator_tau_s=d.actuator_tau_s, g_mps2=d.g_mps2)
    sigma = np.array([suite.sensors.height_noise_m, suite.sensors.altitude_noise_m,
                      suite.sensors.velocity_noise_mps])
    flat = np.tile(sigma, suite.max_steps + 1)
    for a in (sigma, flat):
        a.setflags(write=False)
    return nominal, sigma, flat


def _assemble(suite: Suite, cond: Condition, key: ScenarioKey, draws: Callable[[str], _ScalarStream],
              deck: DeckMotion, sensors: np.random.Generator | dict,
              constants: tuple[PlantParams, np.ndarray, np.ndarray] | None = None) -> Scenario:
    """The scenario of ``key`` from its deck, its sensors stream and ``draws(stream)``, the
    first draws of another stream; ``constants``: :func:`_suite_constants`, if the caller
    builds many."""
    d = suite.dynamics
    nominal, sigma, flat = _suite_constants(suite) if constants is None else constants
    mass_u, drag_u = draws("dynamics").uniform(-1.0, 1.0, 2)  # the two scalar draws' values, in order
    mass_factor = 1.0 + mass_u * suite.randomization.mass_rel
    drag_factor = 1.0 + drag_u * suite.randomization.drag_rel
    true_mass = d.mass_kg * mass_factor
    plant = PlantParams(mass_kg=true_mass, drag_coeff=d.drag_coeff * drag_factor,
                        drag_model=d.drag_model, thrust_gain=d.mass_kg / true_mass,
                        actuator_tau_s=d.actuator_tau_s, g_mps2=d.g_mps2)

    lo, hi = suite.initial.height_m
    h0 = draws("initial").uniform(lo, hi, 1)[0] if hi > lo else float(lo)
    if suite.initial.reference == "deck":
        z0 = h0 + deck.start_position_m
    else:  # above mean sea level: a high crest can be above the start, which is no landing problem
        z0, deck0 = h0, deck.start_position_m
        if z0 <= deck0:
            raise ConfigError(
                f"scenario {cond.name}/{key.index}: initial.height_m = {h0:.3g} m above mean sea level is "
                f"not above the deck, which is at {deck0:.3g} m at t = 0; raise initial.height_m "
                f"(now [{lo:g}, {hi:g}]) or set initial.reference = \"deck\"")

    noise = SensorNoise(sensors, sigma, suite.max_steps + 1, flat)
    ctrl_seed = draws("controller").integer(2**31 - 1)
    return Scenario(suite=suite, key=key, condition=cond, plant=plant, nominal=nominal, z0_m=z0,
                    vz0_mps=suite.initial.velocity_mps, deck=deck, sensor_noise=noise,
                    controller_seed=ctrl_seed)


def scenario_keys(suite: Suite, split: str = "eval", episodes: int | None = None) -> list[ScenarioKey]:
    """Every scenario key of a suite, condition by condition.

    Args:
        suite: The suite.
        split: ``"eval"`` or ``"train"``, recorded in each key.
        episodes: Scenarios per condition; None takes ``suite.episodes``.

    Returns:
        ``len(conditions) * episodes`` keys, indices 0 .. episodes - 1 per condition.

    Raises:
        ConfigError: ``episodes`` is below 1.
    """
    n = suite.episodes if episodes is None else episodes
    if n < 1:
        raise ConfigError(f"episodes must be >= 1, got {n}")
    return [ScenarioKey(c.name, i, split) for c in suite.conditions for i in range(n)]

