"""The one contract between dockbench and every landing controller.

Owns: the :class:`Controller` protocol, what a controller is told at the start of an episode
(:class:`EpisodeSpec`: nominal model, limits, sensor noise levels, the nominal sea state a
forecast would give) and what it sees each step (:class:`Observation`: noisy measurements).
Does not own: any controller (``dockbench.baselines``, ``dockbench.agents``) or how episodes
are run (``dockbench.harness``).

Controllers never see the scenario's hidden draws (true mass and drag, wave phases, noise
sequence). A controller that declares ``privileged = True`` (the oracle) is additionally
handed the exact deck motion in ``EpisodeSpec.deck_oracle``; reports show it as a bound,
not a competitor.

Optional methods the harness uses when present: ``episode_info() -> dict`` after each
episode (e.g. ``{"solver_fallbacks": n}``), and ``config() -> dict`` once per run, a
JSON-serializable description (gains, horizon, policy metadata, training curves) that is
written to the run's manifest and shown in reports.

Batched evaluation (optional): a controller may also provide ``reset_batch(specs)`` and
``act_batch(obs: BatchObservation) -> np.ndarray`` (one real number per row: an array of
a float or integer dtype, not of bools or strings); the harness uses them when present and
third-party controllers need nothing more than ``reset`` and ``act``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

from dockbench.dynamics import PlantParams
from dockbench.reference import ReferenceConfig

if TYPE_CHECKING:  # pragma: no cover
    from dockbench.waves import DeckMotion

__all__ = ["Controller", "EpisodeSpec", "Observation"]


@dataclass(frozen=True, slots=True)
class Observation:
    """What the sensors report at one control instant (all noisy, possibly delayed)."""

    t_s: float
    """Time since the start of the landing phase, s."""
    height_m: float
    """Relative height above the deck, z - z_w (laser altimeter), m."""
    altitude_m: float
    """Own altitude z above mean sea level (GNSS/baro), m."""
    velocity_mps: float
    """Own vertical velocity dz/dt, inertial, up positive (INS), m/s."""
    step: int = 0
    """Index of this decision in the episode (0 at reset)."""


@dataclass(frozen=True)
class EpisodeSpec:
    """What a controller may know before an episode: nominal values only."""

    dt_s: float
    """Control period, s."""
    plant: PlantParams
    """Nominal plant (true mass and drag of the scenario are hidden draws)."""
    u_min_mps2: float
    """Lower thrust limit (thrust per nominal mass), m/s^2."""
    u_max_mps2: float
    """Upper thrust limit (thrust per nominal mass), m/s^2."""
    delta_u_mps2: float
    """Step of the discrete action set {U0 + dU, U0, U0 - dU}."""
    time_limit_s: float
    """No touchdown by then: timeout, s."""
    impact_velocity_max_mps: float
    """Touchdown faster than this (relative) is a hard impact, m/s."""
    height_noise_m: float
    """Relative height (altimeter) noise, m."""
    altitude_noise_m: float
    """Own altitude z noise, m."""
    velocity_noise_mps: float
    """Own vertical velocity noise, m/s."""
    latency_steps: int
    """Measurements are this many control periods old."""
    hs_m: float
    """Nominal sea state of the condition (as a wave forecast would give), m."""
    tp_s: float
    """Nominal peak period of the condition, s."""
    gamma: float
    """Nominal JONSWAP peak-enhancement factor of the condition."""
    initial_height_m: float
    """Nominal start height (the middle of the suite's range), m."""
    reference: ReferenceConfig
    """The suite's descent profile (a controller may track it or ignore it)."""
    seed: int
    """Seed for a controller's own randomness (a stream of the scenario, not the waves)."""
    deck_oracle: DeckMotion | None = None
    """The exact deck motion -- set only for controllers with ``privileged = True``."""
    rao_natural_period_s: float = 0.0
    """The platform's heave response to the waves (``waves.HeaveRAO``), as the suite states
    it: natural period, s; 0 when the deck follows the wave surface."""
    rao_damping_ratio: float = 0.3
    """Damping ratio of that response (used only when ``rao_natural_period_s`` > 0)."""

    @property
    def rao(self) -> tuple[float, float] | None:
        """(natural period s, damping ratio) of the deck's heave RAO, or None."""
        return (self.rao_natural_period_s, self.rao_damping_ratio) if self.rao_natural_period_s > 0 else None

    @property
    def hover_thrust_mps2(self) -> float:
        """Nominal hover U0 at z = 0 (the paper's drag-on-position model adds c_z z)."""
        return self.plant.hover_thrust(0.0)


@runtime_checkable
class Controller(Protocol):
    """A landing controller: told the episode, then asked for thrust at every step.

    ``act`` returns U, thrust per nominal mass in m/s^2 (hover is about g): one real number
    -- a float or int, a numpy number, or an array holding exactly one
    (``dockbench.episode.thrust_value``); a bool, a string (even ``"9.81"``), None or an
    array of another size fails the episode as ``controller_error``. The harness clips it to
    [u_min, u_max] and counts saturation; a NaN/inf return or an exception fails the
    episode (``nonfinite_action`` / ``controller_error``), never the run. ``act`` is what is
    timed as inference time. ``reset`` must clear all per-episode state: the same scenario
    twice must give the same episode. What ``reset`` is handed is the episode's own copy:
    changing it (even through ``object.__setattr__``) changes nothing another episode sees.
    """

    name: str

    def reset(self, spec: EpisodeSpec) -> None:
        """Start an episode: clear all per-episode state.

        Args:
            spec: What the controller may know of the episode (its own copy).
        """
        ...

    def act(self, obs: Observation) -> float:
        """The thrust command for this control instant.

        Args:
            obs: The measurements at this instant.

        Returns:
            U, thrust per nominal mass, m/s^2 (one real number; see the class docstring).
        """
        ...

