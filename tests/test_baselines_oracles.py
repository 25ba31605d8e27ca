"""The baselines' internals against closed forms and independent computations.

LQR and Kalman gains against scalar Riccati closed forms and SciPy's DARE; the landing QP
without active constraints against a dense least-squares solution; the nominal models
against the core's exact plant; the descent plan against the core's reference; the
oscillator bank's stationary variance; the Kalman predictor forecasting a pure sinusoid.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from dockbench.baselines import models
from dockbench.baselines.kalman import KalmanDeckPredictor
from dockbench.baselines.lqr import dlqr_gain, tracking_gain
from dockbench.baselines.observers import steady_state_gain
from dockbench.baselines.qp import OSQP_SETTINGS, LandingQP, MPCWeights
from dockbench.controller import Observation
from dockbench.dynamics import ExactPlant, PlantParams
from dockbench.reference import DescentReference, ReferenceConfig
from dockbench.scenarios import make_scenario


def _scalar_dare(a: float, b: float, q: float, r: float) -> float:
    """P of P = q + a^2 P - a^2 b^2 P^2 / (r + b^2 P), the positive root of
    b^2 P^2 + (r (1 - a^2) - q b^2) P - q r = 0."""
    c1 = r * (1.0 - a * a) - q * b * b
    return (-c1 + math.sqrt(c1 * c1 + 4.0 * b * b * q * r)) / (2.0 * b * b)


@pytest.mark.parametrize("a,b,q,r", [(1.0, 0.05, 400.0, 1.0), (0.9, 1.0, 1.0, 2.0), (1.2, 0.5, 3.0, 0.1)])
def test_scalar_dlqr_matches_closed_form(a, b, q, r):
    p = _scalar_dare(a, b, q, r)
    k_expected = a * b * p / (r + b * b * p)
    k = dlqr_gain(np.array([[a]]), np.array([[b]]), np.array([[q]]), np.array([[r]]))
    assert k[0, 0] == pytest.approx(k_expected, rel=1e-10)


def test_tracking_gain_is_the_dare_gain_of_the_exact_double_integrator():
    plant = PlantParams(mass_kg=1.0, drag_coeff=0.0)  # no drag, no lag: x+ = [[1, dt], [0, 1]] x
    dt = 0.05
    k = tracking_gain(plant, dt, 400.0, 40.0, 1.0)
    phi = np.array([[1.0, dt], [0.0, 1.0]])
    gam = np.array([[dt * dt / 2], [dt]])
    p = scipy.linalg.solve_discrete_are(phi, gam, np.diag([400.0, 40.0]), np.array([[1.0]]))
    k_ref = np.linalg.solve(1.0 + gam.T @ p @ gam, gam.T @ p @ phi)
    np.testing.assert_allclose(k, k_ref.reshape(-1), rtol=1e-9)


@pytest.mark.parametrize("q,r", [(0.01, 1.0), (1.0, 0.04), (2.0, 2.0)])
def test_steady_state_gain_matches_random_walk_closed_form(q, r):
    # x+ = x + w, y = x + v: P^2 - q P - q r = 0 for the prior covariance, K = P / (P + r)
    p = (q + math.sqrt(q * q + 4.0 * q * r)) / 2.0
    k, p_prior = steady_state_gain(np.eye(1), np.eye(1), np.array([[q]]), np.array([[r]]))
    assert p_prior[0, 0] == pytest.approx(p, rel=1e-10)
    assert k[0, 0] == pytest.approx(p / (p + r), rel=1e-10)


def test_filterpy_gain_converges_to_the_dare_gain(offshore_suite):
    spec = make_scenario(offshore_suite, "ss4", 0, "train").episode_spec()
    spec = spec.__class__(**{**spec.__dict__, "latency_steps": 0})
    pred = KalmanDeckPredictor()
    pred.reset(spec)
    for k in range(8000):  # the covariance recursion does not depend on the data
        pred.update(Observation(t_s=k * spec.dt_s, height_m=3.0, altitude_m=3.0, velocity_mps=0.0, step=k))
        pred.record(9.81)
    m = pred.model
    k_ss, _ = steady_state_gain(m.f, m.h, m.q, m.r)
    np.testing.assert_allclose(pred.kf.K, k_ss, rtol=1e-6, atol=1e-9)


def test_discrete_model_matches_the_core_exact_plant():
    plant = PlantParams(mass_kg=1.5, drag_coeff=0.15, actuator_tau_s=0.05)
    dm = models.discrete_model(plant, 0.05)
    core = ExactPlant(plant, 0.05)
    np.testing.assert_allclose(dm.phi[:3, :3], core.phi, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(dm.gamma[:3], core.gamma, rtol=1e-12, atol=1e-14)
    # the unknown acceleration d acts like thrust without lag: over one step, dt^2/2 and dt
    # (drag-corrected) -- equal to the no-lag plant's thrust column
    no_lag = ExactPlant(PlantParams(mass_kg=1.5, drag_coeff=0.15), 0.05)
    np.testing.assert_allclose(dm.phi[:2, 3], no_lag.gamma[:, 0], rtol=1e-12)


def test_oscillator_bank_carries_the_nominal_heave_variance():
    deck = models.oscillator_bank(1.88, 8.0, 3.3)
    f, _ = models.discretize(deck.a, np.zeros((deck.n, 1)), 0.05)
    q = models.van_loan(deck.a, deck.g, 0.05)
    p = scipy.linalg.solve_discrete_lyapunov(f, q)  # stationary covariance of the discrete model
    assert deck.pos @ p @ deck.pos == pytest.approx((1.88 / 4) ** 2, rel=1e-6)
    np.testing.assert_allclose(np.diag(p), np.diag(deck.p0), rtol=1e-6)


@pytest.mark.parametrize("shape", ["exponential", "braking"])
def test_plan_anchored_on_the_reference_is_the_reference(shape):
    cfg = ReferenceConfig(shape=shape, max_speed_mps=1.0)
    ref = DescentReference(3.0, cfg)
    descent = models.Descent(cfg)
    descent.start(3.0)
    taus = 0.05 * np.arange(31)
    for t in (0.0, 0.7, 2.5, ref.contact_time_s() - 0.6):
        h, v, t_zero = descent.plan(t, ref.at(t)[0], taus)
        expected = np.array([ref.at(t + s)[:2] for s in taus])
        tol = 1e-9 if shape == "exponential" else 2e-3  # braking is integrated (RK2)
        np.testing.assert_allclose(h, expected[:, 0], atol=tol)
        np.testing.assert_allclose(v, expected[:, 1], atol=tol * 10)
        if np.isfinite(t_zero):
            assert t + t_zero == pytest.approx(ref.contact_time_s(), abs=5e-3)


def _dense_lq_solution(qp: LandingQP, r0, c, h_ref, v_ref, u_ff, u_prev) -> np.ndarray:
    """Unconstrained minimiser of the QP's cost with the dynamics eliminated (normal equations)."""
    n, N, w = qp.n, qp.N, qp.w
    phi, gam = qp.phi, qp.gam_u
    # r_k = Phi^k r0 + sum_j Phi^(k-1-j) (Gamma u_j + c_j): r = S0 + Su u
    s0, su = np.zeros((N + 1, n)), np.zeros((N + 1, n, N))
    s0[0] = r0
    for k in range(N):
        s0[k + 1] = phi @ s0[k] + c[k]
        su[k + 1] = phi @ su[k]
        su[k + 1][:, k] += gam
    rows, rhs, wts = [], [], []
    for k in range(1, N + 1):
        rows += [su[k][0], su[k][1]]
        rhs += [h_ref[k - 1] - s0[k][0], v_ref[k - 1] - s0[k][1]]
        wts += [w.q_height, w.q_rate]
    for k in range(N):
        e = np.zeros(N)
        e[k] = 1.0
        rows.append(e)
        rhs.append(u_ff[k])
        wts.append(w.r_thrust)
        d = e.copy()
        if k > 0:
            d[k - 1] = -1.0
        rows.append(d)
        rhs.append(u_prev if k == 0 else 0.0)
        wts.append(w.r_slew)
    a, b, sw = np.array(rows), np.array(rhs), np.sqrt(np.array(wts))
    return np.linalg.lstsq(a * sw[:, None], b * sw, rcond=None)[0]


def test_qp_without_active_constraints_is_the_least_squares_solution():
    plant = PlantParams(mass_kg=1.5, drag_coeff=0.15, actuator_tau_s=0.05)
    N = 20
    settings = dict(OSQP_SETTINGS, eps_abs=1e-7, eps_rel=1e-7)
    qp = LandingQP(plant, 0.05, N, MPCWeights(w_terminal=100.0), (-1e3, 1e3), settings)
    qp.reset()
    taus = 0.05 * np.arange(N + 1)
    deck_pos, deck_vel = 0.3 * np.sin(0.8 * taus), 0.24 * np.cos(0.8 * taus)
    h_ref, v_ref = 5.0 - 0.4 * taus[1:], np.full(N, -0.4)  # far above the deck: floor inactive
    u_ff = np.full(N, 9.9)
    r0 = np.array([5.2, -0.1, 9.7])
    d = 0.2
    plan = qp.solve(r0, deck_pos, deck_vel, d, h_ref, v_ref, u_ff, 10.0, k_touch=N + 5, v_touch=-0.2)
    assert plan is not None
    # the same problem in deviation variables, as the QP states it (U - U0, U_a - U0)
    u0 = qp.u0
    wk = np.column_stack([deck_pos, deck_vel, np.full(N + 1, u0)])
    c = wk[:-1] @ qp.phi.T - wk[1:] + qp.gam_u * u0 + qp.gam_g + d * qp.gam_d
    ref = _dense_lq_solution(qp, r0 - np.array([0.0, 0.0, u0]), c, h_ref, v_ref, u_ff - u0, 10.0 - u0)
    np.testing.assert_allclose(plan, ref + u0, atol=1e-4)


def test_kalman_predictor_forecasts_a_pure_sinusoid(offshore_suite):
    spec = make_scenario(offshore_suite, "ss4", 0, "train").episode_spec()
    w = 2 * math.pi / spec.tp_s
    amp, dt = 0.5, spec.dt_s
    pred = KalmanDeckPredictor(ratios=(1.0,), damping=0.001)
    pred.reset(spec)
    z_uav = 4.0
    for k in range(600):  # 30 s of clean measurements (the latency is bridged by the model)
        t_m = max(k - spec.latency_steps, 0) * dt
        pred.update(Observation(t_s=k * dt, height_m=z_uav - amp * math.cos(w * t_m),
                                altitude_m=z_uav, velocity_mps=0.0, step=k))
        pred.record(spec.plant.hover_thrust(0.0))
    t_now = 599 * dt
    fc = pred.forecast(100)
    t = t_now + dt * np.arange(101)
    for steps in (20, 40, 100):  # 1, 2 and 5 s ahead
        assert fc.position_m[steps] == pytest.approx(amp * math.cos(w * t[steps]), abs=0.03 * amp)
        assert fc.velocity_mps[steps] == pytest.approx(-amp * w * math.sin(w * t[steps]), abs=0.03 * amp * w)


def test_oracle_on_osqp_lands_as_on_highs(smoke_suite):
    """OSQP at eps 1e-3 can report 'solved' with polishing failed, the applied first input
    ~1 m/s^2 off; LandingQP then refines the solve, so the oracle's episodes match those on
    HiGHS (an interior-point/simplex QP solver) to a few mm/s. Unrefined, scenario 0 landed
    at 0.118 vs 0.126 m/s."""
    from dockbench.baselines.oracle import OracleMPCController
    from dockbench.episode import run_episode

    refinements = 0
    for i in (0, 2):
        sc = make_scenario(smoke_suite, "ss5", i)
        osqp_ctrl = OracleMPCController(qp_solver="osqp")
        a = run_episode(sc, osqp_ctrl, privileged=True)
        refinements += osqp_ctrl.qp.refinements
        b = run_episode(sc, OracleMPCController(qp_solver="highs"), privileged=True)
        assert a.landed and b.landed
        assert abs(a.impact_velocity_mps - b.impact_velocity_mps) <= 2e-3, i
    assert refinements > 0  # the case this guards against does occur here


def test_an_infeasible_qrqp_result_is_not_applied(smoke_suite):
    """qrqp can report success on an iterate violating the constraints (0.27 seen): the
    oracle checks the residual and counts a fallback instead of applying it."""
    from dockbench.baselines.oracle import OracleMPCController, _violation
    from dockbench.episode import run_episode

    assert _violation(np.array([0.0, 2.0]), np.array([-1.0, -np.inf]), np.array([1.0, 1.5])) == 0.5
    assert _violation(np.array([0.5]), np.array([0.0]), np.array([1.0])) == 0.0
    res = run_episode(make_scenario(smoke_suite, "ss5", 3), OracleMPCController(qp_solver="qrqp"), privileged=True)
    assert res.solver_fallbacks > 0


def _rao_suite(offshore_suite, natural_period_s: float):
    import dataclasses

    waves = dataclasses.replace(offshore_suite.waves, rao_natural_period_s=natural_period_s, rao_damping_ratio=0.3)
    return dataclasses.replace(offshore_suite, waves=waves)


@pytest.mark.parametrize("natural_period_s", [4.0, 20.0])
def test_on_a_floating_platform_the_bank_carries_the_decks_variance(offshore_suite, natural_period_s):
    """With a heave RAO the deck is not the wave surface: near resonance (4 s) it moves more,
    above it (20 s) far less. The filters are told the RAO (EpisodeSpec.rao) and the bank's
    stationary variance is the records' -- not (Hs/4)^2."""
    suite = _rao_suite(offshore_suite, natural_period_s)
    scs = [make_scenario(suite, "ss5", i) for i in range(12)]
    spec = scs[0].episode_spec()
    assert spec.rao == (natural_period_s, 0.3)
    deck = models.oscillator_bank(spec.hs_m, spec.tp_s, spec.gamma, rao=spec.rao)
    f, _ = models.discretize(deck.a, np.zeros((deck.n, 1)), 0.05)
    p = scipy.linalg.solve_discrete_lyapunov(f, models.van_loan(deck.a, deck.g, 0.05))
    records = np.mean([sc.deck.variance_m2() for sc in scs])
    assert deck.pos @ p @ deck.pos == pytest.approx(records, rel=0.03)
    assert abs(records / (spec.hs_m / 4) ** 2 - 1) > 0.3  # the RAO matters here
    r0, r2 = models.deck_moment_ratios(spec.hs_m, spec.tp_s, spec.gamma, spec.rao)
    assert r0 == pytest.approx(records / (spec.hs_m / 4) ** 2, rel=0.03)
    t = np.arange(0.0, 120.0, 0.05)  # the heave rate's variance, over the records' own
    rate = np.mean([np.var(sc.deck.velocity(t)) for sc in scs])
    bare = [make_scenario(offshore_suite, "ss5", i).deck for i in range(12)]
    assert r2 == pytest.approx(rate / np.mean([np.var(d.velocity(t)) for d in bare]), rel=0.1)


def test_a_filter_told_the_rao_estimates_the_deck_rate_better(offshore_suite):
    """Hovering 5 m up over a platform with a 20 s heave period: the deck-rate nowcast after
    10-20 s of data, with the RAO in the model vs a model of the bare wave surface."""
    import dataclasses

    suite = _rao_suite(offshore_suite, 20.0)

    def rate_rmse(aware: bool) -> float:
        errors = []
        for i in range(8):
            sc = make_scenario(suite, "ss5", i)
            spec = sc.episode_spec() if aware else dataclasses.replace(sc.episode_spec(), rao_natural_period_s=0.0)
            pred = KalmanDeckPredictor()
            pred.reset(spec)
            dt, lat = spec.dt_s, spec.latency_steps
            zw, noise = sc.deck.position(np.arange(401) * dt), sc.noise
            for k in range(401):
                m = max(k - lat, 0)
                pred.update(Observation(t_s=k * dt, height_m=5.0 - zw[m] + noise[k, 0],
                                        altitude_m=5.0 + noise[k, 1], velocity_mps=noise[k, 2], step=k))
                pred.record(spec.plant.hover_thrust(0.0))
                if k in (200, 300, 400):
                    errors.append(pred.forecast(1).velocity_mps[0] - sc.deck.velocity(k * dt))
        return math.sqrt(np.mean(np.square(errors)))

    aware, unaware = rate_rmse(True), rate_rmse(False)
    assert aware < 0.5 * unaware, (aware, unaware)  # measured 0.018 vs 0.064 m/s


@pytest.mark.parametrize("tau,dt", [(0.05, 0.01), (0.05, 0.1), (0.05, 0.75), (0.05, 7.4), (0.01, 7.4),
                                    (0.002, 0.75), (0.002, 2.0), (0.0, 0.5)])
def test_the_oracle_plans_with_the_exact_zero_order_hold_transition(tau, dt):
    """Controls review: the plan's RK4 step damped the 50 ms actuator lag by 0.95 where the
    exact factor is 0.06 (T/K = 0.14 s) and went unstable beyond ~0.14 s. The transition is
    now e^(Z dt), held to scipy's expm; the squarings follow the longest step, so fast
    actuators and few plan intervals (a review found 3e240 with fixed squarings) stay exact."""
    import casadi as ca
    import scipy.linalg

    from dockbench.baselines.models import augmented_model
    from dockbench.baselines.oracle import _zoh_squarings, _zoh_transition
    from dockbench.dynamics import PlantParams

    plant = PlantParams(mass_kg=1.5, drag_coeff=0.1, drag_model="linear", thrust_gain=1.0, actuator_tau_s=tau)
    a_c, b_c = augmented_model(plant)
    n = a_c.shape[0] - 1
    a_m, b_m, f_col = ca.DM(a_c[:n, :n]), ca.DM(b_c[:n]), ca.DM(a_c[:n, n])
    d = 0.3
    s = _zoh_squarings(a_c[:n, :n], dt)
    phi, gu, gc = (np.array(ca.evalf(m)) for m in _zoh_transition(a_m, b_m, f_col, d, dt, s))
    z = np.zeros((n + 2, n + 2))
    z[:n, :n], z[:n, n], z[:n, n + 1] = a_c[:n, :n], b_c[:n, 0], b_c[:n, 1] + a_c[:n, n] * d
    e = scipy.linalg.expm(z * dt)
    scale = max(1.0, float(np.abs(e).max()))
    np.testing.assert_allclose(phi, e[:n, :n], rtol=0, atol=1e-11 * scale)
    np.testing.assert_allclose(gu.ravel(), e[:n, n], rtol=0, atol=1e-11 * scale)
    np.testing.assert_allclose(gc.ravel(), e[:n, n + 1], rtol=0, atol=1e-11 * scale)
