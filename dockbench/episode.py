"""Run one controller on one scenario and measure it: the episode record.

Owns: the loop controller.reset / act / sim.step, fault isolation inside an episode (a
controller that raises, returns NaN/inf, or overruns the wall-time limit fails *its episode*
with the reason recorded), per-decision timing (``time.perf_counter_ns`` around ``act``
only), and the metrics of docs/suites.md (episode outcomes). Does not own: scheduling, workers or storage
(``dockbench.harness``, ``dockbench.store``).
"""

from __future__ import annotations

import math
import signal
import threading
import time
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from dockbench.controller import Controller
from dockbench.errors import EpisodeTimeoutError
from dockbench.scenarios import Scenario
from dockbench.simulation import LandingSim

__all__ = ["EpisodeResult", "run_episode", "finish_result", "set_timing", "FAILURE_REASONS",
           "TIMING_FIELDS", "WallClock", "CONTROLLER_FAULTS", "thrust_value", "not_a_thrust"]

FAILURE_REASONS = ("timeout", "hard_impact", "out_of_bounds", "controller_error",
                   "nonfinite_action", "wall_timeout", "worker_crash")
"""Every value ``EpisodeResult.failure_reason`` can take (None: the episode succeeded)."""
CONTROLLER_FAULTS = BaseException
"""What a controller may raise and fail only its episode with: anything -- an error,
``sys.exit()``, a ``BaseException`` of its own, ``GeneratorExit`` -- but ``KeyboardInterrupt``
(Ctrl-C; the CLI raises a subclass of it on SIGTERM), which stops the run. Every handler is
written ``except KeyboardInterrupt: raise`` then ``except CONTROLLER_FAULTS``."""
TIMING_FIELDS = ("inference_us_p50", "inference_us_p99", "inference_us_max", "inference_us_mean",
                 "wall_time_s")
"""The columns that measure time (decision latencies in us, the episode's wall time in s):
they differ between runs, so determinism comparisons leave them out."""


@dataclass
class EpisodeResult:
    """One row of the ``episodes`` table (controller x scenario)."""

    controller: str
    condition: str
    scenario: int
    split: str = "eval"
    landed: bool = False
    success: bool = False
    failure_reason: str | None = None
    time_to_land_s: float | None = None
    impact_velocity_mps: float | None = None
    """|dz/dt - dz_w/dt| at touchdown."""
    relative_velocity_mps: float | None = None
    """Signed dz/dt - dz_w/dt at touchdown (negative = closing)."""
    uav_velocity_mps: float | None = None
    deck_velocity_mps: float | None = None
    deck_position_m: float | None = None
    control_effort_mps2: float | None = None
    """RMS of (applied U - nominal hover) over the episode."""
    saturation_share: float | None = None
    """Share of the episode's steps whose applied command was at a thrust limit."""
    steps: int = 0
    solver_fallbacks: int = 0
    error: str | None = None
    inference_us_p50: float | None = None
    inference_us_p99: float | None = None
    inference_us_max: float | None = None
    inference_us_mean: float | None = None
    wall_time_s: float | None = None
    trajectory: dict[str, list[float]] | None = field(default=None, repr=False)
    decision_us: np.ndarray | None = field(default=None, repr=False)
    """The per-decision latencies this row measured (us, float32), stored beside the row so
    the summary can pool them; None where the timing columns are another row's (the other
    episodes of a batch share the one measurement its shadow controller made)."""
    scenario_facts: dict[str, Any] | None = field(default=None, repr=False, compare=False)
    """The store's facts of this row's scenario (``Scenario.metadata`` with its key), sent
    along by the process that built the scenario when the run asked for them; else None."""

    def row(self) -> dict[str, Any]:
        """The store's columns (every field but the trajectory); the values are scalars, so no
        deep copy (``dataclasses.asdict`` would copy a recorded trajectory only to drop it).

        Returns:
            Column name to value, for every field but ``trajectory``, ``decision_us`` and
                ``scenario_facts``.
        """
        return {name: getattr(self, name) for name in _ROW_FIELDS}

    def comparable(self) -> dict[str, Any]:
        """The row without timing columns (what determinism tests compare).

        Returns:
            :meth:`row` without the :data:`TIMING_FIELDS`.
        """
        d = self.row()
        for k in TIMING_FIELDS:
            d.pop(k)
        return d


_ROW_FIELDS = tuple(f.name for f in fields(EpisodeResult)
                    if f.name not in ("trajectory", "decision_us", "scenario_facts"))

_NOT_NUMBERS = (bool, np.bool_, str, bytes, complex, np.complexfloating, type(None))


def thrust_value(u: Any) -> float | None:
    """``act()``'s return value as a float, or None if it is not one real number.

    Accepted: ``float`` and ``int``, numpy's floating and integer scalars, a numpy array
    holding exactly one of those (shape ``()``, ``(1,)``, ``(1, 1)``, ...), and any other
    object that converts itself with ``float()`` (a one-element torch tensor, a Fraction).
    Refused: ``bool`` (also numpy's), ``str`` and ``bytes`` -- even ``"9.81"`` --, ``None``,
    complex numbers, arrays of another size or of a non-numeric dtype. An int too large for
    a float is ``inf`` (so ``nonfinite_action``, as NaN and inf are).

    Args:
        u: What ``act()`` returned.

    Returns:
        The thrust command as a float (possibly NaN or inf), or None if ``u`` is refused.
    """
    if isinstance(u, _NOT_NUMBERS):
        return None
    if isinstance(u, np.ndarray):
        if u.size != 1 or u.dtype.kind not in "iuf":
            return None
        u = u.item()
    try:
        return float(u)
    except OverflowError:
        return math.inf
    except (TypeError, ValueError):
        return None


def not_a_thrust(method: str, u: Any, t_s: float) -> str:
    """The error of an episode whose controller's ``method`` (``"act()"`` or
    ``"act_batch()"``) returned ``u``, which is not what it must return.

    Args:
        method: ``"act()"`` or ``"act_batch()"``; selects what the message says is required.
        u: The refused return value (shown as its type and a repr cut to 40 characters, or
            an array's dtype and shape).
        t_s: Simulation time of the decision, in s.

    Returns:
        The one-line error recorded for the episode.
    """
    if isinstance(u, np.ndarray):
        shown = f"a {u.dtype} array of shape {u.shape}"
    else:
        try:
            text = repr(u)
        except KeyboardInterrupt:
            raise
        except CONTROLLER_FAULTS:
            text = "(whose repr() failed)"
        shown = f"{type(u).__name__} {text if len(text) <= 40 else text[:37] + '...'}"
    must = ("one real number per row (an array of a float or integer dtype)" if method == "act_batch()" else
            "one real number (a float or int, a numpy number, or an array holding exactly one)")
    return f"{method} returned {shown} at t = {t_s:.2f} s; it must return {must}"


class WallClock:
    """Raise :class:`EpisodeTimeoutError` in the main thread after ``limit_s`` (SIGALRM).

    Only armed in the main thread of a process with SIGALRM; elsewhere the harness's
    process-level deadline is the guard.

    Use as a context manager around the episode; leaving it disarms the timer and restores the
    previous SIGALRM handler.

    Args:
        limit_s: Wall-time limit, in s; None or 0 never arms.

    Raises:
        EpisodeTimeoutError: Inside the ``with`` block, when ``limit_s`` has elapsed.
    """

    def __init__(self, limit_s: float | None):
        self.limit = limit_s
        self.armed = False

    def __enter__(self):
        if (self.limit and hasattr(signal, "setitimer")
                and threading.current_thread() is threading.main_thread()):
            def _fire(signum, frame):
                raise EpisodeTimeoutError(f"episode exceeded its wall-time limit of {self.limit:g} s")

            self._old = signal.signal(signal.SIGALRM, _fire)
            signal.setitimer(signal.ITIMER_REAL, self.limit)
            self.armed = True
        return self

    def __exit__(self, *exc):
        if self.armed:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self._old)
        return False


def _describe(exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}"
    return text if len(text) <= 300 else text[:297] + "..."


def run_episode(scenario: Scenario, controller: Controller, *, controller_id: str | None = None,
                privileged: bool = False, record_trajectory: bool = False,
                wall_time_limit_s: float | None = None) -> EpisodeResult:
    """Run ``controller`` on ``scenario`` once and return its :class:`EpisodeResult`.

    Never raises for controller faults: they become ``controller_error`` (anything raised
    but ``KeyboardInterrupt``, or an ``act()`` return value that is not one real number --
    see :func:`thrust_value`), ``nonfinite_action`` (NaN or inf) or ``wall_timeout``
    failures of this episode. ``KeyboardInterrupt`` propagates: the run stops.

    Args:
        scenario: The scenario to fly.
        controller: The controller; ``reset`` is called with the scenario's episode spec, then
            ``act`` once per control step.
        controller_id: The id recorded in the result; None takes the controller's ``name``.
        privileged: Tell the controller the exact future deck (an oracle).
        record_trajectory: Record ``t`` (s), ``z`` (m), ``deck`` (m), ``h`` (relative
            height, m) and ``u`` (applied command, m/s^2; NaN at the last sample) per step in
            ``EpisodeResult.trajectory``.
        wall_time_limit_s: Wall-time limit of the episode, in s; None takes the suite's
            ``success.wall_time_limit_s``.

    Returns:
        The episode's row: outcome, failure reason and error, touchdown metrics, effort,
            saturation share and decision timing.

    Raises:
        KeyboardInterrupt: Ctrl-C or SIGTERM during the episode (it is not recorded).
    """
    key = scenario.key
    res = EpisodeResult(controller=controller_id or getattr(controller, "name", "controller"),
                        condition=key.condition, scenario=key.index, split=key.split)
    sim = LandingSim(scenario)
    spec = scenario.episode_spec(privileged=privileged)
    u0 = spec.plant.hover_thrust(0.0)
    limit = wall_time_limit_s if wall_time_limit_s is not None else scenario.suite.success.wall_time_limit_s
    times_ns: list[int] = []
    effort_sq, saturated = 0.0, 0
    traj: dict[str, list[float]] | None = (
        {"t": [], "z": [], "deck": [], "h": [], "u": []} if record_trajectory else None)
    clock = time.perf_counter_ns
    start = time.perf_counter()
    out = None
    try:
        with WallClock(limit):
            controller.reset(spec)
            obs = sim.reset()
            while True:
                t0 = clock()
                u = controller.act(obs)
                times_ns.append(clock() - t0)
                if isinstance(u, float):  # float and numpy's float64: the usual case, one check
                    u = float(u)
                else:
                    value = thrust_value(u)
                    if value is None:
                        res.failure_reason, res.error = "controller_error", not_a_thrust("act()", u, obs.t_s)
                        break
                    u = value
                if not math.isfinite(u):
                    res.failure_reason = "nonfinite_action"
                    res.error = f"act() returned {u!r} at t = {obs.t_s:.2f} s"
                    break
                if traj is not None:
                    _record(traj, sim, u)
                out = sim.step(u)
                d = out.u_applied - u0
                effort_sq += d * d
                saturated += out.saturated
                obs = out.obs
                if out.done:
                    break
    except EpisodeTimeoutError as exc:
        res.failure_reason, res.error = "wall_timeout", str(exc)
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM: the run stops, this episode is not recorded
        raise
    except CONTROLLER_FAULTS as exc:  # any other controller fault fails only its episode
        res.failure_reason, res.error = "controller_error", _describe(exc)
    res.wall_time_s = time.perf_counter() - start
    set_timing(res, times_ns)
    finish_result(res, steps=sim.k, effort_sq=effort_sq, saturated=saturated, touchdown=sim.touchdown,
                  end_reason=None if out is None else out.reason,
                  impact_limit_mps=scenario.suite.success.impact_velocity_max_mps)
    res.solver_fallbacks = _count(_episode_info(controller).get("solver_fallbacks", 0))
    if traj is not None:
        traj["t"].append(sim.t)
        traj["z"].append(float(sim.x[0]))
        traj["deck"].append(float(sim.x[0]) - sim.height_m)
        traj["h"].append(sim.height_m)
        traj["u"].append(math.nan)
        res.trajectory = traj
    return res


def _record(traj: dict[str, list[float]], sim: LandingSim, u: float) -> None:
    traj["t"].append(sim.t)
    traj["z"].append(float(sim.x[0]))
    traj["deck"].append(float(sim.x[0]) - sim.height_m)
    traj["h"].append(sim.height_m)
    traj["u"].append(min(max(u, sim.u_min), sim.u_max))


def _count(v: Any) -> int:
    """A controller's reported count, 0 if it is not a non-negative whole number (its report is
    advisory: a bad one must not fail the episode, still less the run)."""
    try:
        n = int(v)
    except (TypeError, ValueError, OverflowError):
        return 0
    return n if n >= 0 and n == v else 0


def _episode_info(controller: Any) -> dict[str, Any]:
    info = getattr(controller, "episode_info", None)
    if not callable(info):
        return {}
    try:
        d = info()
        return d if isinstance(d, dict) else {}
    except KeyboardInterrupt:
        raise
    except CONTROLLER_FAULTS:  # advisory: a failing report is no report
        return {}


def set_timing(res: EpisodeResult, times_ns: list[int]) -> None:
    """Inference-time columns from per-decision times (ns).

    Args:
        res: The result to fill in place (``inference_us_*`` in us, and ``decision_us``);
            left unchanged when ``times_ns`` is empty.
        times_ns: Wall time of each decision, in ns.
    """
    if times_ns:
        us = np.asarray(times_ns, dtype=float) / 1e3
        res.inference_us_p50 = float(np.percentile(us, 50))
        res.inference_us_p99 = float(np.percentile(us, 99))
        res.inference_us_max = float(us.max())
        res.inference_us_mean = float(us.mean())
        res.decision_us = us.astype(np.float32)


def finish_result(res: EpisodeResult, *, steps: int, effort_sq: float, saturated: int,
                  touchdown, end_reason: str | None, impact_limit_mps: float) -> None:
    """Metrics and verdict of an episode from its accumulated totals (shared with the batch).

    A failure reason already set (a controller fault) is kept; otherwise a touchdown above the
    impact limit is ``hard_impact`` and an episode that ended by ``timeout`` or
    ``out_of_bounds`` fails with that reason.

    Args:
        res: The result to fill in place.
        steps: Number of control steps taken.
        effort_sq: Sum over steps of (applied U - nominal hover)^2, in (m/s^2)^2.
        saturated: Number of steps whose applied command was at a thrust limit.
        touchdown: The simulation's ``Touchdown``, or None if the UAV did not land.
        end_reason: How the simulation ended (``"landed"``, ``"timeout"``,
            ``"out_of_bounds"``), or None if it did not end.
        impact_limit_mps: Largest impact velocity of a successful landing, in m/s.
    """
    res.steps = steps
    if steps:
        res.control_effort_mps2 = math.sqrt(effort_sq / steps)
        res.saturation_share = saturated / steps
    td = touchdown
    if td is not None:
        res.landed = True
        res.time_to_land_s = td.t_s
        res.impact_velocity_mps = td.impact_velocity_mps
        res.relative_velocity_mps = td.relative_velocity_mps
        res.uav_velocity_mps = td.uav_velocity_mps
        res.deck_velocity_mps = td.deck_velocity_mps
        res.deck_position_m = td.deck_position_m
    if res.failure_reason is not None:
        return
    if td is not None:
        res.success = td.impact_velocity_mps <= impact_limit_mps
        if not res.success:
            res.failure_reason = "hard_impact"
    elif end_reason in ("timeout", "out_of_bounds"):
        res.failure_reason = end_reason
