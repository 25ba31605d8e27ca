"""Inference time in summary.json: each timed episode is one measurement (a batch's episodes
share the one its shadow controller made), p99 and max pool every timed decision, and an
older store without samples still summarizes as before."""

from __future__ import annotations

import json
import sqlite3

import numpy as np
import pytest

from dockbench.cli import main
from dockbench.rundir import read_manifest
from dockbench.store import ResultStore
from dockbench.summary import build_summary


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("timing") / "run"
    # pid runs batched (one batch in this process), mpc one episode at a time
    assert main(["run", "--suite", "smoke", "--controllers", "pid,mpc", "--episodes", "3", "--workers", "0",
                 "--out", str(out), "--no-report", "--no-progress"]) == 0
    return out


def _samples(out, cid):
    with ResultStore(out / "results.sqlite", readonly=True) as s:
        return {k: v for k, v in s.decision_times().items() if k[0] == cid}, s.episodes(cid)


def test_batched_episodes_are_one_measurement_not_copies(run):
    samples, rows = _samples(run, "pid")
    assert len(rows) == 6 and len(samples) == 1  # six rows, one shadow measurement
    inf = json.loads((run / "summary.json").read_text())["controllers"]["pid"]["inference_us"]
    assert inf["measurements"] == 1 and inf["p50_ci95"] is None  # no interval from one measurement
    (us,) = samples.values()
    assert inf["decisions"] == us.size and inf["p50"] == pytest.approx(float(np.median(us)))


def test_p99_pools_every_timed_decision(run):
    samples, rows = _samples(run, "mpc")
    assert len(samples) == len(rows) == 6
    pooled = np.concatenate(list(samples.values())).astype(float)
    inf = json.loads((run / "summary.json").read_text())["controllers"]["mpc"]["inference_us"]
    assert inf["p99"] == pytest.approx(float(np.percentile(pooled, 99)))
    assert inf["max"] == pytest.approx(float(pooled.max()))
    assert inf["decisions"] == pooled.size == sum(r["steps"] for r in rows)
    assert inf["measurements"] == 6 and inf["p50_ci95"] is not None
    # the per-episode columns agree with the stored samples
    for r in rows:
        us = samples[("mpc", r["condition"], r["scenario"])]
        assert r["inference_us_p99"] == pytest.approx(float(np.percentile(us.astype(float), 99)), rel=1e-6)


def test_a_store_without_samples_summarizes_from_the_rows(run, tmp_path):
    import shutil

    old = tmp_path / "results.sqlite"
    shutil.copy(run / "results.sqlite", old)
    with sqlite3.connect(old) as db:
        db.execute("DROP TABLE timings")
    with ResultStore(old, readonly=True) as s:
        assert s.decision_times() == {}
        summary = build_summary(s, read_manifest(run))
    inf = summary["controllers"]["mpc"]["inference_us"]
    assert inf["decisions"] is None and inf["measurements"] == 6
    with ResultStore(old, readonly=True) as s:
        rows = s.episodes("mpc")
    assert inf["p99"] == pytest.approx(float(np.median([r["inference_us_p99"] for r in rows])))


def test_a_sea_state_without_a_measurement_of_its_own_has_none(run):
    """pid's one batch spans both sea states and was timed along the first episode: the other
    sea state must not show that measurement's copies as its own."""
    doc = json.loads((run / "summary.json").read_text())
    per = {cond: groups["pid"]["inference_us"] for cond, groups in doc["conditions"].items()}
    assert sorted(v["measurements"] for v in per.values()) == [0, 1]
    empty = next(v for v in per.values() if v["measurements"] == 0)
    assert empty["p50"] is None and empty["p99"] is None and empty["p50_ci95"] is None
    assert all(groups["mpc"]["inference_us"]["measurements"] == 3 for groups in doc["conditions"].values())


def test_a_latency_interval_needs_six_measurements():
    """Two batches on two workers are two measurements: their 'interval' would only restate
    their range, so the p50 has none below six (the fewest a 95 % median interval allows)."""
    from dockbench.summary import MIN_CI_MEASUREMENTS, inference_stats

    rows = [{"condition": "ss3", "scenario": i} for i in range(8)]
    rng = np.random.default_rng(1)
    for n in (1, 2, MIN_CI_MEASUREMENTS - 1, MIN_CI_MEASUREMENTS):
        timings = {("ss3", i): rng.uniform(10, 20, 50).astype("f4") for i in range(n)}
        inf = inference_stats(rows, timings)
        assert inf["measurements"] == n
        assert (inf["p50_ci95"] is None) == (n < 6), (n, inf["p50_ci95"])
    # why six: the extremes of n values miss the median with probability 2^(1-n), <= 0.05 from n = 6
