"""Forecast skill of KalmanDeckPredictor against persistence and constant-velocity forecasts.

For each sea state of a suite, a UAV hovers 5 m above mean sea level over the scenario's
deck record; the sensors are the suite's (noise sigmas, latency). At checkpoints t0 (after
``--warmup-s`` of data) each method forecasts the deck heave at t0 + 1, 2 and 5 s:

* ``kalman``: KalmanDeckPredictor, the default oscillator bank (what kf-lqr/kf-mpc use);
* ``persistence``: the last deck measurement y_z - y_h, held;
* ``const-vel``: the same joint filter with the kinematic deck (constant velocity, white
  acceleration -- what lqr/mpc estimate with), extrapolated linearly.

Printed: RMSE / deck sigma (nRMSE; 1.0 = no better than forecasting the mean) at each
horizon, and the RMSE of the deck-rate estimate *now* (m/s), which is what sets a landing's
impact-velocity error. ``--compare-banks`` evaluates alternative oscillator banks instead
(on the training split; how the default was chosen).

    python benchmarks/deck_prediction.py                     # offshore, eval split
    python benchmarks/deck_prediction.py --compare-banks --split train
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from dockbench.baselines.kalman import KalmanDeckPredictor
from dockbench.controller import Observation
from dockbench.scenarios import make_scenario
from dockbench.suites import load_suite

HORIZONS_S = (1.0, 2.0, 5.0)


def _track(predictor: KalmanDeckPredictor | None, sc, checkpoints_s, z_uav=5.0):
    """Feed the hovering UAV's measurements; return per checkpoint (forecasts, rate now)."""
    spec = sc.episode_spec()
    dt, lat = spec.dt_s, spec.latency_steps
    n_steps = int(round(max(checkpoints_s) / dt)) + 1
    t = np.arange(n_steps) * dt
    zw = sc.deck.position(t)
    noise = sc.noise  # the scenario's own sensor-noise sequence (checkpoints < time limit)
    u0 = spec.plant.hover_thrust(0.0)
    steps = {int(round(c / dt)): c for c in checkpoints_s}
    out = {}
    if predictor is not None:
        predictor.reset(spec)
    for k in range(n_steps):
        m = max(k - lat, 0)
        obs = Observation(t_s=k * dt, height_m=z_uav - zw[m] + noise[k, 0],
                          altitude_m=z_uav + noise[k, 1], velocity_mps=noise[k, 2], step=k)
        if predictor is not None:
            predictor.update(obs)
            predictor.record(u0)
        if k in steps:
            if predictor is None:  # persistence: the last measured deck height, held
                out[steps[k]] = (np.full(len(HORIZONS_S), obs.altitude_m - obs.height_m), np.nan)
            else:
                fc = predictor.forecast(int(round(max(HORIZONS_S) / dt)))
                idx = [int(round(h / dt)) for h in HORIZONS_S]
                out[steps[k]] = (fc.position_m[idx], fc.velocity_mps[0])
    return out


def skill(method: str, suite, cond: str, *, split: str, episodes: int, checkpoints_s, bank=None):
    """(nRMSE per horizon, rate-nowcast RMSE) of one method on one condition."""
    if method == "kalman":
        pred = KalmanDeckPredictor(**(bank or {}))
    elif method == "const-vel":
        pred = KalmanDeckPredictor(deck_model="constant-velocity", deck_accel_noise=1.0)
    else:
        pred = None
    err, rate_err, var = [], [], []
    for i in range(episodes):
        sc = make_scenario(suite, cond, i, split)
        for t0, (fc, rate) in _track(pred, sc, checkpoints_s).items():
            truth = sc.deck.position(t0 + np.array(HORIZONS_S))
            err.append(fc - truth)
            rate_err.append(rate - sc.deck.velocity(t0))
        var.append(np.var(sc.deck.position(np.arange(0.0, 120.0, 0.05))))
    sigma = float(np.sqrt(np.mean(var)))
    rmse = np.sqrt(np.mean(np.square(err), axis=0)) / sigma
    return rmse, float(np.sqrt(np.nanmean(np.square(rate_err)))) if method != "persistence" else float("nan")


def lmmse_bound(cond, suite, t0_s: float, sigma_m: float) -> tuple[np.ndarray, float]:
    """Linear-MMSE errors (heave at t0 + horizons, rate at t0) from t0 of noisy heave samples.

    The ceiling for any linear predictor -- a Kalman filter included -- that knows the exact
    autocovariance R(tau) = integral S(f) cos(2 pi f tau) df of the records' band and sees
    the deck with the altimeter's noise only (the UAV's own height taken as known).
    """
    from dockbench.waves import jonswap_spectrum

    w_cfg, dt, lat = suite.waves, suite.dynamics.dt_s, suite.sensors.latency_steps
    fp = 1.0 / cond.tp_s
    f = np.linspace(w_cfg.f_min_factor * fp, w_cfg.f_max_factor * fp, 2000)
    s = jonswap_spectrum(f, cond.hs_m, cond.tp_s, cond.gamma) * (f[1] - f[0])
    om = 2 * np.pi * f
    from scipy.linalg import toeplitz

    tm = -(lat + np.arange(int(round(t0_s / dt)) - lat + 1)) * dt  # sample times, now = 0
    acov = np.cos(np.outer(np.arange(tm.size) * dt, om)) @ s  # R(k dt): samples are dt apart
    c = toeplitz(acov) + sigma_m**2 * np.eye(tm.size)
    out = []
    for tau in HORIZONS_S:
        r = np.cos(om * (tau - tm[:, None])) @ s
        out.append(s.sum() - r @ np.linalg.solve(c, r))
    r_v = (om * np.sin(om * tm[:, None])) @ s  # cov(z'(0), z(t_m))
    rate_var = (om**2) @ s - r_v @ np.linalg.solve(c, r_v)
    return np.sqrt(np.array(out) / s.sum()), float(np.sqrt(rate_var))


BANKS = {
    "prototype: 4 osc (0.7,1,1.5,2.2), z 0.2, equal": dict(ratios=(0.7, 1.0, 1.5, 2.2), damping=0.2, weights="equal"),
    "4 osc (0.7,1,1.5,2.2), z 0.1, band": dict(ratios=(0.7, 1.0, 1.5, 2.2), damping=0.1, weights="band"),
    "8 osc 0.7-4 log, z 0.02, fit": dict(ratios=tuple(np.geomspace(0.7, 4.0, 8)), damping=0.02),
    "default: 12 osc 0.7-4 log, z 0.013, fit": {},
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", default="offshore")
    ap.add_argument("--split", default="eval", choices=("eval", "train"))
    ap.add_argument("--episodes", type=int, default=30, help="deck records per condition")
    ap.add_argument("--warmup-s", type=float, default=5.0,
                    help="first checkpoint (5 s: what a landing from 3 m has seen)")
    ap.add_argument("--compare-banks", action="store_true")
    args = ap.parse_args(argv)
    suite = load_suite(args.suite)
    checkpoints = (args.warmup_s, args.warmup_s + 7.0, args.warmup_s + 14.0)
    print(f"suite {args.suite}, split {args.split}, {args.episodes} records per condition, "
          f"checkpoints at {', '.join(f'{c:g}' for c in checkpoints)} s; nRMSE = RMSE / deck sigma")
    cols = "".join(f"{f'+{h:g} s':>8}" for h in HORIZONS_S)
    print(f"{'cond':<6}{'method':<48}{cols}{'rate now [m/s]':>16}")
    t0 = time.perf_counter()
    for c in suite.conditions:
        methods = [("kalman", name, bank) for name, bank in BANKS.items()] if args.compare_banks else \
            [("kalman", "kalman (oscillator bank)", None), ("const-vel", "constant velocity", None),
             ("persistence", "persistence", None)]
        for method, label, bank in methods:
            rmse, rate = skill(method, suite, c.name, split=args.split, episodes=args.episodes,
                               checkpoints_s=checkpoints, bank=bank)
            cells = "".join(f"{x:>8.3f}" for x in rmse)
            print(f"{c.name:<6}{label:<48}{cells}{rate:>16.3f}")
        bounds = [lmmse_bound(c, suite, t, suite.sensors.height_noise_m) for t in checkpoints]
        b_rmse = np.sqrt(np.mean([b[0] ** 2 for b in bounds], axis=0))
        b_rate = float(np.sqrt(np.mean([b[1] ** 2 for b in bounds])))
        cells = "".join(f"{x:>8.3f}" for x in b_rmse)
        print(f"{c.name:<6}{'linear-MMSE bound (exact spectrum)':<48}{cells}{b_rate:>16.3f}")
    print(f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
