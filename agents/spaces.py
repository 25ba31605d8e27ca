"""The interface between the landing problem and a network: scaling, stacking, action mapping.

Owns: the small transforms that training (as Gymnasium wrappers, ``dockbench.agents.train``)
and inference (``dockbench.agents.policy``) must apply identically, and their plain-data form
for a policy's JSON metadata. Does not own: the observation features themselves -- those are
``dockbench.features.ObservationEncoder`` on both sides -- nor any network.

- :class:`ObservationScaling`: ``x_net = x / scale`` elementwise (scale 1 = raw, as the
  authors' released code feeds the network).
- :class:`FeatureStack`: the network sees the last ``k`` scaled feature vectors, oldest
  first, concatenated (padded with the first vector of the episode); ``k = 1`` is the plain
  features. A short history lets the network filter the noisy relative-velocity estimate
  itself (a policy has no memory otherwise).
- :class:`ActionMapping`: how a network output becomes thrust U (m/s^2, per nominal mass):
  ``"discrete"``: index -> ``dockbench.env.discrete_thrust(a, U0(z), dU)`` -- the paper's
  A_d = [U0 + dU, U0, U0 - dU] with U0 the nominal hover thrust at the measured altitude;
  ``"affine"``: a in [-1, 1] (clipped) -> ``center + half_range * a``. With center and
  half-range of the suite's box this is gymnasium's ``RescaleAction`` (the ``paper``
  presets); the ``tuned`` presets centre it on hover instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from dockbench.errors import ConfigError

__all__ = ["ObservationScaling", "FeatureStack", "ActionMapping"]


@dataclass(frozen=True)
class ObservationScaling:
    """Divide each feature by a fixed positive scale (no running statistics to export).

    Raises:
        ConfigError: ``scale`` is empty or holds a value that is not a finite number > 0.
    """

    scale: tuple[float, ...]
    """One positive scale per feature, in the feature's unit (m or m/s)."""

    def __post_init__(self) -> None:
        if not self.scale or not all(isinstance(s, (int, float)) and math.isfinite(s) and s > 0
                                     for s in self.scale):
            raise ConfigError(f"observation scale must be positive finite numbers, got {self.scale!r}")

    @property
    def inverse(self) -> np.ndarray:
        """1 / scale per feature, float64."""
        return 1.0 / np.asarray(self.scale, dtype=np.float64)

    def apply(self, x: np.ndarray) -> np.ndarray:
        """The scaled features.

        Args:
            x: Features, shape (..., n).

        Returns:
            ``x`` times 1 / scale, float32.
        """
        return np.asarray(x, dtype=np.float32) * self.inverse.astype(np.float32)

    def to_dict(self) -> dict[str, Any]:
        """The scaling as plain data: ``{"scale": [...]}``."""
        return {"scale": list(self.scale)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ObservationScaling:
        """The scaling :meth:`to_dict` describes.

        Args:
            d: ``{"scale": [...]}``.

        Returns:
            The scaling.

        Raises:
            ConfigError: a scale is not a finite number > 0.
        """
        return cls(tuple(float(s) for s in d["scale"]))


class FeatureStack:
    """The last ``k`` feature vectors of ``n`` features each, oldest first, as one (k n,) vector.

    :meth:`reset` starts an episode (the first vector fills the history); :meth:`push` adds
    one. Both return a view of the internal buffer: copy it to keep it.

    Args:
        k: Number of vectors kept, in [1, 64].
        n: Features per vector.

    Raises:
        ConfigError: ``k`` is not an integer in [1, 64].
    """

    def __init__(self, k: int, n: int):
        if not (isinstance(k, int) and 1 <= k <= 64):
            raise ConfigError(f"observation stack must be an integer in [1, 64], got {k!r}")
        self.k, self.n = k, n
        self._buf = np.zeros(k * n, dtype=np.float32)

    def reset(self, x: np.ndarray) -> np.ndarray:
        """Start an episode: the history is ``k`` copies of ``x``.

        Args:
            x: The first feature vector, shape (n,).

        Returns:
            The stacked vector, shape (k n,) (a view of the buffer).
        """
        self._buf[:] = np.tile(np.asarray(x, dtype=np.float32), self.k)
        return self._buf

    def push(self, x: np.ndarray) -> np.ndarray:
        """Add ``x`` as the newest vector, dropping the oldest.

        Args:
            x: The feature vector, shape (n,).

        Returns:
            The stacked vector, shape (k n,) (a view of the buffer).
        """
        n = self.n
        self._buf[:-n] = self._buf[n:]
        self._buf[-n:] = x
        return self._buf

    # -- batched path: one history per episode (row), independent of reset/push ------------
    def reset_rows(self, rows: int) -> None:
        """Start ``rows`` episodes for :meth:`push_rows`.

        Args:
            rows: Number of episodes.
        """
        self._rows = np.zeros((rows, self.k * self.n), dtype=np.float32)
        self._started = np.zeros(rows, dtype=bool)

    def push_rows(self, index: np.ndarray, x: np.ndarray) -> np.ndarray:
        """:meth:`reset` (an episode's first vector) or :meth:`push` for episodes ``index``,
        ``x`` (len(index), n): returns (len(index), k n), each row what :meth:`reset` or
        :meth:`push` would return (the same float32 copies, in the same places).

        Args:
            index: Episodes of the rows, shape (r,).
            x: Feature vectors, shape (r, n).

        Returns:
            The stacked vectors, shape (r, k n) (a new array).
        """
        n = self.n
        new = self._rows[index]  # a copy: shift it as push shifts its buffer
        new[:, :-n] = new[:, n:]
        new[:, -n:] = x
        fresh = ~self._started[index]
        if fresh.any():
            new[fresh] = np.tile(np.asarray(x[fresh], dtype=np.float32), (1, self.k))
            self._started[index[fresh]] = True
        self._rows[index] = new
        return new


@dataclass(frozen=True)
class ActionMapping:
    """Network output -> thrust per nominal mass U (m/s^2).

    Raises:
        ConfigError: ``kind`` is unknown, or (affine) the center is not finite or the half
            range not a finite number > 0.
    """

    kind: str
    """"discrete" (3 actions U0 + dU, U0, U0 - dU) or "affine" (a in [-1, 1])."""
    center_mps2: float = 0.0
    """affine: U at a = 0."""
    half_range_mps2: float = 1.0
    """affine: U(1) - U(0)."""

    def __post_init__(self) -> None:
        if self.kind not in ("discrete", "affine"):
            raise ConfigError(f"action mapping kind must be 'discrete' or 'affine', got {self.kind!r}")
        if self.kind == "affine" and not (math.isfinite(self.center_mps2) and self.half_range_mps2 > 0
                                          and math.isfinite(self.half_range_mps2)):
            raise ConfigError(f"affine action mapping needs a finite center and half_range_mps2 > 0, "
                              f"got {self.center_mps2!r}, {self.half_range_mps2!r}")

    def thrust(self, a):
        """affine: U for a network output a, a float or an array of them (clipped to [-1, 1]
        as SB3's predict does).

        Args:
            a: The network output(s).

        Returns:
            U, m/s^2 (an array for an array ``a``).
        """
        if isinstance(a, np.ndarray):
            a = np.minimum(np.maximum(a, -1.0), 1.0)
        else:
            a = -1.0 if a < -1.0 else (1.0 if a > 1.0 else a)
        return self.center_mps2 + self.half_range_mps2 * a

    def to_dict(self) -> dict[str, Any]:
        """The mapping as plain data (for the policy metadata), with its formula in words.

        Returns:
            ``{"kind": "discrete", ...}`` or ``{"kind": "affine", "center_mps2", "half_range_mps2",
            ...}``.
        """
        if self.kind == "discrete":
            return {"kind": "discrete", "actions": ["U0 + dU", "U0", "U0 - dU"],
                    "u0": "nominal hover thrust at the measured altitude", "delta_u": "the suite's dynamics.delta_u_mps2"}
        return {"kind": "affine", "center_mps2": self.center_mps2, "half_range_mps2": self.half_range_mps2,
                "formula": "U = center_mps2 + half_range_mps2 * clip(a, -1, 1)"}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ActionMapping:
        """The mapping :meth:`to_dict` describes.

        Args:
            d: The mapping's plain data.

        Returns:
            The mapping.

        Raises:
            ConfigError: the kind is unknown or the affine values are out of range.
        """
        if d.get("kind") == "discrete":
            return cls("discrete")
        return cls(str(d.get("kind")), float(d["center_mps2"]), float(d["half_range_mps2"]))
