"""One landing episode, stepped: the core the Gymnasium env and the harness share.

Owns: the per-episode state (time, plant state, measurement history), saturation of the
commanded thrust, the sensor model (noise from the scenario's pre-drawn sequence, latency in
whole control periods), touchdown, timeout and out-of-bounds detection. Does not own:
controllers, rewards (``dockbench.env``) or metrics and timing (``dockbench.harness``).

A test pins env rollouts to this class's rollouts, so both callers see identical physics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dockbench.controller import Observation
from dockbench.dynamics import make_plant
from dockbench.scenarios import Scenario

__all__ = ["LandingSim", "StepOutcome", "Touchdown", "deck_block", "initial_state", "plant_bounds",
           "DECK_BLOCK"]

DECK_BLOCK = 64


@dataclass(frozen=True)
class Touchdown:
    """The first contact between gear and deck, located inside its control step.

    ``t_s`` is the contact time (s); the velocities are in m/s, ``deck_position_m`` the
    deck's height (m) at contact.
    """

    t_s: float
    relative_velocity_mps: float
    """dz/dt - dz_w/dt at contact (negative = closing); its magnitude is the impact velocity."""
    uav_velocity_mps: float
    deck_velocity_mps: float
    deck_position_m: float

    @property
    def impact_velocity_mps(self) -> float:
        """Impact velocity (m/s): the magnitude of ``relative_velocity_mps``."""
        return abs(self.relative_velocity_mps)


@dataclass(slots=True)  # not frozen: built every step, and a frozen __init__ costs ~1 us
class StepOutcome:
    """Result of one control step."""

    obs: Observation
    """Measurements at the new time (also returned when the episode ended)."""
    u_applied: float
    """The command after saturation."""
    saturated: bool
    """The applied command is at a thrust limit (``saturation_share`` counts these steps)."""
    done: bool
    reason: str | None
    """None while running; "landed", "timeout" or "out_of_bounds" when done."""
    touchdown: Touchdown | None
    height_m: float
    """True relative height at the new time (for rewards and trajectories)."""
    rel_velocity_mps: float


class LandingSim:
    """A scenario's episode, advanced one control period at a time.

    Args:
        scenario: The scenario; the episode is reset on construction.
    """

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        s = scenario.suite
        self.dt = s.dynamics.dt_s
        self.u_min, self.u_max = s.dynamics.u_min_mps2, s.dynamics.u_max_mps2
        self.max_steps = s.max_steps
        self.max_height = s.success.max_height_m
        self.latency = s.sensors.latency_steps
        self.plant = make_plant(scenario.plant, self.dt, s.dynamics.integrator, **plant_bounds(scenario))
        self._noise_blocks: dict[int, list[list[float]]] = {}
        self._deck_blocks: dict[int, tuple[list, list, list]] = {}
        self.reset()

    def reset(self) -> Observation:
        """Start the episode again at the scenario's initial state.

        Returns:
            The measurements at t = 0.
        """
        sc = self.scenario
        self.k = 0
        self.t = 0.0
        self.x = initial_state(sc)
        self.done = False
        self.touchdown: Touchdown | None = None
        zw, vw, aw = self._deck_at_step(0)
        self._zw, self._aw = zw, aw
        # true (z, dz/dt, h) at each step, for delayed measurements
        self._hist = [(float(self.x[0]), float(self.x[1]), float(self.x[0]) - zw)]
        self.rel_velocity = float(self.x[1]) - vw
        return self._observe()

    @property
    def height_m(self) -> float:
        """True relative height (m) of the gear above the deck at the current time."""
        return self._hist[-1][2]

    def _observe(self) -> Observation:
        z, vz, h = self._hist[max(self.k - self.latency, 0)]
        b, i = divmod(min(self.k, self.max_steps), DECK_BLOCK)  # the noise in blocks, as the batch reads it
        block = self._noise_blocks.get(b)
        if block is None:
            block = self._noise_blocks[b] = self.scenario.sensor_noise.block(b * DECK_BLOCK, DECK_BLOCK).tolist()
        n = block[i]
        return Observation(t_s=self.t, height_m=h + n[0], altitude_m=z + n[1],
                           velocity_mps=vz + n[2], step=self.k)

    def step(self, u_cmd: float) -> StepOutcome:
        """Apply ``u_cmd`` (clipped to the thrust limits) for one control period.

        Args:
            u_cmd: Commanded thrust acceleration (m/s^2).

        Returns:
            The step's outcome: new measurements, applied command, and whether and why
            the episode ended.

        Raises:
            RuntimeError: The episode is already over (call :meth:`reset`).
            ValueError: ``u_cmd`` is not finite.
        """
        if self.done:
            raise RuntimeError("episode is over; call reset()")
        u_cmd = float(u_cmd)
        if not math.isfinite(u_cmd):
            raise ValueError(f"thrust command must be finite, got {u_cmd!r}")
        u = min(max(u_cmd, self.u_min), self.u_max)
        # at a thrust limit, whether the harness clipped the command or the controller did (every
        # baseline clips its own, so "clipped here" alone counted nothing)
        saturated = u <= self.u_min or u >= self.u_max
        deck = self.scenario.deck
        t_next = (self.k + 1) * self.dt
        zw, vw, aw = self._deck_at_step(self.k + 1)
        x_next, tau = self.plant.advance(self.x, u, self.t, deck, self._zw, zw, self._aw, aw)
        reason = None
        if tau is not None:
            xs = self.plant.state_at(self.x, u, tau)
            t_c = self.t + tau
            zc, vc = deck.state(t_c)
            self.touchdown = Touchdown(t_s=t_c, relative_velocity_mps=float(xs[1]) - vc,
                                       uav_velocity_mps=float(xs[1]), deck_velocity_mps=vc,
                                       deck_position_m=zc)
            reason = "landed"
        self.k += 1
        self.t = t_next
        if type(x_next) is not list:  # LsodaPlant returns an array; ExactPlant floats already
            x_next = [float(v) for v in x_next]
        self.x = x_next
        self._zw, self._aw = zw, aw
        z1, v1 = x_next[0], x_next[1]
        h = z1 - zw
        self.rel_velocity = v1 - vw
        self._hist.append((z1, v1, h))
        if reason is None:
            if not (math.isfinite(h) and h <= self.max_height):
                reason = "out_of_bounds"
            elif self.k >= self.max_steps:
                reason = "timeout"
        self.done = reason is not None
        return StepOutcome(obs=self._observe(), u_applied=u, saturated=saturated, done=self.done,
                           reason=reason, touchdown=self.touchdown, height_m=h,
                           rel_velocity_mps=self.rel_velocity)

    def _deck_at_step(self, k: int) -> tuple[float, float, float]:
        """Deck (position, velocity, acceleration) at t = k dt, from vectorized blocks."""
        b, i = divmod(k, DECK_BLOCK)
        block = self._deck_blocks.get(b)
        if block is None:
            block = self._deck_blocks[b] = tuple(a.tolist() for a in deck_block(self.scenario.deck, b, self.dt))
        return block[0][i], block[1][i], block[2][i]

    def true_state(self) -> np.ndarray:
        """The plant state (hidden from controllers): [z, dz/dt(, U_a)].

        Returns:
            A copy of the state, shape (2,) or (3,) with the actuator state: altitude (m),
            vertical velocity (m/s) and actuator thrust (m/s^2).
        """
        return np.array(self.x)


def plant_bounds(sc: Scenario) -> dict[str, float]:
    """What sizes the plant's contact-search guard for this scenario.

    Args:
        sc: The scenario.

    Returns:
        Keyword arguments for the plant: ``deck_jerk_max``, a bound on the deck's jerk
        (m/s^3).
    """
    return {"deck_jerk_max": sc.deck.jerk_bound()}


def initial_state(sc: Scenario) -> list[float]:
    """The plant state at t = 0: hovering (actuator at the true hover thrust) at z0.

    Args:
        sc: The scenario (its ``z0_m``, ``vz0_mps`` and plant).

    Returns:
        The plant state as floats, [z, dz/dt(, U_a)].
    """
    return [float(v) for v in sc.plant.initial_state(sc.z0_m, sc.vz0_mps, sc.plant.hover_thrust(sc.z0_m))]


def deck_block(deck, block: int, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Deck position, velocity and acceleration at steps [block*B, (block+1)*B), B = DECK_BLOCK.

    The one place step-time deck values come from, for the single and the batched core.

    Args:
        deck: The deck motion (anything with ``on_grid(t0, dt, n)``).
        block: Block number (0 for steps 0 to B - 1).
        dt: Control period (s).

    Returns:
        Position (m), velocity (m/s) and acceleration (m/s^2), each of shape (DECK_BLOCK,).
    """
    return deck.on_grid(block * DECK_BLOCK * dt, dt, DECK_BLOCK)
