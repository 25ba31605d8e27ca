"""Benchmark suites: the typed schema, TOML loading and the shipped suites.

Owns: what a suite file may say (frozen dataclasses, one docstring per field, units in the
names), validation with messages that name the field and the allowed range, and finding a
suite by name (shipped in ``dockbench/data/suites``) or by path. Does not own: turning a
suite into scenarios (``dockbench.scenarios``).

A suite file is TOML::

    [suite]
    name = "mysuite"
    seed = 1
    episodes = 10        # per condition
    [[conditions]]
    name = "ss4"
    hs_m = 2.0
    tp_s = 8.0
    gamma = 3.3

plus optional sections ``[dynamics]``, ``[randomization]``, ``[initial]``, ``[sensors]``,
``[waves]``, ``[success]``, ``[reference]``, ``[reward]``, all with defaults.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from dockbench.config import check_fields, from_mapping, spec, unknown_key_message
from dockbench.errors import ConfigError
from dockbench.ids import check_name
from dockbench.reference import ReferenceConfig

__all__ = [
    "Suite", "SuiteMeta", "Condition", "DynamicsConfig", "RandomizationConfig", "InitialConfig",
    "SensorConfig", "WaveConfig", "SuccessConfig", "ReferenceConfig", "RewardConfig",
    "load_suite", "parse_suite", "shipped_suites", "suite_to_dict", "check_suite_record",
    "MAX_CONDITIONS", "MAX_EPISODES_PER_RUN", "MAX_EPISODES_ALL_CONTROLLERS",
]

MAX_CONDITIONS = 256
"""Most sea states in a suite (a 16 x 16 grid of Hs and Tp): every report has a row, a
figure point and a table per sea state."""
MAX_EPISODES_PER_RUN = 1_000_000
"""Most evaluation episodes of a suite per controller (conditions x episodes): reading a run
for its summary or report holds every stored episode, ~1.5 kB each in memory (so 1.5 GB per
controller at this limit), and its store takes ~200 B per episode on disk."""
MAX_EPISODES_ALL_CONTROLLERS = 2_000_000
"""Most evaluation episodes of a run over all its controllers (controllers x conditions x
episodes): ~3 GB in memory when the run is read for its summary."""
MAX_STEPS = 1_000_000
"""Most control periods in an episode (success.time_limit_s / dynamics.dt_s)."""


@dataclass(frozen=True)
class SuiteMeta:
    """The ``[suite]`` table."""

    name: str = spec(doc="Suite name, used in run directories and reports.")
    seed: int = spec(0, ge=0, le=2**63 - 1, doc="Root seed of every scenario (waves, sensors, draws).")
    episodes: int = spec(20, ge=1, le=1_000_000, doc="Evaluation episodes per condition.")
    description: str = spec("-", max_len=1000, doc="One line shown in reports.")

    def _validate(self, path: str) -> None:
        check_name(self.name, f"{path}.name")


@dataclass(frozen=True)
class Condition:
    """One sea state (a ``[[conditions]]`` entry)."""

    name: str = spec(doc="Condition id, e.g. 'ss4'; used by reports and thresholds.")
    hs_m: float = spec(gt=0.0, le=20.0, unit="m", doc="Significant wave height H_m0.")
    tp_s: float = spec(gt=0.0, ge=0.5, le=30.0, unit="s",
                       doc="Spectral peak period (from 0.5 s, wave-basin scale: a record's sines grow as 1/Tp).")
    gamma: float = spec(3.3, ge=1.0, le=7.0,  # = waves.GAMMA_RANGE (not imported: it brings numpy)
                       doc="JONSWAP peak enhancement (1 = Pierson-Moskowitz; DNV-RP-C205 range, where A_g keeps Hs).")
    description: str = spec("-", max_len=1000, doc="Free text, e.g. 'WMO sea state 4 (moderate)'.")

    def _validate(self, path: str) -> None:
        check_name(self.name, f"{path}.name")


@dataclass(frozen=True)
class DynamicsConfig:
    """The ``[dynamics]`` table: nominal plant, actuator and control period."""

    dt_s: float = spec(0.05, gt=0.0, le=1.0, unit="s", doc="Control period (zero-order hold).")
    mass_kg: float = spec(1.5, gt=0.0, le=1000.0, unit="kg", doc="Nominal mass.")
    drag_coeff: float = spec(0.15, ge=0.0, le=100.0,
                             doc="k_d (N s/m) for drag_model='velocity', k_fdz (N/m) for 'paper'.")
    drag_model: Literal["velocity", "paper"] = spec(
        "velocity", doc="'velocity': drag on velocity (physical); 'paper': Eq. 32 drag on position.")
    g_mps2: float = spec(9.81, gt=0.0, le=30.0, unit="m/s^2", doc="Gravity.")
    u_min_mps2: float = spec(2.0, ge=0.0, le=100.0, unit="m/s^2", doc="Lowest thrust per nominal mass.")
    u_max_mps2: float = spec(19.62, gt=0.0, le=200.0, unit="m/s^2", doc="Highest thrust per nominal mass.")
    delta_u_mps2: float = spec(1.0, gt=0.0, le=50.0, unit="m/s^2",
                               doc="Discrete agents choose U0 + dU, U0, U0 - dU (the paper's U+, U0, U-).")
    actuator_tau_s: float = spec(0.0, ge=0.0, le=1.0, unit="s", doc="Actuator lag time constant; 0 = none.")
    integrator: Literal["exact", "lsoda"] = spec(
        "exact", doc="'exact' zero-order-hold step (default) or 'lsoda' (the paper's SciPy integration).")

    def _validate(self, path: str) -> None:
        if self.u_min_mps2 >= self.u_max_mps2:
            raise ConfigError(f"{path}.u_min_mps2 must be < u_max_mps2 ({self.u_max_mps2:g}), "
                              f"got {self.u_min_mps2:g}")
        if not self.u_min_mps2 < self.g_mps2 < self.u_max_mps2:
            raise ConfigError(f"{path}: hover thrust g = {self.g_mps2:g} m/s^2 must lie inside "
                              f"[u_min_mps2, u_max_mps2] = [{self.u_min_mps2:g}, {self.u_max_mps2:g}]")


@dataclass(frozen=True)
class RandomizationConfig:
    """The ``[randomization]`` table: hidden per-scenario draws (controllers see nominal values)."""

    mass_rel: float = spec(0.0, ge=0.0, lt=0.5, doc="True mass = nominal * (1 + U(-r, r)).")
    drag_rel: float = spec(0.0, ge=0.0, le=1.0, doc="True drag = nominal * (1 + U(-r, r)).")


@dataclass(frozen=True)
class InitialConfig:
    """The ``[initial]`` table: where the landing phase starts."""

    height_m: tuple[float, float] = spec((3.0, 3.0), gt=0.0, le=1000.0, unit="m",
                                         doc="[low, high] start height, drawn uniformly.")
    velocity_mps: float = spec(0.0, ge=-20.0, le=20.0, unit="m/s", doc="UAV vertical velocity at start.")
    reference: Literal["deck", "mean_sea_level"] = spec(
        "deck", doc="Height measured above the deck at t=0 ('deck') or above mean sea level.")

    def _validate(self, path: str) -> None:
        lo, hi = self.height_m
        if lo > hi:
            raise ConfigError(f"{path}.height_m must be [low, high] with low <= high, got [{lo:g}, {hi:g}]")


@dataclass(frozen=True)
class SensorConfig:
    """The ``[sensors]`` table: Gaussian noise (standard deviations) and latency."""

    height_noise_m: float = spec(0.0, ge=0.0, le=5.0, unit="m", doc="Relative height (altimeter) noise.")
    altitude_noise_m: float = spec(0.0, ge=0.0, le=5.0, unit="m", doc="Own altitude z noise.")
    velocity_noise_mps: float = spec(0.0, ge=0.0, le=5.0, unit="m/s", doc="Own vertical velocity noise.")
    latency_steps: int = spec(0, ge=0, le=50, doc="Measurements are this many control periods old.")


@dataclass(frozen=True)
class WaveConfig:
    """The ``[waves]`` table: how deck records are synthesized."""

    n_components: int = spec(200, ge=8, le=20000, doc="Sines per record (raised so df <= 1/duration).")
    f_min_factor: float = spec(0.5, ge=0.0, lt=1.0, doc="Lowest frequency / f_p.")
    f_max_factor: float = spec(4.0, gt=1.0, le=20.0, doc="Cutoff frequency / f_p (sets deck acceleration).")
    jitter: bool = spec(True, doc="Draw each frequency inside its bin (aperiodic record).")
    amplitudes: Literal["deterministic", "rayleigh"] = spec(
        "deterministic", doc="sqrt(2 S df) (the paper) or Rayleigh-distributed.")
    rao_natural_period_s: float = spec(0.0, ge=0.0, le=60.0, unit="s",
                                       doc="Platform heave natural period; 0 = deck follows the waves.")
    rao_damping_ratio: float = spec(0.3, gt=0.0, le=2.0, doc="Platform heave damping ratio.")


@dataclass(frozen=True)
class SuccessConfig:
    """The ``[success]`` table: what counts as a landing and as a success."""

    impact_velocity_max_mps: float = spec(0.5, gt=0.0, le=20.0, unit="m/s",
                                          doc="Touchdown faster than this (relative) is a hard impact.")
    time_limit_s: float = spec(30.0, gt=0.0, le=3600.0, unit="s", doc="No touchdown by then: timeout.")
    max_height_m: float = spec(30.0, gt=0.0, le=10000.0, unit="m",
                               doc="Relative height above which the episode is out of bounds.")
    wall_time_limit_s: float = spec(60.0, gt=0.0, le=86400.0, unit="s",
                                    doc="Per-episode wall-clock limit for a controller (hang guard).")


@dataclass(frozen=True)
class RewardConfig:
    """The ``[reward]`` table for the Gymnasium environment (the paper's Eq. 33).

    r = -k1 |e_p| - k2 |e_v| per step, e_p the relative height, e_v the relative velocity
    minus the reference's desired velocity. The optional terms are ours (0 reproduces the paper).
    """

    k1: float = spec(0.5, ge=0.0, le=100.0, doc="Weight of |relative height|.")
    k2: float = spec(1.5, ge=0.0, le=100.0, doc="Weight of |velocity error|.")
    scale: float = spec(1.0, gt=0.0, le=100.0, doc="Every step reward is multiplied by this.")
    landing_bonus: float = spec(0.0, ge=0.0, le=10000.0, doc="Added at a successful touchdown.")
    impact_penalty: float = spec(0.0, ge=0.0, le=10000.0,
                                 doc="Subtracted at touchdown times |impact velocity| (m/s).")
    failure_penalty: float = spec(0.0, ge=0.0, le=10000.0, doc="Subtracted on timeout or out of bounds.")


@dataclass(frozen=True)
class Suite:
    """A complete, validated benchmark suite."""

    suite: SuiteMeta
    """The ``[suite]`` table: name, seed, episodes per condition."""
    conditions: tuple[Condition, ...]
    """The sea states, in file order (1 to :data:`MAX_CONDITIONS`, names unique)."""
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    """The ``[dynamics]`` table."""
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    """The ``[randomization]`` table."""
    initial: InitialConfig = field(default_factory=InitialConfig)
    """The ``[initial]`` table."""
    sensors: SensorConfig = field(default_factory=SensorConfig)
    """The ``[sensors]`` table."""
    waves: WaveConfig = field(default_factory=WaveConfig)
    """The ``[waves]`` table."""
    success: SuccessConfig = field(default_factory=SuccessConfig)
    """The ``[success]`` table."""
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    """The ``[reference]`` table (the descent reference)."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """The ``[reward]`` table."""
    source: str = ""
    """Where the suite came from (shipped name or file path); not part of the file."""

    @property
    def name(self) -> str:
        """The suite's name (``suite.name``)."""
        return self.suite.name

    @property
    def seed(self) -> int:
        """The root seed of every scenario (``suite.seed``)."""
        return self.suite.seed

    @property
    def episodes(self) -> int:
        """Evaluation episodes per condition (``suite.episodes``)."""
        return self.suite.episodes

    @property
    def max_steps(self) -> int:
        """Control periods in an episode: as many as fit in the time limit (so every
        touchdown happens within it)."""
        return int(math.floor(self.success.time_limit_s / self.dynamics.dt_s + 1e-9))

    def condition(self, name: str) -> Condition:
        """The condition named ``name``.

        Args:
            name: A condition name.

        Returns:
            The condition.

        Raises:
            ConfigError: the suite has no condition of that name (the message suggests the
                closest).
        """
        for c in self.conditions:
            if c.name == name:
                return c
        names = [c.name for c in self.conditions]
        raise ConfigError(unknown_key_message(name, f"conditions of suite {self.name!r}", names)
                          .replace("unknown key", "unknown condition"))

    def with_overrides(self, *, seed: int | None = None, episodes: int | None = None) -> Suite:
        """A copy with the CLI's ``--seed`` / ``--episodes`` applied (validated).

        Args:
            seed: New root seed, an integer in [0, 2^63 - 1]; None keeps the suite's.
            episodes: New episodes per condition, an integer in [1, 1000000]; None keeps the
                suite's.

        Returns:
            The new suite.

        Raises:
            ConfigError: a value is not an integer in its range, or conditions x episodes
                exceeds :data:`MAX_EPISODES_PER_RUN`.
        """
        meta = self.suite
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= 2**63 - 1:
                raise ConfigError(f"--seed must be an integer in [0, 2^63-1], got {seed!r}")
            meta = dataclasses.replace(meta, seed=seed)
        if episodes is not None:
            if isinstance(episodes, bool) or not isinstance(episodes, int) or not 1 <= episodes <= 1_000_000:
                raise ConfigError(f"--episodes must be an integer in [1, 1000000], got {episodes!r}")
            meta = dataclasses.replace(meta, episodes=episodes)
        out = dataclasses.replace(self, suite=meta)
        _check_run_size(out, "--episodes" if episodes is not None else "suite.episodes")
        return out


_SECTIONS = {
    "dynamics": DynamicsConfig, "randomization": RandomizationConfig, "initial": InitialConfig,
    "sensors": SensorConfig, "waves": WaveConfig, "success": SuccessConfig,
    "reference": ReferenceConfig, "reward": RewardConfig,
}


def parse_suite(data: Any, source: str = "<mapping>") -> Suite:
    """Validate parsed TOML ``data`` into a :class:`Suite` (raises :class:`ConfigError`).

    Args:
        data: The parsed suite file.
        source: Where it came from (a shipped name or a path), kept as ``Suite.source`` and
            named in messages.

    Returns:
        The validated suite, defaults filled in.

    Raises:
        ConfigError: ``data`` is not a table, has an unknown section or key, lacks
            ``[suite]`` or ``[[conditions]]``, has more than :data:`MAX_CONDITIONS`
            conditions or a duplicate name, a field of the wrong type or out of its range, or
            fields that contradict each other (thrust limits, steps per episode above
            1 000 000, run size, start height above ``success.max_height_m``).
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: a suite must be a TOML table")
    valid = {"suite", "conditions", *_SECTIONS}
    for key in data:
        if key not in valid:
            raise ConfigError(unknown_key_message(key, "the suite file", valid).replace("key", "section", 1))
    if "suite" not in data:
        raise ConfigError(f"{source}: missing [suite] table (with at least name = ...)")
    meta = from_mapping(SuiteMeta, data["suite"], "suite")
    raw_conditions = data.get("conditions")
    if not raw_conditions:
        raise ConfigError(f"{source}: a suite needs at least one [[conditions]] entry")
    if not isinstance(raw_conditions, list):
        raise ConfigError("conditions must be an array of tables ([[conditions]])")
    if len(raw_conditions) > MAX_CONDITIONS:
        raise ConfigError(f"{source}: a suite may have at most {MAX_CONDITIONS} [[conditions]], "
                          f"got {len(raw_conditions)}")
    conditions = []
    for i, raw in enumerate(raw_conditions):
        name = raw.get("name") if isinstance(raw, dict) else None
        label = name if isinstance(name, str) and len(name) <= 64 else str(i)  # the path of every message
        conditions.append(from_mapping(Condition, raw, f"conditions[{label}]"))
    seen: set[str] = set()
    for c in conditions:
        if c.name in seen:
            raise ConfigError(f"duplicate condition name {c.name!r} in [[conditions]]")
        seen.add(c.name)
    sections = {key: from_mapping(cls, data.get(key, {}), key) for key, cls in _SECTIONS.items()}
    suite = Suite(suite=meta, conditions=tuple(conditions), source=source, **sections)
    _check_cross_fields(suite)
    return suite


def _check_cross_fields(s: Suite) -> None:
    d = s.dynamics
    u0 = d.g_mps2
    if u0 + d.delta_u_mps2 > d.u_max_mps2 or u0 - d.delta_u_mps2 < d.u_min_mps2:
        raise ConfigError(
            f"dynamics.delta_u_mps2 = {d.delta_u_mps2:g} puts the discrete actions g +- dU outside "
            f"[u_min_mps2, u_max_mps2] = [{d.u_min_mps2:g}, {d.u_max_mps2:g}]")
    if s.success.time_limit_s < d.dt_s:
        raise ConfigError(f"success.time_limit_s must be >= dynamics.dt_s ({d.dt_s:g} s), "
                          f"got {s.success.time_limit_s:g}")
    steps = s.success.time_limit_s / d.dt_s  # a float first: a tiny dt_s makes it inf, not an int
    if not steps <= MAX_STEPS:
        raise ConfigError(f"success.time_limit_s / dynamics.dt_s must be <= 1e6 steps, got {steps:.4g}")
    _check_run_size(s, "suite.episodes")
    if s.initial.height_m[1] >= s.success.max_height_m:
        raise ConfigError(f"initial.height_m must stay below success.max_height_m "
                          f"({s.success.max_height_m:g} m), got {list(s.initial.height_m)}")


def _check_run_size(s: Suite, field: str) -> None:
    """Conditions x episodes within :data:`MAX_EPISODES_PER_RUN` (``field`` names the setting
    that set the episode count: the suite's or ``--episodes``)."""
    total = len(s.conditions) * s.episodes
    if total > MAX_EPISODES_PER_RUN:
        raise ConfigError(f"{field} {s.episodes} x {len(s.conditions)} conditions is {total} episodes per "
                          f"controller, above the {MAX_EPISODES_PER_RUN} limit of a run; split the suite "
                          "into runs of fewer sea states or episodes")


def check_suite_record(data: Any, path: str = "suite") -> None:
    """A resolved suite as a run's manifest records it (:func:`suite_to_dict`), checked as data
    to be read: every field it has is of its type and within its range, as in a suite file,
    and what readers index is there (suite name, seed and episodes; each condition's name,
    hs_m, tp_s, gamma and description). Keys this version does not know are ignored and the
    other sections' fields may be missing (a manifest of another version). Names and the
    relations between fields are not checked again: a report shows whatever names a run has
    (escaped), and ``--resume`` validates the whole suite.

    Args:
        data: The ``suite`` value of a manifest.
        path: The prefix of field names in messages.

    Raises:
        ConfigError: naming the field (``path``-prefixed, e.g. ``suite.conditions[0].hs_m``).
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{path} must be a table, got {type(data).__name__}")
    check_fields(SuiteMeta, data.get("suite"), f"{path}.suite", required=("name", "seed", "episodes"))
    conditions = data.get("conditions")
    if not isinstance(conditions, list) or not 1 <= len(conditions) <= MAX_CONDITIONS:
        raise ConfigError(f"{path}.conditions must be a list of 1 to {MAX_CONDITIONS} tables")
    for i, c in enumerate(conditions):
        check_fields(Condition, c, f"{path}.conditions[{i}]", required=("name", "hs_m", "tp_s", "gamma",
                                                                          "description"))
    for key, cls in _SECTIONS.items():
        if key in data:
            check_fields(cls, data[key], f"{path}.{key}")


def shipped_suites() -> dict[str, Path]:
    """Names and paths of the suites shipped in the package.

    Returns:
        Suite name (the file's stem) to the path of its TOML file, sorted by name.
    """
    root = resources.files("dockbench") / "data" / "suites"
    return {p.name[:-5]: Path(str(p)) for p in sorted(root.iterdir(), key=lambda p: p.name)
            if p.name.endswith(".toml")}


def load_suite(name_or_path: str | Path) -> Suite:
    """Load a shipped suite by name, or a suite file by path.

    Args:
        name_or_path: A shipped suite's name (see :func:`shipped_suites`) or the path of a
            TOML suite file.

    Returns:
        The validated suite.

    Raises:
        ConfigError: the name is neither a shipped suite nor a path (a ``.toml`` name, an
            existing file or one with a ``/``), the file cannot be read or parsed
            (``dockbench.safeio.load_toml``), or it is not a valid suite (:func:`parse_suite`).
    """
    text_source = str(name_or_path)
    shipped = shipped_suites()
    if text_source in shipped:
        path, source = shipped[text_source], text_source
    else:
        path, source = Path(text_source), text_source
        if not (path.suffix == ".toml" or path.exists() or "/" in text_source):
            from dockbench.config import closest

            hint = closest(text_source, shipped)
            extra = f" (did you mean {hint!r}?)" if hint else ""
            raise ConfigError(f"unknown suite {text_source!r}; shipped: {', '.join(shipped)}{extra}; "
                              "or give a path to a .toml file")
    from dockbench.safeio import load_toml

    return parse_suite(load_toml(path, what="suite file"), source)


def suite_to_dict(s: Suite) -> dict[str, Any]:
    """The resolved suite as plain data (every value, defaults included) for manifests.

    Args:
        s: The suite.

    Returns:
        Nested dicts and lists of the suite's fields (``conditions`` a list of tables,
            ``initial.height_m`` a list), ``source`` included.
    """
    out = dataclasses.asdict(s)
    out["conditions"] = [dataclasses.asdict(c) for c in s.conditions]
    for sec in ("initial",):
        out[sec]["height_m"] = list(out[sec]["height_m"])
    return out
