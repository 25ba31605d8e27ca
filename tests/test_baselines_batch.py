"""The batched paths of ``pid``, ``lqr`` and ``kf-lqr``: the one-episode law, row by row.

* ``run_batch`` rows equal ``run_episode`` rows (the same law; floats to 1e-6 relative,
  success, failure reason and steps exactly);
* rows are row-independent: a scenario's row is bit-identical whether it runs with eleven
  others, alone, or in another order;
* through the harness, in-process and with two workers (different groupings), the rows are
  identical;
* the hand-written vectorized Kalman filter equals filterpy's on the same measurements.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from dockbench.baselines.batched import OrderedMatrix, tree_sum
from dockbench.baselines.kalman import BatchKalmanFilter, KalmanDeckPredictor
from dockbench.batch import run_batch, supports_batch
from dockbench.episode import run_episode
from dockbench.registry import build_controller, resolve_controller
from dockbench.scenarios import make_scenario

IDS = ("pid", "lqr", "kf-lqr")
EXACT = ("controller", "condition", "scenario", "split", "success", "failure_reason", "steps", "error")


@pytest.fixture(scope="module")
def scenarios(smoke_suite):
    return [make_scenario(smoke_suite, c.name, i) for c in smoke_suite.conditions for i in range(6)]


def _factory(cid):
    spec = resolve_controller(cid)
    return lambda: build_controller(spec)


def batch_runs(cid, scenarios):
    """(one-episode rows, one batch of all, each scenario alone, reversed batch) of ``cid``."""
    make = _factory(cid)
    assert supports_batch(make(), scenarios)
    make().reset_batch([sc.episode_spec() for sc in scenarios])  # one batch, not batches of one
    single = [run_episode(sc, make(), controller_id=cid) for sc in scenarios]
    controller = make()  # one instance across batches, as the harness keeps it
    whole = run_batch(scenarios, controller, controller_id=cid, controller_factory=make)
    alone = [run_batch([sc], controller, controller_id=cid, controller_factory=make)[0] for sc in scenarios]
    rev = run_batch(scenarios[::-1], make(), controller_id=cid, controller_factory=make)[::-1]
    return single, whole, alone, rev


@pytest.fixture(scope="module")
def runs(scenarios):
    return {cid: batch_runs(cid, scenarios) for cid in IDS}


def _assert_same_law(batched, single):
    """Success, failure reason, steps (and every non-float) exactly; floats to 1e-6 relative."""
    assert len(batched) == len(single)
    for a, b in zip(batched, single):
        da, db = a.comparable(), b.comparable()
        assert da.keys() == db.keys()
        for k in da:
            if k in EXACT or not isinstance(db[k], float):
                assert da[k] == db[k], (k, da, db)
            elif math.isnan(db[k]):
                assert math.isnan(da[k]), k
            else:
                assert da[k] == pytest.approx(db[k], rel=1e-6, abs=1e-12), k


@pytest.mark.parametrize("cid", IDS)
def test_batched_rows_equal_one_episode_rows(cid, runs):
    single, whole, _, _ = runs[cid]
    assert sum(r.success for r in single) >= len(single) // 2  # the episodes mean something
    _assert_same_law(whole, single)


@pytest.mark.parametrize("cid", IDS)
def test_batched_rows_do_not_depend_on_the_other_rows(cid, runs):
    _, whole, alone, rev = runs[cid]
    rows = [r.comparable() for r in whole]
    assert rows == [r.comparable() for r in alone]
    assert rows == [r.comparable() for r in rev]


def harness_tables(suite, ids):
    """The harness's rows of ``ids`` on ``suite`` (3 episodes per condition) in-process with
    batches of 6 and with two workers and batches of 4 (different groupings), sorted."""
    from dockbench.harness import WorkItem, run_items
    from dockbench.scenarios import scenario_keys

    keys = scenario_keys(suite, episodes=3)
    specs = [resolve_controller(cid) for cid in ids]
    items = [WorkItem(c, k, k.index < 1) for c in range(len(specs)) for k in keys]
    tables = []
    for workers, batch_size in ((0, 6), (2, 4)):
        out = []
        run_items(suite, specs, items, out.append, workers=workers, batch_size=batch_size)
        assert len(out) == len(items)
        tables.append(sorted((r.comparable() for r in out),
                             key=lambda d: (d["controller"], d["condition"], d["scenario"])))
    return tables


def test_harness_rows_are_identical_in_process_and_with_two_workers(smoke_suite):
    in_process, two_workers = harness_tables(smoke_suite, IDS)
    assert in_process == two_workers
    assert {d["controller"] for d in in_process} == set(IDS)


# -- the vectorized Kalman filter ---------------------------------------------------------------
def _joint_model(suite, condition="ss5"):
    spec = make_scenario(suite, condition, 0).episode_spec()
    return KalmanDeckPredictor()._model(spec)


def _measurements(model, steps, seed):
    """A measurement sequence from the model itself (noisy sinusoidal commands)."""
    rng = np.random.default_rng(seed)
    x = np.zeros(model.n)
    x[0], x[2] = 3.0, 9.81
    chol_q = np.linalg.cholesky(model.q + 1e-15 * np.eye(model.n))
    us, ys = [], []
    for k in range(steps):
        u = 9.81 + 0.5 * math.sin(0.3 * k) + 0.1 * rng.standard_normal()
        ys.append(model.h @ x + np.sqrt(np.diag(model.r)) * rng.standard_normal(3))
        us.append(u)
        x = model.f @ x + model.b[:, 0] * u + model.b[:, 1] + chol_q @ rng.standard_normal(model.n)
    return np.array(us), np.array(ys)


def test_vectorized_kalman_filter_equals_filterpy(smoke_suite):
    model = _joint_model(smoke_suite)
    n_rows, steps = 5, 150
    seqs = [_measurements(model, steps, seed) for seed in range(n_rows)]
    x0 = np.zeros((n_rows, model.n))
    for r, (_, ys) in enumerate(seqs):
        x0[r], p0 = model.prior(ys[0], 9.81)
    bkf = BatchKalmanFilter(model.f, model.b, model.q, model.h, model.r)
    bkf.reset(x0, p0)
    filters = []
    for r in range(n_rows):
        kf = KalmanFilter(dim_x=model.n, dim_z=3, dim_u=2)
        kf.F, kf.B, kf.Q, kf.H, kf.R = model.f, model.b, model.q, model.h, model.r
        kf.x, kf.P = x0[r].reshape(-1, 1).copy(), p0.copy()
        filters.append(kf)
    worst = 0.0
    for k in range(steps):
        if k > 0:
            u = np.array([s[0][k - 1] for s in seqs])
            bkf.predict(u)
            for kf, uk in zip(filters, u):
                kf.predict(u=np.array([[uk], [1.0]]))
        bkf.update(np.array([s[1][k] for s in seqs]))
        for kf, (_, ys) in zip(filters, seqs):
            kf.update(ys[k])
        ref = np.array([kf.x[:, 0] for kf in filters])
        worst = max(worst, float(np.max(np.abs(bkf.x - ref) / (np.abs(ref) + 1e-3))))
        np.testing.assert_allclose(bkf.K, filters[0].K, rtol=1e-12, atol=0.0)
    assert worst < 1e-9
    np.testing.assert_allclose(bkf.P, filters[0].P, rtol=1e-12, atol=1e-15)


def test_vectorized_kalman_filter_rows_are_independent_and_the_memo_is_exact(smoke_suite):
    model = _joint_model(smoke_suite, "ss3")
    seqs = [_measurements(model, 60, seed) for seed in range(7)]

    def run(rows, track=None, ops="pu"):
        kf = BatchKalmanFilter(model.f, model.b, model.q, model.h, model.r, track)
        x0 = np.array([model.prior(seqs[r][1][0], 9.81)[0] for r in rows])
        kf.reset(x0, model.prior(seqs[0][1][0], 9.81)[1])
        for k in range(60):
            if "p" in ops and k > 0:
                kf.predict(np.array([seqs[r][0][k - 1] for r in rows]))
            kf.update(np.array([seqs[r][1][k] for r in rows]))
        return kf

    big = run(range(7))
    for r in (0, 3, 6):
        np.testing.assert_array_equal(run([r]).x[0], big.x[r])  # bit-identical
    again = run([2, 5], big._track)  # following the memoized gains
    np.testing.assert_array_equal(again.x, big.x[[2, 5]])
    other = run([1], big._track, ops="u")  # another call sequence leaves the track
    np.testing.assert_array_equal(other.x, run([1], ops="u").x)


def test_ordered_products_match_blas_and_ignore_the_batch_shape():
    rng = np.random.default_rng(0)
    a = rng.standard_normal((9, 11)) * (rng.random((9, 11)) < 0.4)
    x = rng.standard_normal((37, 11))
    y = OrderedMatrix(a)(x)
    np.testing.assert_allclose(y, x @ a.T, rtol=1e-12, atol=1e-14)
    for r in (0, 5, 36):
        np.testing.assert_array_equal(OrderedMatrix(a)(x[r:r + 1])[0], y[r])
    p = rng.standard_normal((4, 3, 13))
    np.testing.assert_allclose(tree_sum(p), p.sum(axis=-1), rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(tree_sum(p[2:3])[0], tree_sum(p)[2])


@pytest.mark.parametrize("steps", [0, 1, 3])
def test_compiled_filter_steps_are_the_numpy_form_bit_for_bit(steps):
    """OrderedMatrix.affine / .correct (dockbench.kernels) are the numpy formulas they
    replace, x <- A x + b0 u + b1 per step and x + K (y - H x), to the bit, for every row
    alone as in any batch: on the LQR observer's own F and H and on a random sparse A."""
    from dockbench.baselines.batched import dense_apply
    from dockbench.baselines.observers import SteadyStateObserver
    from dockbench.suites import load_suite

    rng = np.random.default_rng(steps)
    obs = SteadyStateObserver(deck_accel_noise=1.0)
    obs.reset(make_scenario(load_suite("offshore"), "ss4", 0).episode_spec())
    m = obs.model
    sparse = rng.standard_normal((5, 5)) * (rng.random((5, 5)) < 0.5)
    cases = [(m.f, np.array(m.b), m.h, np.array(obs.k)),
             (sparse, rng.standard_normal((5, 2)), rng.standard_normal((2, 5)), rng.standard_normal((5, 2)))]
    for a, b, h, k in cases:
        f, hm = OrderedMatrix(a), OrderedMatrix(h)
        x = rng.standard_normal((41, a.shape[0])) * 10.0
        u = rng.uniform(5.0, 15.0, (41, steps))
        want = x
        for s in range(steps):
            want = f(want) + b[:, 0] * u[:, s][:, None] + b[:, 1]
        got = f.affine(x, b, u)
        np.testing.assert_array_equal(got, want)
        y = rng.standard_normal((41, h.shape[0]))
        np.testing.assert_array_equal(hm.correct(x, y, k), x + dense_apply(k, y - hm(x)))
        for r in (0, 17, 40):
            np.testing.assert_array_equal(f.affine(x[r:r + 1], b, u[r:r + 1])[0], got[r])
            np.testing.assert_array_equal(hm.correct(x[r:r + 1], y[r:r + 1], k)[0], hm.correct(x, y, k)[r])


def _descent_numpy(bd, t_s, e):
    """BatchDescent.at's exponential branch as numpy wrote it before it was compiled."""
    from dockbench.reference import soft_start

    t = max(t_s, 0.0)
    cfg = bd.cfg
    vf, lam = cfg.final_speed_mps, cfg.decay_rate_1ps
    h0 = bd.h0[e]
    s, ds, big_s = soft_start(t, cfg.soft_start_s)
    s_star = bd._s_star[e]
    above = big_s <= s_star
    c = (h0 + vf / lam) * math.exp(-lam * big_s)
    return (np.where(above, c - vf / lam, -vf * (big_s - s_star)), np.where(above, -s * lam * c, -s * vf),
            np.where(above, -ds * lam * c + (s * lam) ** 2 * c, -ds * vf))


@pytest.mark.parametrize("soft_start_s", [1.0, 0.0])
def test_the_compiled_descent_reference_is_its_numpy_form_bit_for_bit(soft_start_s):
    """BatchDescent.at (exponential) runs compiled: every row must be the numpy form's to the
    bit, above and below the deck's reach, for a subset of rows in any order, a NaN start
    included; and each row is the one-episode DescentReference's."""
    from dockbench.baselines.batched import BatchDescent
    from dockbench.reference import DescentReference, ReferenceConfig

    cfg = ReferenceConfig(soft_start_s=soft_start_s)
    rng = np.random.default_rng(3)
    h0 = rng.uniform(0.0, 8.0, 40)
    h0[[3, 9]] = [0.0, np.nan]
    bd = BatchDescent(cfg, h0.size)
    bd.start(h0)
    subset = np.array([7, 2, 9, 30, 3, 11])
    for t in [-1.0, 0.0, 0.05, 1.3, 4.0, 9.5, 30.0]:
        for e in (np.arange(h0.size), subset):
            got, want = bd.at(t, e), _descent_numpy(bd, t, e)
            for g, w in zip(got, want):
                assert g.tobytes() == w.tobytes(), (t, e.size)
        for i in (0, 5, 17):
            ref = DescentReference(h0[i], cfg).at(t)
            assert [float(a[i]) for a in bd.at(t, np.arange(h0.size))] == list(ref)


@pytest.mark.parametrize("n_pred, bridge", [(0, 0), (1, 0), (1, 1), (2, 3), (0, 2)])
def test_the_compiled_filter_decision_is_its_three_numpy_steps(n_pred, bridge):
    """kernels.fixed_gain_filter (BatchSteadyStateObserver's decision): predict through
    n_pred commands, correct, store, bridge through the rest -- the numpy forms composed,
    bit for bit, for any subset and order of episodes, the others' states untouched."""
    from dockbench.baselines.batched import dense_apply
    from dockbench.kernels import fixed_gain_filter

    rng = np.random.default_rng(10 * n_pred + bridge)
    n, episodes = 6, 30
    fm, hm = OrderedMatrix(rng.standard_normal((n, n)) * (rng.random((n, n)) < 0.5)), OrderedMatrix(
        rng.standard_normal((3, n)) * (rng.random((3, n)) < 0.6))
    b, k = rng.standard_normal((n, 2)), rng.standard_normal((n, 3))
    x_all = rng.standard_normal((episodes, n))
    uh = rng.uniform(5.0, 15.0, (n_pred + bridge, episodes))
    index = rng.permutation(episodes)[:17]
    y = rng.standard_normal((index.size, 3))
    want_x = x_all.copy()
    x = x_all[index]
    for s in range(n_pred):
        x = fm(x) + b[:, 0] * uh[s, index][:, None] + b[:, 1]
    x = x + dense_apply(k, y - hm(x))
    want_x[index] = x
    for s in range(n_pred, n_pred + bridge):
        x = fm(x) + b[:, 0] * uh[s, index][:, None] + b[:, 1]
    got = fixed_gain_filter(x_all, index, y, uh, n_pred, fm.cols, fm.coef, b, hm.cols, hm.coef, k,
                            np.empty((index.size, n)))
    np.testing.assert_array_equal(got, x)
    np.testing.assert_array_equal(x_all, want_x)


@pytest.mark.parametrize("latency,tau,shape", [(0, 0.05, "exponential"), (2, 0.0, "exponential"),
                                               (3, 0.05, "braking")])
def test_other_latencies_lags_and_references(write_suite, latency, tau, shape):
    """No latency / two periods without actuator lag / a braking reference: same law."""
    from importlib.resources import files

    from dockbench.suites import load_suite

    text = (files("dockbench") / "data" / "suites" / "smoke.toml").read_text()
    for old, new in (("latency_steps = 1", f"latency_steps = {latency}"),
                     ("actuator_tau_s = 0.05", f"actuator_tau_s = {tau}"),
                     ('shape = "exponential"', f'shape = "{shape}"')):
        assert old in text
        text = text.replace(old, new)
    suite = load_suite(str(write_suite(text)))
    scs = [make_scenario(suite, c.name, i) for c in suite.conditions for i in range(2)]
    for cid in IDS:
        make = _factory(cid)
        single = [run_episode(sc, make(), controller_id=cid) for sc in scs]
        whole = run_batch(scs, make(), controller_id=cid, controller_factory=make)
        alone = [run_batch([sc], make(), controller_id=cid, controller_factory=make)[0] for sc in scs]
        assert [r.comparable() for r in whole] == [r.comparable() for r in alone]
        _assert_same_law(whole, single)
