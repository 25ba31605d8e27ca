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
