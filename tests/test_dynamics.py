"""The exact step against closed forms and against LSODA; touchdown located inside the step."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg

from dockbench.dynamics import ExactPlant, LsodaPlant, PlantParams, _expm, free_fall_height
from dockbench.scenarios import make_scenario
from dockbench.simulation import LandingSim
from dockbench.waves import DeckMotion


def test_free_fall_matches_closed_form():
    p = PlantParams(mass_kg=1.5, drag_coeff=0.15)
    plant = ExactPlant(p, 0.05)
    x = np.array([10.0, 0.3])
    for k in range(1, 41):
        x = plant.step(x, 0.0)
        t = k * 0.05
        assert x[0] == pytest.approx(free_fall_height(10.0, 0.3, t, 0.1), abs=1e-12)


def test_hover_thrust_holds_still_in_both_drag_models():
    for model in ("velocity", "paper"):
        p = PlantParams(mass_kg=1.0, drag_coeff=6.354e-4, drag_model=model, thrust_gain=0.95)
        plant = ExactPlant(p, 0.1)
        x = np.array([10.0, 0.0])
        for _ in range(100):
            x = plant.step(x, p.hover_thrust(10.0))
        assert x == pytest.approx([10.0, 0.0], abs=1e-9)


def test_actuator_lag_is_first_order():
    p = PlantParams(mass_kg=1.0, drag_coeff=0.0, actuator_tau_s=0.05)
    plant = ExactPlant(p, 0.01)
    x = p.initial_state(0.0, 0.0, 9.81)
    x = plant.step(x, 10.81)
    assert x[2] == pytest.approx(9.81 + (1 - math.exp(-0.01 / 0.05)), rel=1e-12)


def test_lsoda_step_agrees_with_exact():
    p = PlantParams(mass_kg=1.4, drag_coeff=0.2, thrust_gain=1.05, actuator_tau_s=0.05)
    ex, ls = ExactPlant(p, 0.05), LsodaPlant(p, 0.05)
    x = p.initial_state(3.0, -0.4, 9.0)
    np.testing.assert_allclose(ls.step(x, 12.0), ex.step(x, 12.0), rtol=1e-6, atol=1e-8)


def _rollout(scenario, policy):
    sim = LandingSim(scenario)
    obs = sim.reset()
    while True:
        out = sim.step(policy(obs))
        obs = out.obs
        if out.done:
            return out


def _pd(obs):
    return 9.81 - 3.0 * (obs.height_m - 0.3) - 4.0 * (obs.velocity_mps + 0.3)


@pytest.mark.parametrize("condition,index", [("ss3", 0), ("ss5", 1), ("ss5", 2)])
def test_lsoda_and_exact_give_the_same_episode(smoke_suite, condition, index):
    exact = make_scenario(smoke_suite, condition, index)
    lsoda_suite = dataclasses.replace(
        smoke_suite, dynamics=dataclasses.replace(smoke_suite.dynamics, integrator="lsoda"))
    lsoda = make_scenario(lsoda_suite, condition, index)
    a, b = _rollout(exact, _pd), _rollout(lsoda, _pd)
    assert a.reason == b.reason == "landed"
    assert a.touchdown.t_s == pytest.approx(b.touchdown.t_s, abs=1e-5)
    assert a.touchdown.relative_velocity_mps == pytest.approx(b.touchdown.relative_velocity_mps, abs=1e-5)
    assert a.height_m == pytest.approx(b.height_m, abs=1e-5)  # the state at the step's end, past touchdown


def test_touchdown_is_located_inside_the_step_to_a_millisecond(smoke_suite):
    sc = make_scenario(smoke_suite, "ss5", 3)
    out = _rollout(sc, _pd)
    td = out.touchdown
    # brute force: re-simulate the last step on a 0.1 ms grid with the exact sub-step solution
    sim = LandingSim(sc)
    obs = sim.reset()
    while True:
        x0, t0 = sim.true_state(), sim.t
        u = min(max(_pd(obs), sim.u_min), sim.u_max)
        o = sim.step(_pd(obs))
        if o.done:
            break
        obs = o.obs
    taus = np.arange(0, sim.dt + 1e-12, 1e-4)
    h = [sim.plant.state_at(x0, u, tau)[0] - sc.deck.position(t0 + tau) for tau in taus]
    first = taus[int(np.argmax(np.array(h) <= 0))]
    assert abs((t0 + first) - td.t_s) <= 1e-3
    assert td.t_s > t0 and td.t_s <= t0 + sim.dt
    x_td = sim.plant.state_at(x0, u, td.t_s - t0)
    assert x_td[0] - sc.deck.position(td.t_s) == pytest.approx(0.0, abs=1e-7)
    assert td.relative_velocity_mps == pytest.approx(x_td[1] - sc.deck.velocity(td.t_s), abs=1e-9)
    assert td.impact_velocity_mps == abs(td.relative_velocity_mps)


def test_contact_inside_a_step_is_not_missed():
    # A deck that rises through a slowly descending UAV between samples is still caught.
    deck = DeckMotion(np.array([0.5]), np.array([1.0]), np.array([math.pi]))
    p = PlantParams(mass_kg=1.0, drag_coeff=0.0)
    plant = ExactPlant(p, 0.1)
    x = np.array([-0.99, 0.0])  # hovering 1 cm above the trough z_w(0) = -1 m
    zw0, zw1 = deck.position(0.0), deck.position(0.1)
    _, tau = plant.advance(x, p.hover_thrust(), 0.0, deck, zw0, zw1)
    assert tau is not None and 0 < tau < 0.1


def test_stacked_expm_is_scipys_bit_for_bit():
    """dynamics._expm (expm's compiled steps without its per-matrix Python) must give every
    matrix of a stack exactly what scipy.linalg.expm gives it, alone and stacked: upper
    triangular plants (velocity drag, with and without lag), the paper's drag on position
    (no triangle), a lower triangular matrix, a diagonal one and one that needs scaling and
    squaring (the last two are scipy's own path), and a stack of one."""
    rng = np.random.default_rng(7)
    mats = []
    for p in [PlantParams(mass_kg=1.3, drag_coeff=0.2, actuator_tau_s=0.05), PlantParams(mass_kg=1.6, drag_coeff=0.4),
              PlantParams(mass_kg=1.5, drag_coeff=0.3, drag_model="paper", actuator_tau_s=0.03)]:
        a, b = p.continuous()
        n = a.shape[0]
        m = np.zeros((5, 5))
        m[:n, :n], m[:n, n:n + 2] = a, b
        mats.append(m * 0.05 / 8)
    mats += [np.triu(rng.normal(size=(5, 5))).T * 0.1, np.diag(rng.normal(size=5)), rng.normal(size=(5, 5)) * 3.0]
    mats += [np.triu(rng.normal(size=(5, 5))) * 0.2 for _ in range(20)]
    stack = np.array(mats)
    got = _expm(stack)
    assert np.array_equal(got, scipy.linalg.expm(stack))
    for m, e in zip(mats, got):
        assert np.array_equal(e, scipy.linalg.expm(m))
        assert np.array_equal(_expm(m[None])[0], e)
    assert np.array_equal(_expm(np.array(mats[:1])), scipy.linalg.expm(np.array(mats[:1])))


def test_plants_built_together_equal_plants_built_one_by_one():
    """ExactPlant.many (the batched core's constructor) gives every plant bit for bit: stacked
    expm/matmul must not change a single matrix entry, or batched rows would drift from the
    one-episode path's. Mixed state sizes, drag models and sub-step counts in one call."""
    params = [PlantParams(mass_kg=m, drag_coeff=k, drag_model=model, thrust_gain=1.5 / m,
                          actuator_tau_s=tau)
              for m, k, model, tau in [(1.2, 0.3, "velocity", 0.05), (1.7, 0.1, "velocity", 0.05),
                                       (1.5, 0.2, "paper", 0.0), (1.4, 0.25, "velocity", 0.0),
                                       (1.6, 0.3, "velocity", 0.004), (1.3, 0.15, "paper", 0.05)]]
    jerks = [0.0, 1.5, 2.0, 0.3, 7.0, 4.0]
    together = ExactPlant.many(params, 0.02, deck_jerk_max=jerks)
    assert len({p._k for p in together}) > 1  # the short lag needs more sub-steps
    y = np.linspace(0.3, 1.1, 5)
    for p, j, many in zip(params, jerks, together):
        one = ExactPlant(p, 0.02, deck_jerk_max=j)
        for name in ("phi", "gamma", "_powers", "_sub_z", "sub_taus"):
            assert np.array_equal(getattr(one, name), getattr(many, name)), name
        assert one._phi_rows == many._phi_rows and one._gam_rows == many._gam_rows
        assert one._jerk_dt2 == many._jerk_dt2
        assert np.array_equal(one._taylor(y[:one._n + 2]), many._taylor(y[:one._n + 2]))
    with pytest.raises(ValueError, match="one value per plant"):
        ExactPlant.many(params, 0.02, deck_jerk_max=jerks[:2])


@pytest.mark.parametrize("hs, tp, dt", [((0.3, 4.0), (5.0, 11.0), 0.05),  # offshore sea states
                                        ((0.01, 0.1), (0.6, 1.0), 0.05),  # w_max dt 1.2-2.1: ~25 terms
                                        ((0.01, 0.05), (0.3, 0.5), 0.1)],  # w_max dt > 4: summed directly
                         ids=["offshore", "short-waves", "direct-sum"])
def test_the_compiled_touchdown_search_is_scipys_brent_on_the_exact_state(hs, tp, dt):
    """ExactPlant.locate runs a compiled port of scipy's brentq on the Taylor series of the
    in-step state (and of the deck, where its waves allow); it must find the crossing the
    numpy + scipy formulation with the deck summed directly finds (to the shared 1e-9 s
    tolerance), and None where there is none, on many grazing and steep steps."""
    import math

    from scipy.optimize import brentq

    from dockbench.dynamics import ExactPlant, PlantParams
    from dockbench.waves import DeckMotion

    def reference(plant, x, u, t0, deck, h0):  # the formulation before dockbench.kernels
        y = np.concatenate([np.asarray(x, dtype=float), [float(u), 1.0]])
        h = plant._sub_z @ y - deck.position(t0 + plant.sub_taus)
        below = np.flatnonzero(h <= 0.0)
        if below.size == 0:
            return None
        j = int(below[0])
        lo = 0.0 if j == 0 else float(plant.sub_taus[j - 1])
        if (h0 if j == 0 else h[j - 1]) <= 0.0:
            return lo
        zc = plant._taylor(plant._powers[j] @ y)[:, 0][::-1]
        return brentq(lambda tau: np.polyval(zc, tau - lo) - deck.position(t0 + tau), lo,
                      float(plant.sub_taus[j]), xtol=1e-9, rtol=1e-12)

    rng = np.random.default_rng(3)
    found = 0
    for i in range(300):
        deck = DeckMotion.from_jonswap(rng.uniform(*hs), rng.uniform(*tp), duration_s=40, seed=i)
        tau = rng.uniform(0.05, 0.2) if i % 2 else 0.0
        plant = ExactPlant(PlantParams(mass_kg=1.5, drag_coeff=0.3, actuator_tau_s=tau), dt)
        t0 = rng.uniform(0.0, 30.0)
        zw, vw = deck.state(t0)
        h0 = rng.choice([rng.uniform(0.0, 0.05), rng.uniform(0.0, 0.002), 1e-12])
        x = [zw + h0, vw + rng.uniform(-2.0, 0.5)] + ([rng.uniform(7.0, 12.0)] if tau else [])
        u = rng.uniform(5.0, 15.0)
        want, got = reference(plant, x, u, t0, deck, h0), plant.locate(x, u, t0, deck, h0)
        assert (want is None) == (got is None), (i, want, got)
        if want is not None:
            found += 1
            assert math.isclose(got, want, abs_tol=2e-9), (i, want, got)
    assert found > 100


@pytest.mark.parametrize("tp, dt, path", [(5.0, 0.05, "polynomial"), (11.0, 0.05, "polynomial"),
                                          (1.0, 0.05, "polynomial"), (0.6, 0.1, "direct")])
def test_the_searchs_deck_polynomial_is_the_deck_sum_to_rounding(tp, dt, path):
    """Inside a step the search evaluates the deck as its Taylor polynomial about the step's
    start (kernels._deck_taylor): it must equal the direct sum of the components to rounding
    over the whole step, with fewer terms for longer waves; for waves too short for that
    (w_max dt > DECK_TAYLOR_MAX_PHASE) it is empty and the search sums directly."""
    from dockbench import kernels

    deck = DeckMotion.from_jonswap(2.0, tp, duration_s=60, seed=4)
    scale = float(np.abs(deck.amplitudes_m).sum())
    for t0 in np.linspace(0.0, 55.0, 23):
        d = kernels._deck_taylor(t0, dt, deck._w, deck.phases_rad, deck.amplitudes_m)
        if path == "direct":
            assert d.size == 0
            continue
        s = np.linspace(0.0, dt, 17)
        assert np.abs(np.polyval(d[::-1], s) - deck.position(t0 + s)).max() <= 1e-14 * scale
    if path == "polynomial":
        r = deck._w.max() * dt
        assert d.size == next(m for m in range(1, 60) if r**m / math.factorial(m) <= kernels.DECK_TAYLOR_TOL)


def test_the_compiled_search_at_the_edges_of_its_bracket():
    """A step that starts on the deck touches down at 0; and where the grid's h0 says
    'above' but the search's own deck sum says 'below' at the start (a grazing start within
    rounding), the touchdown is the step's start, not the end of the first sub-step (review
    finding: 6.25 ms late)."""
    from dockbench.dynamics import ExactPlant, PlantParams
    from dockbench.kernels import locate_touchdown
    from dockbench.waves import DeckMotion

    deck = DeckMotion.from_jonswap(3.25, 9.5, duration_s=30, seed=1)
    plant = ExactPlant(PlantParams(mass_kg=1.5, drag_coeff=0.3), 0.05)
    t0 = 2.0
    zw, vw = deck.state(t0)
    falling = [zw, vw - 1.0]
    assert plant.locate(falling, 9.81, t0, deck, 0.0) == 0.0  # h0 = 0: on the deck already
    y = np.array([zw - 1e-12, vw - 1.0, 9.81, 1.0])  # below by a picometre, the grid said above
    tau = locate_touchdown(y, plant._sub_z, plant._powers, plant._taylor_matrices(), plant.sub_taus,
                           1e-15, t0, deck._w, deck.phases_rad, deck.amplitudes_m)
    assert tau == 0.0


def test_episodes_use_the_kernels_warm_compiled():
    """warm() must compile the signatures the cores and the batched filters pass (read-only
    deck arrays included), or the first touchdown or batched decision of a process compiles
    inside its episode's wall-clock budget."""
    from dockbench import kernels
    from dockbench.batch import run_batch
    from dockbench.episode import run_episode
    from dockbench.registry import build_controller, resolve_controller
    from dockbench.scenarios import make_scenarios, scenario_keys
    from dockbench.suites import load_suite

    compiled = [kernels.deck_rotation, kernels.deck_grid, kernels.locate_touchdown, kernels.ordered_affine, kernels.ordered_correct,
                kernels.fixed_gain_filter, kernels.batch_step, kernels.descent_exponential]
    kernels.warm()
    before = [len(k.signatures) for k in compiled]
    suite = load_suite("offshore")
    scs = make_scenarios(suite, scenario_keys(suite, episodes=3))
    res = run_episode(scs[1], build_controller(resolve_controller("lqr")))
    assert res.landed
    for cid in ("lqr", "kf-lqr"):  # the steady-state observer; the Kalman filter and its latency bridge
        spec = resolve_controller(cid)
        rows = run_batch(scs, build_controller(spec), controller_id=cid,
                         controller_factory=lambda spec=spec: build_controller(spec))
        assert sum(r.landed for r in rows) >= len(scs) - 2
    assert [len(k.signatures) for k in compiled] == before
