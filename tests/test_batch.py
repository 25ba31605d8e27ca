"""The batched core gives exactly the one-episode path's rows (timing aside)."""

from __future__ import annotations

import numpy as np
import pytest

from dockbench.batch import BatchLandingSim, run_batch, supports_batch
from dockbench.episode import run_episode
from dockbench.scenarios import make_scenario
from tests.fixtures.user_controllers import BatchNaNSometimes, BatchPD, SimplePD


def _scenarios(suite, n=6):
    return [make_scenario(suite, c.name, i) for c in suite.conditions for i in range(n)]


@pytest.mark.parametrize("suite_name", ["smoke", "paper"])
def test_batch_rows_equal_single_rows(suite_name):
    from dockbench.suites import load_suite

    suite = load_suite(suite_name)
    scs = _scenarios(suite)
    record = [i % 3 == 0 for i in range(len(scs))]
    single = [run_episode(sc, BatchPD(), controller_id="pd", record_trajectory=r) for sc, r in zip(scs, record)]
    batch = run_batch(scs, BatchPD(), controller_id="pd", controller_factory=BatchPD, record_trajectory=record)
    assert [r.comparable() for r in batch] == [r.comparable() for r in single]
    for a, b in zip(batch, single):
        if b.trajectory is None:
            assert a.trajectory is None
        else:
            assert a.trajectory.keys() == b.trajectory.keys()
            for k in b.trajectory:
                np.testing.assert_array_equal(a.trajectory[k], b.trajectory[k])
    assert all(r.inference_us_p50 is not None for r in batch)


def test_nonfinite_rows_fail_only_their_episodes(smoke_suite):
    scs = _scenarios(smoke_suite, 4)
    single = [run_episode(sc, BatchNaNSometimes(), controller_id="x") for sc in scs]
    batch = run_batch(scs, BatchNaNSometimes(), controller_id="x", controller_factory=BatchNaNSometimes)
    assert [r.comparable() for r in batch] == [r.comparable() for r in single]
    reasons = {r.failure_reason for r in batch}
    assert "nonfinite_action" in reasons and len(reasons) > 1


def test_a_failing_batch_is_isolated_in_batches_of_one(smoke_suite):
    class Breaks(BatchPD):
        """act_batch raises whenever the batch holds scenario 1 of ss5."""

        def reset_batch(self, specs):
            super().reset_batch(specs)
            self.seeds = [s.seed for s in specs]

        def act_batch(self, obs):
            if obs.step == 3 and any(self.seeds[i] == BAD for i in obs.index):
                raise RuntimeError("batch bug")
            return super().act_batch(obs)

    scs = _scenarios(smoke_suite, 3)
    bad = scs[4]
    global BAD
    BAD = bad.controller_seed
    rows = run_batch(scs, Breaks(), controller_id="b", controller_factory=Breaks)
    alone = [run_batch([sc], Breaks(), controller_id="b", controller_factory=Breaks)[0] for sc in scs]
    assert [r.comparable() for r in rows] == [r.comparable() for r in alone]
    assert rows[4].failure_reason == "controller_error" and "batch bug" in rows[4].error
    assert all(r.failure_reason != "controller_error" for i, r in enumerate(rows) if i != 4)


BAD = None


def test_rows_do_not_depend_on_grouping(smoke_suite):
    scs = _scenarios(smoke_suite, 4)
    whole = run_batch(scs, BatchPD(), controller_id="pd", controller_factory=BatchPD)
    halves = (run_batch(scs[:3], BatchPD(), controller_id="pd", controller_factory=BatchPD)
              + run_batch(scs[3:], BatchPD(), controller_id="pd", controller_factory=BatchPD))
    assert [r.comparable() for r in whole] == [r.comparable() for r in halves]


def test_supports_batch(smoke_suite):
    scs = _scenarios(smoke_suite, 1)
    assert supports_batch(BatchPD(), scs) and not supports_batch(SimplePD(), scs)


def test_batch_sim_state_matches_single_sim_step_by_step(smoke_suite):
    from dockbench.simulation import LandingSim

    scs = _scenarios(smoke_suite, 3)
    bsim = BatchLandingSim(scs)
    bobs = bsim.reset()
    sims = [LandingSim(sc) for sc in scs]
    obs = [s.reset() for s in sims]
    for _ in range(40):
        u = np.full(bobs.index.size, 9.6)
        for r, e in enumerate(bobs.index):
            assert bobs.height_m[r] == obs[e].height_m and bobs.velocity_mps[r] == obs[e].velocity_mps
        bobs = bsim.step(u)
        obs = [s.step(9.6).obs for s in sims]
        if bobs is None:
            break


@pytest.mark.parametrize("workers", [0, 2])
def test_harness_uses_batches_and_gives_the_same_rows(smoke_suite, workers):
    from dockbench.harness import WorkItem, run_items
    from dockbench.registry import ControllerSpec
    from dockbench.scenarios import scenario_keys

    keys = scenario_keys(smoke_suite, episodes=5)
    specs = [ControllerSpec("pd", "tests.fixtures.user_controllers:SimplePD"),
             ControllerSpec("pd", "tests.fixtures.user_controllers:BatchPD")]
    items = [WorkItem(c, k, k.index < 2) for c in (0, 1) for k in keys]
    out = []
    BatchPD.batches = 0
    run_items(smoke_suite, specs, items, out.append, workers=workers, batch_size=10)
    assert len(out) == 2 * len(keys)
    # both specs are called "pd": every scenario's two rows (plain, batched) must be identical
    rows = sorted((r.comparable() for r in out), key=lambda d: (d["condition"], d["scenario"]))
    assert rows[::2] == rows[1::2]
    assert len({(d["condition"], d["scenario"]) for d in rows}) == len(keys)
    if workers == 0:  # in this process we can see that the batched interface was used
        assert BatchPD.batches >= 1


def test_batch_rows_equal_single_rows_when_the_decks_differ_in_size(tmp_path):
    """Few components and a short-period sea: the decks of one batch have different component
    counts, so the batch cannot use waves.DeckBatch and evaluates each deck on its own."""
    from dockbench.suites import load_suite, shipped_suites

    text = shipped_suites()["smoke"].read_text()
    text = text.replace("n_components = 200", "n_components = 20").replace("tp_s = 6.5", "tp_s = 3.0")
    (tmp_path / "mixed.toml").write_text(text)
    suite = load_suite(tmp_path / "mixed.toml")
    scs = _scenarios(suite, 3)
    assert len({sc.deck.freqs_hz.size for sc in scs}) > 1
    assert BatchLandingSim(scs)._decks is None
    single = [run_episode(sc, BatchPD(), controller_id="pd") for sc in scs]
    batch = run_batch(scs, BatchPD(), controller_id="pd", controller_factory=BatchPD)
    assert [r.comparable() for r in batch] == [r.comparable() for r in single]
    assert sum(r.landed for r in batch) >= len(batch) // 2


class _RaisesAtStep3(BatchPD):
    """act() and act_batch() both raise at step 3 on scenarios with an even controller seed."""

    def reset(self, spec):
        super().reset(spec)
        self._bad = spec.seed % 2 == 0

    def act(self, obs):
        if self._bad and obs.step == 3:
            raise RuntimeError("deliberate fault")
        return super().act(obs)

    def reset_batch(self, specs):
        super().reset_batch(specs)
        self._bads = [s.seed % 2 == 0 for s in specs]

    def act_batch(self, obs):
        if obs.step == 3 and any(self._bads[i] for i in obs.index):
            raise RuntimeError("deliberate fault")
        return super().act_batch(obs)


def test_a_controller_fault_keeps_the_episode_metrics_so_far(smoke_suite):
    """The faulty episode's row (re-run as a batch of one) is the one-episode path's row:
    controller_error with the steps, effort and saturation up to the fault, and timings."""
    scs = _scenarios(smoke_suite, 4)
    record = [True] * len(scs)
    single = [run_episode(sc, _RaisesAtStep3(), controller_id="r", record_trajectory=True) for sc in scs]
    batch = run_batch(scs, _RaisesAtStep3(), controller_id="r", controller_factory=_RaisesAtStep3,
                      record_trajectory=record)
    assert [r.comparable() for r in batch] == [r.comparable() for r in single]
    faulty = [r for r in batch if r.failure_reason == "controller_error"]
    assert faulty and len(faulty) < len(batch)
    for r in faulty:
        assert r.steps == 3 and r.control_effort_mps2 is not None and r.inference_us_p50 is not None
        assert "RuntimeError: deliberate fault" in r.error
    for a, b in zip(batch, single):
        for k in b.trajectory:
            np.testing.assert_array_equal(a.trajectory[k], b.trajectory[k])


def test_saturation_counts_steps_at_a_thrust_limit_even_when_the_controller_clips_itself(smoke_suite):
    """Review finding: saturation was 'the harness clipped the command', and every baseline
    clips its own, so saturation_share was always 0. It is the share of steps whose applied
    command is at a limit, on both paths."""
    scs = _scenarios(smoke_suite, 4)
    lo, hi = smoke_suite.dynamics.u_min_mps2, smoke_suite.dynamics.u_max_mps2
    single = [run_episode(sc, BatchPD(), controller_id="pd", record_trajectory=True) for sc in scs]
    batch = run_batch(scs, BatchPD(), controller_id="pd", controller_factory=BatchPD,
                      record_trajectory=[True] * len(scs))
    assert [r.comparable() for r in batch] == [r.comparable() for r in single]
    for r in single:
        u = np.array(r.trajectory["u"][:-1])  # the applied commands (the last sample is the end)
        assert r.saturation_share == pytest.approx(np.count_nonzero((u <= lo) | (u >= hi)) / r.steps)
    assert max(r.saturation_share for r in single) > 0


@pytest.mark.parametrize("n", [2, 3])
def test_the_step_kernel_is_the_numpy_step_it_replaced(n):
    """kernels.batch_step against BatchLandingSim.step's numpy form before it (the clip, the
    effort and saturation counts, dynamics.zoh_step on arrays, the contact guard, the
    bounds test), bit for bit, on random rows with commands past both limits, NaN commands
    and heights and a NaN state, over a subset of the episodes (ids)."""
    from dockbench.dynamics import zoh_step
    from dockbench.kernels import batch_step

    rng = np.random.default_rng(7)
    total, m, dt, lo, hi, top = 40, 25, 0.05, 0.0, 19.6, 30.0
    ids = np.sort(rng.choice(total, m, replace=False))
    x = rng.normal(0.0, 5.0, (n, m))
    x[0] = rng.uniform(-1.0, 40.0, m)
    x[:, 3] = np.nan
    u = rng.uniform(-5.0, 25.0, m)
    u[[1, 2]] = lo, hi
    u[4] = np.nan
    phi, gam = rng.normal(0.0, 1.0, (m, n, n)), rng.normal(0.0, 1.0, (m, n, 2))
    u0, b, g = rng.uniform(9.0, 10.0, m), rng.uniform(0.8, 1.2, m), np.full(m, 9.81)
    cv, cz, jerk = rng.uniform(0.0, 0.5, m), rng.uniform(0.0, 0.1, m), rng.uniform(0.0, 2.0, m)
    zw0, aw0 = rng.normal(0.0, 1.0, m), rng.normal(0.0, 2.0, m)
    zblk, ablk = rng.normal(0.0, 1.0, (m, 8)), rng.normal(0.0, 2.0, (m, 8))
    zblk[5, 3] = np.nan
    effort, sat = rng.uniform(0.0, 9.0, total), rng.integers(0, 9, total)

    # the numpy form
    uc = np.minimum(np.maximum(u, lo), hi)
    e_ref, s_ref = effort.copy(), sat.copy()
    d = uc - u0
    e_ref[ids] += d * d
    s_ref[ids] += (uc <= lo) | (uc >= hi)
    xn_ref = np.array(zoh_step([[phi[:, r, c] for c in range(n)] for r in range(n)],
                               [[gam[:, r, c] for c in range(2)] for r in range(n)], list(x), uc))
    zw1, aw1 = zblk[:, 3], ablk[:, 3]
    ua = x[2] if n == 3 else uc
    a_thrust = np.maximum(np.abs(b * uc - g), np.abs(b * ua - g))
    a_pos = cz * (np.abs(x[0]) + np.abs(x[1]) * dt + 1.0)
    v_max = np.abs(x[1]) + 2.0 * (a_thrust + a_pos + cv * np.abs(x[1])) * dt
    a_deck = np.maximum(np.abs(aw0), np.abs(aw1)) + jerk
    guard = 2.0 * (a_thrust + a_pos + cv * v_max + a_deck) * dt * dt / 8.0
    h_ref = xn_ref[0] - zw1
    search_ref = np.minimum(x[0] - zw0, h_ref) <= guard
    outside_ref = ~(np.isfinite(h_ref) & (h_ref <= top))

    out = [np.empty((n, m)), np.empty(m), np.empty(m), np.empty(m), np.empty(m, dtype=bool), np.empty(m, dtype=bool)]
    batch_step(x, u, lo, hi, phi, gam, u0, b, g, cv, cz, jerk, dt, zw0, aw0, zblk, ablk, 3, top, ids, effort, sat,
               *out)
    xn, z1, a1, h, search, outside = out
    assert xn.tobytes() == xn_ref.tobytes() and h.tobytes() == h_ref.tobytes()
    assert z1.tobytes() == zw1.tobytes() and a1.tobytes() == aw1.tobytes()
    assert effort.tobytes() == e_ref.tobytes() and sat.tolist() == s_ref.tolist()
    assert search.tolist() == search_ref.tolist() and outside.tolist() == outside_ref.tolist()
    assert search.any() and not search.all() and outside.any() and not outside.all()
