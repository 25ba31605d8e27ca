"""A synthetic run directory: real suite, manifest, scenarios and store, made-up episode outcomes.

Owns: :func:`make_synthetic_run`, which writes in seconds a run directory of any size
(``offshore``: 4 sea states x 50 episodes x 10 controllers) for the reports' tests and speed
benchmark, and for previewing a report without running controllers. The scenarios and deck
motions are the suite's own; the episode outcomes are drawn from a simple per-controller
model (skill, speed, failure rate), so the numbers mean nothing about any real controller.
Does not own: anything a real run does (``dockbench.benchmark``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["SyntheticController", "make_synthetic_run", "OFFSHORE_LIKE"]


@dataclass(frozen=True)
class SyntheticController:
    """Outcome model of one made-up controller."""

    id: str
    impact_scale_mps: float = 0.3
    """Median impact velocity in a 1 m sea; grows with sqrt(Hs)."""
    time_to_land_s: float = 6.0
    timeout_share: float = 0.02
    privileged: bool = False
    kind: str = "user"
    inference_us: float = 5.0
    config: dict[str, Any] = field(default_factory=dict)


OFFSHORE_LIKE = (
    SyntheticController("pid", 0.32, 5.5, 0.01, kind="baseline", inference_us=2.8),
    SyntheticController("lqr", 0.28, 5.0, 0.01, kind="baseline", inference_us=3.5),
    SyntheticController("mpc", 0.22, 6.0, 0.0, kind="baseline", inference_us=120.0),
    SyntheticController("kf-lqr", 0.20, 5.2, 0.0, kind="baseline", inference_us=18.0),
    SyntheticController("kf-mpc", 0.15, 6.2, 0.0, kind="baseline", inference_us=140.0),
    SyntheticController("oracle-mpc", 0.08, 5.8, 0.0, privileged=True, kind="oracle", inference_us=2500.0),
    SyntheticController("dqn", 0.40, 4.0, 0.05, kind="agent", inference_us=6.0),
    SyntheticController("double-dqn", 0.36, 4.2, 0.04, kind="agent", inference_us=6.0),
    SyntheticController("dueling-dqn", 0.34, 4.4, 0.04, kind="agent", inference_us=7.0),
    SyntheticController("ppo", 0.25, 5.0, 0.02, kind="agent", inference_us=8.0),
)
"""Ten controllers shaped like the built-in ones (baselines, the privileged oracle, agents)."""


def _curves(rng: np.random.Generator, n: int = 60) -> dict[str, list[float]]:
    steps = np.linspace(5e3, 3e5, n)
    prog = 1 - np.exp(-steps / 8e4)
    return {"episode": [int(s // 300) for s in steps], "timesteps": [int(s) for s in steps],
            "return_mean": [round(float(-20 + 35 * p + rng.normal(0, 1.5)), 3) for p in prog],
            "success_rate": [round(float(np.clip(0.9 * p + rng.normal(0, 0.04), 0, 1)), 3) for p in prog]}


def _episode(c: SyntheticController, cond: Any, key: Any, rng: np.random.Generator,
             limit: float, time_limit: float) -> dict[str, Any]:
    landed = rng.random() >= c.timeout_share
    v = c.impact_scale_mps * math.sqrt(max(cond.hs_m, 0.05)) * float(rng.lognormal(0.0, 0.35))
    t = max(0.8, c.time_to_land_s * float(rng.lognormal(0.0, 0.15)))
    p50 = c.inference_us * float(rng.lognormal(0.0, 0.05))
    row = {"controller": c.id, "condition": key.condition, "scenario": key.index, "split": key.split,
           "landed": landed, "success": landed and v <= limit,
           "failure_reason": None if landed and v <= limit else ("hard_impact" if landed else "timeout"),
           "time_to_land_s": t if landed else None, "impact_velocity_mps": v if landed else None,
           "relative_velocity_mps": -v if landed else None,
           "uav_velocity_mps": -0.6 * v if landed else None, "deck_velocity_mps": 0.4 * v if landed else None,
           "deck_position_m": 0.0 if landed else None, "control_effort_mps2": float(rng.uniform(0.5, 3)),
           "saturation_share": 0.0, "steps": int((t if landed else time_limit) / 0.05), "solver_fallbacks": 0,
           "error": None, "inference_us_p50": p50, "inference_us_p99": 1.8 * p50,
           "inference_us_max": 6 * p50, "inference_us_mean": 1.1 * p50, "wall_time_s": 0.01}
    return row


def _trajectory(sc: Any, row: dict[str, Any], dt: float) -> dict[str, list[float]]:
    t_end = row["time_to_land_s"] or sc.suite.success.time_limit_s
    t = np.arange(0.0, t_end, dt)
    t = np.append(t, t_end)
    deck = sc.deck.position(t)
    h0 = sc.h0_m
    h = h0 * (1 - (t / t_end) ** 1.5) if row["landed"] else h0 * np.exp(-t / t_end) + 0.3
    z = deck + h
    u = 9.81 + 0.5 * np.sin(t) - 0.3 * (t / t_end)
    u[-1] = math.nan
    return {"t": t.tolist(), "z": z.tolist(), "deck": deck.tolist(), "h": h.tolist(),
            "u": [None if not math.isfinite(x) else float(x) for x in u]}


def make_synthetic_run(out: str | Path, *, suite: str = "offshore",
                       controllers: tuple[SyntheticController, ...] = OFFSHORE_LIKE,
                       episodes: int | None = None, seed: int | None = None, trajectories: int = 3,
                       suite_overrides: dict[str, dict[str, Any]] | None = None,
                       command: str | None = None, outcome_seed: int = 0, summary: bool = True) -> Path:
    """Write manifest.json, results.sqlite and summary.json of a made-up run into ``out``.

    ``suite_overrides`` patches the resolved suite dict after loading (e.g. a hostile name
    for escaping tests: ``{"suite": {"name": "<b>x</b>"}}``). ``summary=False`` skips
    summary.json (the reports rebuild it from the store; ``compare`` does not need it).
    """
    from dockbench.rundir import make_manifest, write_json
    from dockbench.scenarios import make_scenario, scenario_keys
    from dockbench.store import ResultStore
    from dockbench.suites import load_suite, suite_to_dict
    from dockbench.summary import build_summary

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    s = load_suite(suite).with_overrides(seed=seed, episodes=episodes)
    suite_dict = suite_to_dict(s)
    for sec, vals in (suite_overrides or {}).items():
        if isinstance(vals, dict) and isinstance(suite_dict.get(sec), dict):
            suite_dict[sec].update(vals)
        else:
            suite_dict[sec] = vals
    rng = np.random.default_rng(outcome_seed)
    ctrl_dicts = []
    for c in controllers:
        cfg = dict(c.config)
        if c.kind == "agent" and not cfg:
            cfg = {"training": {"curves": _curves(rng)}}
        ctrl_dicts.append({"id": c.id, "target": f"synthetic:{c.id}", "options": {}, "privileged": c.privileged,
                           "kind": c.kind, "summary": f"synthetic {c.kind}", "config": cfg})
    manifest = make_manifest(suite_dict=suite_dict, controllers=ctrl_dicts, workers=0, backend="synthetic",
                             argv=(command or f"synthetic --suite {suite}").split())
    write_json(out / "manifest.json", manifest)
    limit, time_limit = s.success.impact_velocity_max_mps, s.success.time_limit_s
    conds = {c.name: c for c in s.conditions}
    with ResultStore(out / "results.sqlite", create=True) as store:
        keys = scenario_keys(s)
        scen = {(k.condition, k.index): make_scenario(s, k.condition, k.index) for k in keys}
        store.add_scenarios([scen[(k.condition, k.index)].facts() for k in keys])
        for k in keys:
            for c in controllers:
                row = _episode(c, conds[k.condition], k, rng, limit, time_limit)
                traj = (_trajectory(scen[(k.condition, k.index)], row, s.dynamics.dt_s)
                        if k.index < trajectories else None)
                store.add_episode(row, traj)
        if summary:
            write_json(out / "summary.json", build_summary(store, manifest))
    return out
