"""The batched core: many episodes of one controller stepped at once, bit-identical rows.

Owns: :class:`BatchLandingSim` (numpy arrays over episodes: exact ZOH step, deck motion,
sensors with latency, in-step touchdown location, per-episode termination) and
:func:`run_batch`, the episode runner for controllers that provide the optional batched
interface ``reset_batch(specs)`` / ``act_batch(obs: BatchObservation) -> array``. Does not
own the physics' definition: every number comes from the same functions as the one-episode
path (``ExactPlant.locate/state_at``, ``dynamics.zoh_step`` and ``ExactPlant.contact_guard``
whose arithmetic ``kernels.batch_step`` performs row by row in their order,
``simulation.deck_block``, or ``waves.DeckBatch`` which reproduces it for many decks at
once), in the same order, so a test can demand identical tables.

Inference time stays honest: ``act_batch`` amortizes work, so its time per row is not a
per-decision latency. The per-decision columns of batched episodes are measured on single
``act()`` calls of a shadow controller that follows the batch's first episode, decision by
decision; ``wall_time_s`` is the batch's wall time divided among its episodes. A batch whose
``act_batch`` raises or overruns is re-run as batches of one, so a fault costs time, never a
different result (see :func:`run_batch`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dockbench.dynamics import ExactPlant
from dockbench.episode import (
    CONTROLLER_FAULTS,
    EpisodeResult,
    WallClock,
    finish_result,
    not_a_thrust,
    set_timing,
)
from dockbench.errors import EpisodeTimeoutError
from dockbench.scenarios import Scenario
from dockbench.simulation import DECK_BLOCK, Touchdown, deck_block, initial_state, plant_bounds
from dockbench.waves import DeckBatch

__all__ = ["BatchObservation", "BatchLandingSim", "run_batch", "supports_batch", "shared"]


@dataclass(frozen=True)
class BatchObservation:
    """Measurements of the still-running episodes at one control instant (rows = episodes)."""

    t_s: float
    index: np.ndarray
    """Episode of each row: its position in the list given to ``reset_batch``."""
    height_m: np.ndarray
    altitude_m: np.ndarray
    velocity_mps: np.ndarray
    step: int

    def row(self, i: int):
        """Row ``i`` as a single :class:`~dockbench.controller.Observation`.

        Args:
            i: Row position in this observation's arrays (not the episode index).

        Returns:
            The row's measurements, with this observation's ``t_s`` and ``step``.
        """
        from dockbench.controller import Observation

        return Observation(t_s=self.t_s, height_m=float(self.height_m[i]), altitude_m=float(self.altitude_m[i]),
                           velocity_mps=float(self.velocity_mps[i]), step=self.step)


def shared(specs: Sequence[Any], field: str):
    """The value of ``field`` that every spec of a batch must share (else ValueError, so
    ``run_batch`` re-runs the episodes as batches of one).

    Args:
        specs: The batch's episode specs (at least one), as given to ``reset_batch``.
        field: Name of the attribute to compare.

    Returns:
        The first spec's ``field``, which all specs equal.

    Raises:
        ValueError: Two specs differ in ``field``.
    """
    first = getattr(specs[0], field)
    for s in specs[1:]:
        if getattr(s, field) != first:
            raise ValueError(f"a batch needs one {field} for all episodes, got {first!r} and "
                             f"{getattr(s, field)!r}")
    return first


def supports_batch(controller: Any, scenarios: list[Scenario]) -> bool:
    """Whether ``run_batch`` can run these scenarios for this controller.

    Args:
        controller: The controller instance.
        scenarios: The scenarios to run together.

    Returns:
        True if the controller has callable ``reset_batch`` and ``act_batch``,
        ``scenarios`` is not empty, all scenarios share one suite and that suite's
        integrator is ``"exact"``; else False.
    """
    if not (callable(getattr(controller, "reset_batch", None)) and callable(getattr(controller, "act_batch", None))):
        return False
    if not scenarios:
        return False
    suite = scenarios[0].suite
    return suite.dynamics.integrator == "exact" and all(sc.suite is suite for sc in scenarios)


class BatchLandingSim:
    """N scenarios of one suite stepped together; finished episodes leave the active set.

    Args:
        scenarios: The N scenarios (at least one), all of one suite with the exact
            integrator.
    """

    def __init__(self, scenarios: list[Scenario]):
        from dockbench.kernels import batch_step  # numba: imported where an episode runs

        self._step_rows = batch_step
        self.scenarios = scenarios
        s = scenarios[0].suite
        self.n = len(scenarios)
        self.dt = float(s.dynamics.dt_s)  # floats: the step kernel is compiled for them
        self.u_min, self.u_max = float(s.dynamics.u_min_mps2), float(s.dynamics.u_max_mps2)
        self.max_steps, self.max_height = s.max_steps, float(s.success.max_height_m)
        self.latency = s.sensors.latency_steps
        bounds = [plant_bounds(sc) for sc in scenarios]  # built together, each as ExactPlant(...)
        self.plants = ExactPlant.many([sc.plant for sc in scenarios], self.dt,
                                      **{key: [b[key] for b in bounds] for key in bounds[0]})
        self._jerk_dt2 = np.array([p._jerk_dt2 for p in self.plants])
        self._b = np.array([sc.plant.thrust_gain for sc in scenarios])
        self._g = np.array([sc.plant.g_mps2 for sc in scenarios])
        self._cz = np.array([sc.plant.c_z for sc in scenarios])
        self._cv = np.array([sc.plant.c_v for sc in scenarios])
        self._phi = np.array([p.phi for p in self.plants])   # (N, n, n)
        self._gam = np.array([p.gamma for p in self.plants])  # (N, n, 2)
        self._u0 = np.array([sc.nominal.hover_thrust(0.0) for sc in scenarios])
        try:  # all decks at once (rows bit-identical to deck_block's); else one deck at a time
            self._decks: DeckBatch | None = DeckBatch([sc.deck for sc in scenarios], self.dt)
        except ValueError:
            self._decks = None

    # -- state ---------------------------------------------------------------------------
    def reset(self) -> BatchObservation:
        """Start every episode at its initial state (all N rows active).

        Returns:
            The observation at t = 0, one row per episode.
        """
        self.k, self.t = 0, 0.0
        self.ids = np.arange(self.n)
        self._rc: dict | None = None
        self.x = np.ascontiguousarray(np.array([initial_state(sc) for sc in self.scenarios], dtype=float).T)  # (n, N)
        self.touchdown: list[Touchdown | None] = [None] * self.n
        self.reason: list[str | None] = [None] * self.n
        self.steps = np.zeros(self.n, dtype=int)
        self.effort_sq = np.zeros(self.n)
        self.saturated = np.zeros(self.n, dtype=int)
        self.final: dict[int, tuple[float, float]] = {}
        self.last_done_ids = np.zeros(0, dtype=int)
        self._load_deck_block(0)
        self.zw = self._zblk[:, 0].copy()
        self.aw = self._ablk[:, 0].copy()
        self.h = self.x[0] - self.zw
        self._hist = [(self.x[0].copy(), self.x[1].copy(), self.h.copy())]
        return self._observe()

    @property
    def active(self) -> int:
        """Number of episodes still running."""
        return int(self.ids.size)

    def _load_deck_block(self, b: int) -> None:
        """The deck and the sensor noise of the active episodes over steps [b, b + 1) x DECK_BLOCK."""
        self._nblk = np.stack([self.scenarios[i].sensor_noise.block(b * DECK_BLOCK, DECK_BLOCK) for i in self.ids])
        if self._decks is not None:  # deck_block's t0, evaluated the same way
            z, a = self._decks.on_grid(self.ids, b * DECK_BLOCK * self.dt, DECK_BLOCK)
            self._zblk, self._ablk = np.ascontiguousarray(z), np.ascontiguousarray(a)  # one layout for the kernel
            return
        blocks = [deck_block(self.scenarios[i].deck, b, self.dt) for i in self.ids]
        self._zblk = np.array([z for z, _, _ in blocks]).reshape(len(blocks), DECK_BLOCK)
        self._ablk = np.array([a for _, _, a in blocks]).reshape(len(blocks), DECK_BLOCK)

    def _observe(self) -> BatchObservation:
        z, vz, h = self._hist[max(len(self._hist) - 1 - self.latency, 0)]
        n = self._nblk[:, self.k % DECK_BLOCK]  # the block of step k (k < max_steps here)
        return BatchObservation(t_s=self.t, index=self.ids.copy(), height_m=h + n[:, 0],
                                altitude_m=z + n[:, 1], velocity_mps=vz + n[:, 2], step=self.k)

    def true_height(self) -> np.ndarray:
        """True relative height (m) of the active episodes, shape (active,), rows as in the
        last observation."""
        return self.h

    # -- stepping -------------------------------------------------------------------------
    def step(self, u_cmd: np.ndarray) -> BatchObservation | None:
        """Advance every active episode with its command (rows as in the last observation).

        Args:
            u_cmd: Commanded thrust acceleration (m/s^2), shape (active,); it is clipped to
                the suite's thrust limits.

        Returns:
            The observation of the episodes still running after this step, or None when
            every episode has ended (landed, out of bounds or timed out).

        Raises:
            ValueError: ``u_cmd`` does not have shape (active,).
        """
        rc = self._rows_cache()
        t0, k1 = self.t, self.k + 1
        t1 = k1 * self.dt
        if k1 % DECK_BLOCK == 0:
            self._load_deck_block(k1 // DECK_BLOCK)
        m = self.ids.size
        u = np.ascontiguousarray(u_cmd, dtype=float)
        if u.shape != (m,):
            raise ValueError(f"step needs one command per active episode, shape ({m},), got {u.shape}")
        xn, zw1, aw1, h = np.empty_like(self.x), np.empty(m), np.empty(m), np.empty(m)
        search, outside = np.empty(m, dtype=bool), np.empty(m, dtype=bool)
        self._step_rows(self.x, u, self.u_min, self.u_max, rc["phi"], rc["gam"], rc["u0"], rc["b"], rc["g"], rc["cv"],
                        rc["cz"], rc["jerk_dt2"], self.dt, self.zw, self.aw, self._zblk, self._ablk, k1 % DECK_BLOCK,
                        self.max_height, self.ids, self.effort_sq, self.saturated, xn, zw1, aw1, h, search, outside)
        landed = np.zeros(m, dtype=bool)
        rows = np.flatnonzero(search)
        if rows.size:  # the touchdown search needs the clipped command and the start's height
            u = np.minimum(np.maximum(u, self.u_min), self.u_max)  # as batch_step clips
            h0 = self.x[0] - self.zw
        for r in rows:
            e = int(self.ids[r])
            xe = [float(c[r]) for c in self.x]
            tau = self.plants[e].locate(xe, float(u[r]), t0, self.scenarios[e].deck, float(h0[r]))
            if tau is not None:
                xs = self.plants[e].state_at(xe, float(u[r]), tau)
                zc, vc = self.scenarios[e].deck.state(t0 + tau)
                self.touchdown[e] = Touchdown(t_s=t0 + tau, relative_velocity_mps=float(xs[1]) - vc,
                                              uav_velocity_mps=float(xs[1]), deck_velocity_mps=vc,
                                              deck_position_m=zc)
                landed[r] = True
        self.k, self.t = k1, t1
        self.x, self.zw, self.aw, self.h = xn, zw1, aw1, h
        self.steps[self.ids] = k1
        oob = ~landed & outside
        timeout = ~landed & ~oob & (k1 >= self.max_steps)
        for mask, why in ((landed, "landed"), (oob, "out_of_bounds"), (timeout, "timeout")):
            for r in np.flatnonzero(mask):
                self.reason[int(self.ids[r])] = why
        self._hist.append((xn[0], xn[1], h))  # fresh arrays, never written in place
        self._hist = self._hist[-(self.latency + 1):]
        done = landed | oob | timeout
        self.last_done_ids = self.ids[done]
        if done.any():
            for r in np.flatnonzero(done):
                self.final[int(self.ids[r])] = (float(xn[0][r]), float(self.h[r]))
            self._keep(~done)
        return self._observe() if self.ids.size else None

    def _rows_cache(self) -> dict:
        """The active rows' constants (Phi and Gamma, guard terms), gathered once per active
        set instead of every step."""
        rc = self._rc
        if rc is None:
            i = self.ids
            rc = self._rc = {"phi": self._phi[i], "gam": self._gam[i], "u0": self._u0[i], "b": self._b[i],
                             "g": self._g[i], "cv": self._cv[i], "cz": self._cz[i], "jerk_dt2": self._jerk_dt2[i]}
        return rc

    def drop(self, rows: np.ndarray) -> None:
        """Remove rows (positions in the current active order) from the active set.

        Args:
            rows: Integer positions of the rows to remove, in the current active order.
        """
        for r in rows:
            self.final[int(self.ids[r])] = (float(self.x[0][r]), float(self.h[r]))
        keep = np.ones(self.ids.size, dtype=bool)
        keep[rows] = False
        self._keep(keep)

    def _keep(self, keep: np.ndarray) -> None:
        self.ids = self.ids[keep]
        self._rc = None
        self.x = np.ascontiguousarray(self.x[:, keep])
        self.zw, self.aw, self.h = self.zw[keep], self.aw[keep], self.h[keep]
        self._zblk, self._ablk, self._nblk = self._zblk[keep], self._ablk[keep], self._nblk[keep]
        self._hist = [tuple(a[keep] for a in entry) for entry in self._hist]


def run_batch(scenarios: list[Scenario], controller: Any, *, controller_id: str,
              controller_factory, record_trajectory: list[bool] | None = None,
              shadow: Any | None = None) -> list[EpisodeResult]:
    """Run ``controller`` (with ``act_batch``) on ``scenarios`` at once.

    Every row of a batched controller comes from ``act_batch``, never from ``act``: a batch
    that raises or overruns is re-run one scenario at a time (batches of one, with fresh
    controllers), and a scenario that still fails is that episode's failure. With
    row-independent ``act_batch`` arithmetic the rows therefore never depend on how episodes
    were grouped -- worker count, backend, resume or retry. ``controller_factory()`` builds
    the fresh instances; ``shadow`` is the instance that measures per-decision latency (keep
    one per process, so it is warm as in one-episode runs; default: a fresh one).

    Args:
        scenarios: The scenarios to run (at least one), all of one suite.
        controller: Controller instance with ``reset_batch`` and ``act_batch``.
        controller_id: Name written in every result's ``controller`` column.
        controller_factory: Zero-argument callable that builds a fresh controller.
        record_trajectory: Per scenario, whether to record its trajectory; default: none.
        shadow: Controller instance whose ``act()`` calls are timed for the per-decision
            latency columns; default: ``controller_factory()``.

    Returns:
        One :class:`~dockbench.episode.EpisodeResult` per scenario, in the order of
        ``scenarios``; a controller fault is recorded in its episode's result
        (``controller_error``, ``wall_timeout`` or ``nonfinite_action``), not raised.

    Raises:
        KeyboardInterrupt: Ctrl-C or SIGTERM stops the run.
    """
    record = record_trajectory or [False] * len(scenarios)
    limit = scenarios[0].suite.success.wall_time_limit_s * len(scenarios)
    start = time.perf_counter()
    try:
        with WallClock(limit):
            rows, times_ns = _run_batch(scenarios, controller, controller_id,
                                        shadow if shadow is not None else controller_factory(), record)
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM: the run stops
        raise
    except CONTROLLER_FAULTS as exc:  # a batch fault: isolate it scenario by scenario
        if len(scenarios) > 1:
            return [row for sc, rec in zip(scenarios, record)
                    for row in _alone(sc, rec, controller_id, controller_factory, shadow)]
        sc = scenarios[0]
        res = EpisodeResult(controller=controller_id, condition=sc.key.condition, scenario=sc.key.index,
                            split=sc.key.split)
        res.failure_reason = "wall_timeout" if isinstance(exc, EpisodeTimeoutError) else "controller_error"
        res.error = str(exc) if isinstance(exc, EpisodeTimeoutError) else _describe(exc)
        res.wall_time_s = time.perf_counter() - start
        return [res]
    share = (time.perf_counter() - start) / len(scenarios)
    timing = EpisodeResult(controller_id, "", 0)
    set_timing(timing, times_ns)
    for res in rows:
        res.inference_us_p50, res.inference_us_p99 = timing.inference_us_p50, timing.inference_us_p99
        res.inference_us_max, res.inference_us_mean = timing.inference_us_max, timing.inference_us_mean
        res.wall_time_s = share
    rows[0].decision_us = timing.decision_us  # the episode the shadow followed owns the samples
    return rows


def _alone(sc: Scenario, record: bool, controller_id: str, controller_factory, shadow) -> list[EpisodeResult]:
    """One scenario of a failed batch, in a batch of one with a fresh controller (whose
    building failing now is that episode's failure)."""
    try:
        fresh = controller_factory()
    except KeyboardInterrupt:
        raise
    except CONTROLLER_FAULTS as exc:
        res = EpisodeResult(controller=controller_id, condition=sc.key.condition, scenario=sc.key.index,
                            split=sc.key.split, failure_reason="controller_error",
                            error=f"building the controller failed: {_describe(exc)}")
        return [res]
    return run_batch([sc], fresh, controller_id=controller_id, controller_factory=controller_factory,
                     record_trajectory=[record], shadow=shadow)


class _NotNumbers(TypeError):
    """``act_batch()`` returned no array of numbers (its message is the episode's error)."""


def _describe(exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}"
    return text if len(text) <= 300 else text[:297] + "..."


def _run_batch(scenarios, controller, controller_id, shadow, record):
    """The batch's rows and the shadow's timings. A batch of one contains a controller fault
    in its row (``controller_error``/``wall_timeout`` with the steps, effort and timings so
    far, as ``run_episode`` records them); a bigger batch lets it propagate to be split."""
    sim = BatchLandingSim(scenarios)
    specs = [sc.episode_spec() for sc in scenarios]
    controller.reset_batch(specs)
    try:
        shadow.reset(specs[0])
    except KeyboardInterrupt:
        raise
    except CONTROLLER_FAULTS:  # it only measures time
        shadow = None
    times_ns: list[int] = []
    errors: dict[int, tuple[str, str]] = {}
    trajs = {i: {"t": [], "z": [], "deck": [], "h": [], "u": []} for i, r in enumerate(record) if r}
    obs = sim.reset()
    if len(scenarios) > 1:
        _loop(sim, obs, controller, shadow, times_ns, errors, trajs, record)
    else:
        try:
            _loop(sim, obs, controller, shadow, times_ns, errors, trajs, record)
        except EpisodeTimeoutError as exc:
            errors[0] = ("wall_timeout", str(exc))
        except KeyboardInterrupt:
            raise
        except CONTROLLER_FAULTS as exc:  # any other controller fault fails only its episode
            errors[0] = ("controller_error", str(exc) if isinstance(exc, _NotNumbers) else _describe(exc))
        if sim.active:  # the fault's episode ends where it stood
            sim.drop(np.arange(sim.active))
            _close(sim, trajs, [0])
    out = []
    for e, sc in enumerate(scenarios):
        res = EpisodeResult(controller=controller_id, condition=sc.key.condition, scenario=sc.key.index,
                            split=sc.key.split)
        if e in errors:
            res.failure_reason, res.error = errors[e]
        finish_result(res, steps=int(sim.steps[e]), effort_sq=float(sim.effort_sq[e]),
                      saturated=int(sim.saturated[e]), touchdown=sim.touchdown[e], end_reason=sim.reason[e],
                      impact_limit_mps=sc.suite.success.impact_velocity_max_mps)
        res.trajectory = trajs.get(e)
        out.append(res)
    return out, times_ns


def _loop(sim, obs, controller, shadow, times_ns, errors, trajs, record) -> None:
    """Step the batch until every episode has ended."""
    recorded = np.array(record, dtype=bool)
    clock = time.perf_counter_ns
    while obs is not None:
        if shadow is not None and obs.index[0] == 0:  # the shadow follows episode 0 while it runs
            o = obs.row(0)
            t0 = clock()
            try:
                shadow.act(o)
            except KeyboardInterrupt:
                raise
            except CONTROLLER_FAULTS:  # it only measures time
                shadow = None
            else:
                times_ns.append(clock() - t0)
        u = np.asarray(controller.act_batch(obs))
        if u.dtype.kind not in "iuf":  # numpy would take "9.81", True and None for numbers
            raise _NotNumbers(not_a_thrust("act_batch()", u, obs.t_s))
        u = u.astype(float, copy=False).reshape(-1)
        if u.shape != (obs.index.size,):
            raise ValueError(f"act_batch returned shape {u.shape}, expected ({obs.index.size},)")
        bad = ~np.isfinite(u)
        if bad.any():
            for r in np.flatnonzero(bad):
                e = int(obs.index[r])
                errors[e] = ("nonfinite_action", f"act() returned {float(u[r])!r} at t = {obs.t_s:.2f} s")
            sim.drop(np.flatnonzero(bad))
            _close(sim, trajs, obs.index[bad])
            u = u[~bad]
            if sim.active == 0:
                break
            obs = BatchObservation(obs.t_s, obs.index[~bad], obs.height_m[~bad], obs.altitude_m[~bad],
                                   obs.velocity_mps[~bad], obs.step)
        for r in (np.flatnonzero(recorded[obs.index]) if trajs else ()):
            e = int(obs.index[r])
            if e in trajs:
                tr = trajs[e]
                z, h = float(sim.x[0][r]), float(sim.h[r])
                tr["t"].append(sim.t)
                tr["z"].append(z)
                tr["deck"].append(z - h)
                tr["h"].append(h)
                tr["u"].append(min(max(float(u[r]), sim.u_min), sim.u_max))
        obs = sim.step(u)
        _close(sim, trajs, sim.last_done_ids)


def _close(sim: BatchLandingSim, trajs: dict[int, dict], ended) -> None:
    """Append the final sample of recorded episodes that just ended (as run_episode does)."""
    for e in ended:
        tr = trajs.get(int(e))
        if tr is None:
            continue
        z, h = sim.final[int(e)]
        tr["t"].append(sim.t)
        tr["z"].append(z)
        tr["deck"].append(z - h)
        tr["h"].append(h)
        tr["u"].append(math.nan)
