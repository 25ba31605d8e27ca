"""The descent reference: how fast the UAV should close on the deck, in closed form.

Owns: the suite's ``[reference]`` schema and the two descent profiles, as a trajectory
h_ref(t) with its derivatives (what tracking baselines follow) and as a velocity field
v_des(t, h) (the desired velocity of the Gymnasium reward). Does not own: how a controller
tracks it.

``exponential`` (the seed paper's "exponential decay of the required velocity"):
    dh/dt = -s(t) (v_f + lambda max(h, 0)),  s(t) = 1 - exp(-t/T).
    With S(t) = integral_0^t s = t - T (1 - exp(-t/T)): for h > 0,
    h + v_f/lambda = (h0 + v_f/lambda) exp(-lambda S(t)); h reaches 0 at
    S* = ln((lambda h0 + v_f)/v_f)/lambda and continues at dh/dt = -s(t) v_f.
``braking`` (for long descents with little thrust margin, e.g. the paper's +-1 m/s^2):
    a trapezoidal speed profile -- accelerate at a, cruise at v_max, brake at a so that the
    speed is v_f when h = 0 -- i.e. v_des(h) = min(a t, v_max, sqrt(v_f^2 + 2 a h)).
Both end at the closing speed v_f, so a tracking controller touches down at about v_f.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from dockbench.config import spec

__all__ = ["ReferenceConfig", "DescentReference"]


@dataclass(frozen=True)
class ReferenceConfig:
    """The ``[reference]`` table: the descent profile."""

    shape: Literal["exponential", "braking"] = spec(
        "exponential", doc="'exponential' (the paper's decaying velocity) or 'braking' (trapezoidal).")
    final_speed_mps: float = spec(0.2, gt=0.0, le=5.0, unit="m/s", doc="Closing speed at contact, v_f.")
    decay_rate_1ps: float = spec(0.5, gt=0.0, le=10.0, unit="1/s", doc="exponential: lambda.")
    soft_start_s: float = spec(1.0, ge=0.0, le=20.0, unit="s", doc="exponential: soft-start time constant T.")
    accel_mps2: float = spec(0.8, gt=0.0, le=50.0, unit="m/s^2", doc="braking: acceleration and braking rate a.")
    max_speed_mps: float = spec(5.0, gt=0.0, le=50.0, unit="m/s", doc="braking: cruise speed cap v_max.")

    def _validate(self, path: str) -> None:
        from dockbench.errors import ConfigError

        if self.shape == "braking" and self.max_speed_mps < self.final_speed_mps:
            raise ConfigError(f"{path}.max_speed_mps must be >= final_speed_mps "
                              f"({self.final_speed_mps:g} m/s), got {self.max_speed_mps:g}")

    def desired_velocity(self, t_s: float, h_m: float) -> float:
        """Desired relative velocity (negative = closing) at time t and current height h.

        Args:
            t_s: Time since the start of the descent, s (a negative time counts as 0).
            h_m: Current relative height, m (a negative height counts as 0).

        Returns:
            v_des, m/s (<= 0).
        """
        h = max(h_m, 0.0)
        t = max(t_s, 0.0)
        if self.shape == "braking":
            a = self.accel_mps2
            return -min(max(a * t, 1e-9), self.max_speed_mps, math.sqrt(self.final_speed_mps**2 + 2 * a * h))
        s = 1.0 - math.exp(-t / self.soft_start_s) if self.soft_start_s > 0 else 1.0
        return -s * (self.final_speed_mps + self.decay_rate_1ps * h)


def soft_start(t: float, t_soft: float) -> tuple[float, float, float]:
    """The exponential shape's soft start at t >= 0: s(t) = 1 - exp(-t/T), ds/dt and
    S(t) = integral of s (T <= 0: no soft start). Shared by the batched references."""
    if t_soft <= 0.0:
        return 1.0, 0.0, t
    e = math.exp(-t / t_soft)
    return 1.0 - e, e / t_soft, t - t_soft * (1.0 - e)


class DescentReference:
    """h_ref(t), dh_ref/dt, d2h_ref/dt2 from start height h0 for a :class:`ReferenceConfig`.

    Args:
        h0_m: Start height above the deck, m (a negative height counts as 0).
        config: The suite's descent profile.
    """

    def __init__(self, h0_m: float, config: ReferenceConfig):
        self.h0 = max(float(h0_m), 0.0)
        self.cfg = config
        vf = config.final_speed_mps
        if config.shape == "exponential":
            lam = config.decay_rate_1ps
            self._s_star = math.log((lam * self.h0 + vf) / vf) / lam
        else:
            a, vmax = config.accel_mps2, config.max_speed_mps
            # ramp at a until the braking curve v^2 = v_f^2 + 2 a h (or v_max) is met
            t1 = math.sqrt((vf**2 + 2 * a * self.h0) / (2 * a * a))
            v1 = a * t1
            if v1 > vmax:  # trapezoid: ramp to vmax, cruise, brake
                t1 = vmax / a
                h1 = self.h0 - 0.5 * a * t1 * t1
                h_brake = (vmax**2 - vf**2) / (2 * a)
                t_cruise = max(h1 - h_brake, 0.0) / vmax
                v1 = vmax
            else:
                h1, t_cruise = self.h0 - 0.5 * a * t1 * t1, 0.0
            self._t1, self._v1, self._h1, self._tc = t1, v1, h1, t_cruise
            self._t2 = t1 + t_cruise + (v1 - vf) / a

    def at(self, t_s: float) -> tuple[float, float, float]:
        """(h_ref, dh_ref/dt, d2h_ref/dt2) at time t >= 0.

        Args:
            t_s: Time since the start of the descent, s (a negative time counts as 0).

        Returns:
            Height (m), velocity (m/s) and acceleration (m/s^2) of the reference; after
            contact h_ref continues below 0 at dh/dt = -v_f (times s(t) for exponential).
        """
        t = max(t_s, 0.0)
        cfg = self.cfg
        vf = cfg.final_speed_mps
        if cfg.shape == "exponential":
            lam = cfg.decay_rate_1ps
            s, ds, big_s = soft_start(t, cfg.soft_start_s)
            if big_s <= self._s_star:
                c = (self.h0 + vf / lam) * math.exp(-lam * big_s)
                return c - vf / lam, -s * lam * c, -ds * lam * c + (s * lam) ** 2 * c
            return -vf * (big_s - self._s_star), -s * vf, -ds * vf
        a, t1, v1, h1, tc = cfg.accel_mps2, self._t1, self._v1, self._h1, self._tc
        if t <= t1:
            return self.h0 - 0.5 * a * t * t, -a * t, -a
        if t <= t1 + tc:
            return h1 - v1 * (t - t1), -v1, 0.0
        tb = t - t1 - tc
        hb = h1 - v1 * tc
        if t <= self._t2:
            return hb - v1 * tb + 0.5 * a * tb * tb, -(v1 - a * tb), a
        return -vf * (t - self._t2), -vf, 0.0

    def contact_time_s(self) -> float:
        """When h_ref reaches 0.

        Returns:
            The contact time of the reference, s (for ``exponential``, by bisection).
        """
        if self.cfg.shape == "braking":
            return self._t2
        lo, hi = 0.0, self._s_star + self.cfg.soft_start_s + 1.0
        for _ in range(80):  # S(t) is monotone: bisection
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if soft_start(mid, self.cfg.soft_start_s)[2] < self._s_star else (lo, mid)
        return 0.5 * (lo + hi)
