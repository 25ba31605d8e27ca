"""The Ray backend on a real local Ray cluster gives the local backend's episode table."""

from __future__ import annotations

import json

import pytest

ray = pytest.importorskip("ray", reason="Ray is not installed (pip install -e '.[ray]')")

from dockbench.cli import main  # noqa: E402
from dockbench.store import ResultStore  # noqa: E402

pytestmark = pytest.mark.ray
UC = "tests.fixtures.user_controllers"
FAULTS = """
[suite]
name = "faults"
seed = 3
episodes = 6
[success]
wall_time_limit_s = 0.5
[[conditions]]
name = "ss4"
hs_m = 1.88
tp_s = 8.0
[[conditions]]
name = "ss5"
hs_m = 3.25
tp_s = 9.5
"""
TIMING = ("inference_us_p50", "inference_us_p99", "inference_us_max", "inference_us_mean", "wall_time_s")


@pytest.fixture(scope="module", autouse=True)
def local_cluster():
    """One real local Ray cluster (2 CPUs) for the module; the backend joins it."""
    import os
    import sys

    env = {"PYTHONPATH": os.pathsep.join(p for p in sys.path if p), "OMP_NUM_THREADS": "1"}
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, runtime_env={"env_vars": env})
    yield
    ray.shutdown()


def rows(run_dir):
    with ResultStore(run_dir / "results.sqlite", readonly=True) as s:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in s.episodes()]


def test_ray_table_equals_local_table_with_faults(tmp_path):
    suite = tmp_path / "faults.toml"
    suite.write_text(FAULTS)
    ids = f"{UC}:SimplePD,{UC}:Raising,{UC}:CrashesWorker,{UC}:Hangs"
    common = ["run", "--suite", str(suite), "--controllers", ids, "--workers", "2", "--no-report",
              "--no-progress"]
    assert main([*common, "--out", str(tmp_path / "local")]) == 0
    assert main([*common, "--out", str(tmp_path / "ray"), "--backend", "ray"]) == 0
    local, remote = rows(tmp_path / "local"), rows(tmp_path / "ray")
    assert len(local) == 4 * 2 * 6
    assert local == remote
    reasons = {r["failure_reason"] for r in remote}
    assert {"controller_error", "worker_crash", "wall_timeout"} <= reasons
    with ResultStore(tmp_path / "local" / "results.sqlite", readonly=True) as a, \
            ResultStore(tmp_path / "ray" / "results.sqlite", readonly=True) as b:
        assert len(a.scenarios()) == 2 * 6 and a.scenarios() == b.scenarios()  # facts from the Ray tasks too
    manifest = json.loads((tmp_path / "ray" / "manifest.json").read_text())
    assert manifest["backend"] == "ray"


def test_ray_resume_completes_a_partial_store(tmp_path):
    common = ["run", "--suite", "smoke", "--controllers", f"{UC}:SimplePD", "--workers", "2",
              "--no-report", "--no-progress", "--episodes", "3"]
    assert main([*common, "--out", str(tmp_path / "full")]) == 0
    assert main([*common, "--out", str(tmp_path / "part"), "--backend", "ray"]) == 0
    with ResultStore(tmp_path / "part" / "results.sqlite") as s:  # lose half of the episodes
        s.db.execute("DELETE FROM episodes WHERE scenario >= 1")
        s.db.commit()
    assert main(["run", "--out", str(tmp_path / "part"), "--resume", "--backend", "ray",
                 "--controllers", f"{UC}:SimplePD", "--no-report", "--no-progress"]) == 0
    assert rows(tmp_path / "part") == rows(tmp_path / "full")


@pytest.mark.slow
def test_a_task_that_swallows_the_alarm_is_cancelled(tmp_path):
    """The in-episode alarm is the first guard; a controller that swallows it must still be
    stopped (the Ray task cancelled, its worker killed) and fail wall_timeout, as locally."""
    suite = tmp_path / "faults.toml"
    suite.write_text(FAULTS.replace("episodes = 6", "episodes = 1"))
    out = tmp_path / "ray"
    assert main(["run", "--suite", str(suite), "--controllers", f"{UC}:SwallowsAlarm", "--workers", "2",
                 "--no-report", "--no-progress", "--out", str(out), "--backend", "ray"]) == 0
    assert {r["failure_reason"] for r in rows(out)} == {"wall_timeout"}


@pytest.mark.parametrize("extra,message", [
    (["--backend", "ray", "--ray-address", "127.0.0.1:1"], "--ray-address '127.0.0.1:1': nothing answers there"),
    (["--backend", "ray", "--ray-address", "nohost"], "--ray-address must be HOST:PORT"),
    (["--ray-address", "127.0.0.1:6379"], "--ray-address needs --backend ray"),
])
def test_a_bad_ray_address_is_bad_input(tmp_path, capsys, extra, message):
    """Refused before anything is written (ray.init retried an address nobody answers for minutes)."""
    out = tmp_path / "r"
    assert main(["run", "--suite", "smoke", "--out", str(out), "--no-progress", *extra]) == 2
    assert message in capsys.readouterr().err and not out.exists()


def test_a_ray_task_spares_its_processs_objects_from_the_collector(smoke_suite):
    """As the local workers (tests/test_harness.py): a full collection over the imports'
    objects was ~130 ms per 1600-episode run; a Ray task freezes them while it runs."""
    from dockbench.raybackend import run_items_ray
    from tests.fixtures.user_controllers import frozen_counts

    assert min(frozen_counts(run_items_ray, smoke_suite)) > 10_000
