"""Observation encoders: measurements -> the vector a learned policy sees.

Owns: the feature pipelines shared by the Gymnasium environment (training) and the learned
controllers (evaluation), so a policy sees at evaluation exactly what it saw in training.
Does not own: the measurements themselves (``dockbench.simulation``).

- ``"paper"``: [h, dz/dt] -- the seed paper's state S = [z - z_w, z dot] (measured).
- ``"extended"``: [h, dz/dt, dh/dt estimate] -- adds the relative velocity from a first-order
  low-passed finite difference of h (time constant ``tf_s``). A policy on [h, dz/dt] alone
  cannot see the deck's velocity, the one thing that decides a soft touchdown at Hs >= 2 m
  (docs/agents.md, the tuned presets).
"""

from __future__ import annotations

import math

import numpy as np

from dockbench.controller import Observation
from dockbench.errors import ConfigError

__all__ = ["ObservationEncoder", "OBSERVATION_MODES"]

OBSERVATION_MODES = {"paper": 2, "extended": 3}


class ObservationEncoder:
    """Stateful encoder; call :meth:`reset` at episode start, then :meth:`encode` every step.

    Args:
        mode: ``"paper"`` or ``"extended"`` (see the module's docstring).
        dt_s: Control period, s.
        tf_s: Time constant of the dh/dt low-pass filter, s (``"extended"`` only).

    Raises:
        ConfigError: ``mode`` is unknown, or ``tf_s`` is not a finite number > 0.
    """

    def __init__(self, mode: str = "paper", dt_s: float = 0.05, tf_s: float = 0.2):
        if mode not in OBSERVATION_MODES:
            raise ConfigError(f"observation must be one of {', '.join(OBSERVATION_MODES)}, got {mode!r}")
        if not (tf_s > 0 and math.isfinite(tf_s)):
            raise ConfigError(f"tf_s must be > 0 s, got {tf_s!r}")
        self.mode, self.dt, self.tf = mode, float(dt_s), float(tf_s)
        self.size = OBSERVATION_MODES[mode]
        self._alpha = self.dt / (self.tf + self.dt)
        self.reset()

    def reset(self) -> None:
        """Forget the previous episode's filter state (for :meth:`encode`)."""
        self._h_prev: float | None = None
        self._hdot = 0.0

    def encode(self, obs: Observation) -> np.ndarray:
        """The feature vector of one observation (advances the filter in ``"extended"``).

        Args:
            obs: The measurements.

        Returns:
            float32 array of shape (size,): [h (m), dz/dt (m/s)] and, in ``"extended"``, the
            dh/dt estimate (m/s) -- the measured dz/dt at the first step.
        """
        if self.mode == "paper":
            return np.array([obs.height_m, obs.velocity_mps], dtype=np.float32)
        if self._h_prev is None:
            self._hdot = obs.velocity_mps  # best guess before any difference exists
        else:
            self._hdot = self._low_pass(self._hdot, obs.height_m, self._h_prev)
        self._h_prev = obs.height_m
        return np.array([obs.height_m, obs.velocity_mps, self._hdot], dtype=np.float32)

    def _low_pass(self, hdot, h, h_prev):
        """The filtered finite difference of h, one step on (floats or arrays alike)."""
        return hdot + self._alpha * ((h - h_prev) / self.dt - hdot)

    # -- batched path: the same features for many episodes (rows) at once -------------------
    def reset_rows(self, n: int) -> None:
        """Start ``n`` episodes for :meth:`encode_rows` (independent of :meth:`reset`).

        Args:
            n: Number of episodes (rows).
        """
        self._rows = (np.zeros(n), np.zeros(n), np.zeros(n, dtype=bool))  # h_prev, hdot, started

    def encode_rows(self, index: np.ndarray, h: np.ndarray, v: np.ndarray) -> np.ndarray:
        """:meth:`encode` for episodes ``index`` with measurements ``h``, ``v`` (arrays),
        elementwise: (len(index), size) float32.

        Args:
            index: Episode of each row (positions in [0, n) of :meth:`reset_rows`), shape (r,).
            h: Measured relative heights, m, shape (r,).
            v: Measured vertical velocities, m/s, shape (r,).

        Returns:
            The features, float32 of shape (r, size).
        """
        if self.mode == "paper":
            return np.stack([h, v], axis=1).astype(np.float32)
        h_prev, hdot, started = self._rows
        rate = np.where(started[index], self._low_pass(hdot[index], h, h_prev[index]), v)
        hdot[index], h_prev[index], started[index] = rate, h, True
        return np.stack([h, v, rate], axis=1).astype(np.float32)
