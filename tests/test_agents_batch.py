"""The learned policies' batched path (``act_batch``): the one-episode pipeline, row by row.

* ``run_batch`` rows equal ``run_episode`` rows, bit for bit (the batched network makes the
  single input's BLAS call row by row);
* a scenario's row is bit-identical alone, in a batch of twelve, or in reversed order;
* through the harness, in-process and with two workers (different groupings), the rows are
  identical;
* the network's batched forward pass equals the one-input pass row by row and ignores the batch.
"""

from __future__ import annotations

import numpy as np
import pytest

from dockbench.agents.policy import SHIPPED_VARIANTS, shipped_policy_path
from dockbench.agents.policyfile import AGENTS, read_policy
from dockbench.scenarios import make_scenario
from dockbench.suites import load_suite
from tests.test_baselines_batch import _assert_same_law, batch_runs, harness_tables

AGENT_IDS = ("dqn", "double-dqn", "dueling-dqn", "ppo")
CASES = [(cid, "smoke") for cid in AGENT_IDS] + [
    ("dockbench.agents.policy:dueling_dqn_paper", "paper"), ("dockbench.agents.policy:ppo_paper", "paper")]


def _runs(cid, suite_name):
    suite = load_suite(suite_name)
    return batch_runs(cid, [make_scenario(suite, c.name, i) for c in suite.conditions
                            for i in range(12 // len(suite.conditions))])


@pytest.mark.parametrize("cid,suite_name", CASES)
def test_batched_agent_rows_equal_one_episode_rows_and_are_row_independent(cid, suite_name):
    single, whole, alone, rev = _runs(cid, suite_name)
    assert sum(r.success for r in single) >= len(single) // 2  # the episodes mean something
    assert all(r.error is None for r in whole)
    _assert_same_law(whole, single)  # names the first differing field, if any
    rows = [r.comparable() for r in whole]
    assert rows == [r.comparable() for r in single]
    assert rows == [r.comparable() for r in alone]
    assert rows == [r.comparable() for r in rev]


def test_harness_agent_rows_are_identical_in_process_and_with_two_workers(smoke_suite):
    in_process, two_workers = harness_tables(smoke_suite, AGENT_IDS)
    assert in_process == two_workers
    assert {d["controller"] for d in in_process} == set(AGENT_IDS)


@pytest.mark.parametrize("agent", AGENTS)
@pytest.mark.parametrize("variant", SHIPPED_VARIANTS)
def test_network_rows_equal_single_inputs_and_ignore_the_batch(agent, variant):
    net = read_policy(shipped_policy_path(agent, variant)).network
    x = np.random.default_rng(1).standard_normal((41, net.n_in)).astype(np.float32)
    y = net.rows(x)
    assert y.shape == (41, net.n_out)
    for r in range(41):  # the one-episode path feeds one float64 row at a time
        np.testing.assert_array_equal(y[r], net(x[r].astype(np.float64)))
    np.testing.assert_allclose(y, net(x.astype(np.float64)), rtol=1e-12, atol=1e-13)  # 2-D BLAS: to rounding
    for r in (0, 17, 40):
        np.testing.assert_array_equal(net.rows(x[r:r + 1])[0], y[r])
    np.testing.assert_array_equal(net.rows(x[::-1])[::-1], y)
    greedy = net.greedy_rows(x)
    assert [net.greedy(row) for row in x] == greedy.tolist()


@pytest.mark.parametrize("k", [1, 2, 4])
def test_feature_stack_rows_equal_reset_and_push_per_episode(k):
    from dockbench.agents.spaces import FeatureStack

    n, rows = 3, 7
    rng = np.random.default_rng(k)
    batched, single = FeatureStack(k, n), [FeatureStack(k, n) for _ in range(rows)]
    batched.reset_rows(rows)
    started = set()
    for step in range(9):  # episodes join at different steps; active subsets in any order
        index = rng.permutation(rows)[: rng.integers(1, rows + 1)]
        x = rng.standard_normal((index.size, n)).astype(np.float32)
        got = batched.push_rows(index, x)
        assert got.shape == (index.size, k * n) and got.dtype == np.float32
        for r, e in enumerate(index):
            want = single[e].push(x[r]) if e in started else single[e].reset(x[r])
            np.testing.assert_array_equal(got[r], want, err_msg=f"step {step}, episode {e}")
        started.update(int(e) for e in index)
        got[:] = np.nan  # the caller may write into what it got: the histories are kept apart
