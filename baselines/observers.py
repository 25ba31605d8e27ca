"""The steady-state joint observer ``lqr`` and ``mpc`` estimate the relative state with.

Owns: :class:`SteadyStateObserver` -- a fixed-gain Kalman filter on the joint UAV + deck
model of ``models`` with the *kinematic* deck (constant velocity, white acceleration: no
wave model, what an alpha-beta filter on the deck height assumes) -- and
:func:`steady_state_gain` (the discrete algebraic Riccati equation; the tests check
filterpy's converged gain against it). Does not own the models (``models``) or the wave-model
filter (``kalman.KalmanDeckPredictor``).

It filters all three sensors: the altimeter h = z - z_w, the altitude z and the own velocity
z'. The own state is known well (a velocity sensor plus a known model), so the relative
velocity h' = z' - z_w' is as good as the deck-rate estimate from the deck height
y_z - y_h. The gain is the steady-state one, x = x^- + K (y - H x^-), K = P H' (H P H' + R)^-1
with P the DARE's a-priori covariance: a step is two small matrix-vector products, cheap
enough for a 20 us budget. Latency: the filter runs at the measured instant and its estimate
is carried to now with the commands sent since (``models.CommandHistory``).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from dockbench.controller import EpisodeSpec, Observation

from .models import CommandHistory, JointModel, constant_velocity_deck, joint_model

__all__ = ["steady_state_gain", "SteadyStateObserver"]


def steady_state_gain(f: np.ndarray, h: np.ndarray, q: np.ndarray, r: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(K, P_prior) of the steady-state filter x = x^- + K (y - H x^-).

    P_prior solves P = F P F' - F P H' (H P H' + R)^-1 H P F' + Q (the DARE with (F', H'):
    estimation is the dual of control), and K = P H' (H P H' + R)^-1.

    Args:
        f: State transition F, shape (n, n).
        h: Measurement matrix H, shape (m, n).
        q: Process noise covariance Q, shape (n, n).
        r: Measurement noise covariance R, shape (m, m).

    Returns:
        (K, P_prior): the gain, shape (n, m), and the prior covariance, shape (n, n).
    """
    p = scipy.linalg.solve_discrete_are(f.T, h.T, q, r)
    k = p @ h.T @ np.linalg.inv(h @ p @ h.T + r)
    return k, p


_DESIGNS: dict[tuple, tuple[JointModel, np.ndarray]] = {}


def _design(spec: EpisodeSpec, deck_accel_noise: float, own_accel_noise: float,
            bias_noise: float) -> tuple[JointModel, np.ndarray]:
    sigmas = (spec.height_noise_m, spec.altitude_noise_m, spec.velocity_noise_mps)
    key = (spec.plant, spec.dt_s, sigmas, deck_accel_noise, own_accel_noise, bias_noise)
    if key not in _DESIGNS:
        deck = constant_velocity_deck(deck_accel_noise, 1.0, 1.0)
        model = joint_model(spec.plant, spec.dt_s, deck, sigmas=sigmas,
                            own_accel_noise=own_accel_noise, bias_noise=bias_noise,
                            bias_sigma0=0.5)
        k, _ = steady_state_gain(model.f, model.h, model.q, model.r)
        k.setflags(write=False)
        _DESIGNS[key] = (model, k)
    return _DESIGNS[key]


class SteadyStateObserver:
    """Fixed-gain KF on [z, z', (U_a,) d, z_w, z_w'] from all three sensors."""

    def __init__(self, *, deck_accel_noise: float, own_accel_noise: float = 0.2,
                 bias_noise: float = 0.1):
        """Args (square roots of continuous white-noise intensities):
            deck_accel_noise: the deck's white acceleration, m/s^2/sqrt(Hz).
            own_accel_noise: unmodelled UAV acceleration, m/s^2/sqrt(Hz).
            bias_noise: random walk of the unknown acceleration d, m/s^3/sqrt(Hz).
        """
        self.noise = (deck_accel_noise, own_accel_noise, bias_noise)
        self.history = CommandHistory()

    def reset(self, spec: EpisodeSpec) -> None:
        """Start an episode: design (or reuse) the filter for ``spec``, forget the estimate.

        Args:
            spec: The episode's spec (nominal plant, control period, noise levels, latency).
        """
        self.model, self.k = _design(spec, *self.noise)
        self.latency = spec.latency_steps
        self.u0 = spec.plant.hover_thrust(0.0)
        self.history.clear()
        self.x: np.ndarray | None = None
        self.m = 0  # the step index the filter's estimate refers to
        nu = self.model.n_own
        self.i_zw, self.i_vw = nu, nu + 1

    def update(self, obs: Observation) -> np.ndarray:
        """Fold in ``obs``; return the joint estimate carried to now.

        Args:
            obs: The (possibly delayed) measurements; ``obs.step`` is the current step.

        Returns:
            The joint state estimate [z, z', (U_a,) d, z_w, z_w'] at the current step, carried
            over the latency with the recorded commands.
        """
        y = np.array([obs.height_m, obs.altitude_m, obs.velocity_mps])
        model = self.model
        if self.x is None:
            self.x, _ = model.prior(y, self.u0)
            self.x[self.i_zw] = y[1] - y[0]
        m = max(obs.step - self.latency, 0)
        f, b = model.f, model.b
        while self.m < m:
            self.x = f @ self.x + b[:, 0] * self.history.u[self.m] + b[:, 1]
            self.m += 1
        self.x = self.x + self.k @ (y - model.h @ self.x)
        self.now = self.history.replay(self.x, f, b, m)
        return self.now

    def record(self, u: float) -> None:
        """Remember the (clipped) command just sent.

        Args:
            u: The command, m/s^2.
        """
        self.history.append(u)
