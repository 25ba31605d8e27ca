"""`dockbench run` end to end on the smoke suite: files, schema, exit codes, faults, resume,
determinism across worker counts."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dockbench.cli import main
from dockbench.store import ResultStore

ROOT = Path(__file__).resolve().parents[1]
UC = "tests.fixtures.user_controllers"
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def cli(*args, cwd=None):
    if args and args[0] == "run":  # reports have their own tests; keep these about the harness
        args = (*args, "--no-report")
    return subprocess.run([sys.executable, "-m", "dockbench.cli", *args], capture_output=True,
                          text=True, cwd=cwd, env=ENV, timeout=300)


def comparable_rows(run_dir):
    with ResultStore(Path(run_dir) / "results.sqlite", readonly=True) as s:
        rows = s.episodes()
    timing = ("inference_us_p50", "inference_us_p99", "inference_us_max", "inference_us_mean", "wall_time_s")
    return [{k: v for k, v in r.items() if k not in timing} for r in rows]


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "smoke"
    r = cli("run", "--suite", "smoke", "--controllers",
            f"{UC}:SimplePD,{UC}:Raising,{UC}:ReturnsNaN", "--out", str(out), "--workers", "2")
    assert r.returncode == 0, r.stderr
    return out, r


def test_run_writes_the_run_directory(smoke_run):
    out, r = smoke_run
    assert {"manifest.json", "results.sqlite", "summary.json"} <= {p.name for p in out.iterdir()}
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["suite"]["suite"]["name"] == "smoke"
    assert [c["hs_m"] for c in manifest["suite"]["conditions"]] == [0.88, 3.25]
    assert [c["id"] for c in manifest["controllers"]] == ["simple-pd", "raising", "returns-nan"]
    assert manifest["versions"]["numpy"] and manifest["platform"]["cpu_count"]
    assert manifest["command"].startswith("dockbench run --suite smoke")
    db = sqlite3.connect(out / "results.sqlite")
    cols = {r[1] for r in db.execute("PRAGMA table_info(episodes)")}
    assert {"controller", "condition", "scenario", "success", "failure_reason", "time_to_land_s",
            "impact_velocity_mps", "steps", "inference_us_p50", "inference_us_p99"} <= cols
    assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert db.execute("SELECT COUNT(*) FROM episodes").fetchone()[0] == 3 * 2 * 4
    n_traj = db.execute("SELECT COUNT(*) FROM trajectories WHERE controller='simple-pd'").fetchone()[0]
    assert n_traj == 2 * 3  # first 3 scenarios of each condition
    assert "simple-pd" in r.stdout and "run directory:" in r.stdout


def test_faulty_controllers_fail_their_episodes_not_the_run(smoke_run):
    out, _ = smoke_run
    rows = comparable_rows(out)
    raising = [r for r in rows if r["controller"] == "raising"]
    assert {r["failure_reason"] for r in raising} == {"controller_error"}
    assert all("deliberate failure at step 3" in r["error"] for r in raising)
    nan = [r for r in rows if r["controller"] == "returns-nan"]
    assert {r["failure_reason"] for r in nan} == {"nonfinite_action"}
    good = [r for r in rows if r["controller"] == "simple-pd"]
    assert all(r["landed"] for r in good) and any(r["success"] for r in good)


def test_summary_contract(smoke_run):
    out, _ = smoke_run
    s = json.loads((out / "summary.json").read_text())
    g = s["controllers"]["simple-pd"]
    for key in ("privileged", "episodes", "success_rate", "impact_velocity", "time_to_land", "inference_us"):
        assert key in g
    iv = g["impact_velocity"]
    assert iv["ci95"][0] <= iv["median"] <= iv["ci95"][1]
    assert {"median", "mean", "p95", "ci95"} <= set(iv)
    assert {"p50", "p99"} <= set(g["inference_us"])
    assert set(s["conditions"]) == {"ss3", "ss5"}
    assert s["conditions"]["ss3"]["simple-pd"]["episodes"] == 4
    assert s["controllers"]["raising"]["success_rate"] == 0.0


def test_same_rows_whatever_the_worker_count(tmp_path, smoke_run):
    out2, _ = smoke_run
    ids = f"{UC}:SimplePD,{UC}:Raising,{UC}:ReturnsNaN"
    assert main(["run", "--suite", "smoke", "--controllers", ids, "--out", str(tmp_path / "w0"),
                 "--workers", "0", "--no-progress", "--no-report"]) == 0
    r1 = cli("run", "--suite", "smoke", "--controllers", ids, "--out", str(tmp_path / "w1"), "--workers", "1")
    assert r1.returncode == 0, r1.stderr
    assert comparable_rows(tmp_path / "w0") == comparable_rows(tmp_path / "w1") == comparable_rows(out2)


def test_resume_after_a_killed_run_equals_an_uninterrupted_run(tmp_path):
    args = ["run", "--suite", "smoke", "--controllers", f"{UC}:Slow", "--episodes", "5", "--workers", "2"]
    full = cli(*args, "--out", str(tmp_path / "full"))
    assert full.returncode == 0, full.stderr
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "dockbench.cli", *args, "--out", str(out), "--no-report"],
                            env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    db = out / "results.sqlite"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        time.sleep(0.05)
        if db.exists():
            try:
                with sqlite3.connect(db, timeout=1) as c:
                    if c.execute("SELECT COUNT(*) FROM episodes").fetchone()[0] >= 3:
                        break
            except sqlite3.OperationalError:
                pass
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    with sqlite3.connect(db) as c:
        stored = c.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]
    assert 3 <= stored < 10, "the run should have been killed mid-way"
    assert not (out / "summary.json").exists()
    resumed = cli("run", "--out", str(out), "--resume", "--workers", "1", "--controllers", f"{UC}:Slow")
    assert resumed.returncode == 0, resumed.stderr
    assert f"{10 - stored} episodes to run ({stored} already stored)" in resumed.stderr
    assert comparable_rows(out) == comparable_rows(tmp_path / "full")


def test_a_hanging_controller_times_out_and_a_dying_worker_is_replaced(tmp_path, write_suite):
    suite = write_suite("""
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
""")
    r = cli("run", "--suite", str(suite), "--controllers", f"{UC}:Hangs,{UC}:CrashesWorker,{UC}:SimplePD",
            "--out", str(tmp_path / "f"), "--workers", "2")
    assert r.returncode == 0, r.stderr
    rows = comparable_rows(tmp_path / "f")
    assert {r["failure_reason"] for r in rows if r["controller"] == "hangs"} == {"wall_timeout"}
    crash = [r for r in rows if r["controller"] == "crashes-worker"]
    assert len(crash) == 6
    assert any(r["failure_reason"] == "worker_crash" for r in crash)
    assert all(r["failure_reason"] != "worker_crash" or "died twice" in r["error"] for r in crash)
    assert len([r for r in rows if r["controller"] == "simple-pd"]) == 6


@pytest.mark.parametrize("args,message", [
    (["--suite", "nope"], "unknown suite 'nope'"),
    (["--suite", "smoke", "--controllers", "lqe"], "unknown controller 'lqe'; available: pid, lqr"),
    (["--suite", "smoke", "--controllers", "nosuchmodule:X"], "cannot import module 'nosuchmodule'"),
    (["--suite", "smoke", "--episodes", "0"], "--episodes must be an integer in [1, 1000000], got 0"),
    (["--suite", "smoke", "--workers", "-1"], "--workers must be in [0, 256]"),
    (["--resume"], "--resume needs --out DIR"),
])
def test_bad_input_exits_2_and_writes_nothing(tmp_path, args, message):
    out = tmp_path / "out"
    r = cli("run", *args, *(["--out", str(out)] if "--resume" not in args else []), cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert message in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert not out.exists() and not (tmp_path / "runs").exists()


def test_existing_run_directory_is_refused_without_resume_or_force(smoke_run, tmp_path):
    out, _ = smoke_run
    before = (out / "summary.json").read_bytes()
    r = cli("run", "--suite", "smoke", "--controllers", f"{UC}:SimplePD", "--out", str(out))
    assert r.returncode == 2 and "exists and is not empty; use --resume" in r.stderr
    assert (out / "summary.json").read_bytes() == before
    r = cli("run", "--suite", "paper", "--out", str(out), "--resume")
    assert r.returncode == 2 and "was made by suite 'smoke' with other settings" in r.stderr


def test_export_csv(smoke_run, tmp_path):
    out, _ = smoke_run
    target = tmp_path / "e.csv"
    assert main(["export", str(out), "--output", str(target)]) == 0
    import csv

    rows = list(csv.DictReader(target.open()))
    assert len(rows) == 24 and "impact_velocity_mps" in rows[0]


def test_export_markdown_leaderboard(smoke_run, tmp_path):
    out, _ = smoke_run
    target = tmp_path / "lb.md"
    assert main(["export", str(out), "--format", "markdown", "--output", str(target)]) == 0
    lines = target.read_text().splitlines()
    assert lines[0].startswith("| controller | success %") and len(lines) == 2 + 3
    s = json.loads((out / "summary.json").read_text())["controllers"]["simple-pd"]
    row = next(line for line in lines if "`simple-pd`" in line)
    assert f"{s['impact_velocity']['median']:.3f}" in row


def test_export_markdown_to_stdout_is_only_the_table_in_the_reports_order(smoke_run, tmp_path, capsys):
    from dockbench.ranking import leaderboard_order

    out, _ = smoke_run
    assert main(["export", str(out), "--format", "markdown"]) == 0
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    assert lines[0].startswith("| controller |") and all(line.startswith("|") for line in lines)
    assert "wrote" in captured.err and "leaderboard.md" in captured.err
    groups = json.loads((out / "summary.json").read_text())["controllers"]
    listed = [line.split("|")[1].strip().split()[0].strip("`") for line in lines[2:]]
    assert listed == leaderboard_order(groups, list(groups))


def test_markdown_ties_in_success_are_broken_by_the_median_like_the_reports():
    """Two controllers with equal success: the softer median ranks first even with the worse p95."""
    from dockbench.export import leaderboard_markdown

    def group(median, p95):
        return {"privileged": False, "success_rate": 1.0, "success_ci95": [0.9, 1.0],
                "impact_velocity": {"median": median, "p95": p95, "median_ci95": [median, median],
                                    "p95_ci95": [p95, p95]},
                "time_to_land": {"median": 5.0, "median_ci95": [5.0, 5.0]},
                "inference_us": {"p50": 10.0, "p99": 20.0}}

    summary = {"controllers": {"tight-tail": group(0.30, 0.35), "soft-median": group(0.10, 0.60)}}
    rows = leaderboard_markdown(summary).splitlines()[2:]
    assert [r.split("|")[1].strip() for r in rows] == ["`soft-median`", "`tight-tail`"]


def test_force_refuses_before_it_deletes_anything(smoke_run, tmp_path):
    """--force replaces a dockbench run -- only one, and only what dockbench wrote there: a
    directory holding anything else is refused with every file still in place."""
    import shutil

    out, _ = smoke_run
    run = tmp_path / "run"
    shutil.copytree(out, run)
    assert main(["export", str(run), "--format", "markdown"]) == 0  # dockbench's own leaderboard.md
    (run / "notes.txt").write_text("mine")
    before = sorted(p.name for p in run.iterdir())
    r = cli("run", "--suite", "smoke", "--controllers", f"{UC}:SimplePD", "--out", str(run), "--force",
            "--episodes", "1", "--workers", "0", "--no-report")
    assert r.returncode == 2 and "also holds notes.txt" in r.stderr
    assert sorted(p.name for p in run.iterdir()) == before
    other = tmp_path / "not-a-run"
    other.mkdir()
    (other / "summary.json").write_text("{}")
    r = cli("run", "--suite", "smoke", "--controllers", f"{UC}:SimplePD", "--out", str(other), "--force")
    assert r.returncode == 2 and "no manifest.json" in r.stderr and (other / "summary.json").exists()
    (run / "notes.txt").unlink()  # a dockbench run and its exports alone: replaced
    r = cli("run", "--suite", "smoke", "--controllers", f"{UC}:SimplePD", "--out", str(run), "--force",
            "--episodes", "1", "--workers", "0", "--no-report")
    assert r.returncode == 0, r.stderr
    assert not (run / "leaderboard.md").exists() and (run / "summary.json").exists()


@pytest.mark.parametrize("workers", ["0", "1"])
def test_sys_exit_in_act_fails_its_episode_whatever_the_workers(tmp_path, workers):
    """sys.exit() inside act() is a controller fault like any other: controller_error for that
    episode with --workers 0 as with worker processes (it ended the run in-process), and a
    nonsense episode_info() is ignored."""
    out = tmp_path / "run"
    r = cli("run", "--suite", "smoke", "--controllers", f"{UC}:Exits", "--episodes", "3", "--workers", workers,
            "--out", str(out), "--no-report", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    with ResultStore(out / "results.sqlite", readonly=True) as s:
        rows = s.episodes()
    reasons = {r["failure_reason"] for r in rows}
    assert "controller_error" in reasons and "worker_crash" not in reasons
    assert any("SystemExit: 3" in (r["error"] or "") for r in rows)
    assert all(r["solver_fallbacks"] == 0 for r in rows)


def test_terminal_leaderboard_prints_ids_verbatim():
    """A run directory naming a controller ppo@[red]x shows it as text, not rich markup."""
    from rich.console import Console

    from dockbench.progress import leaderboard_table

    g = {"privileged": False, "episodes": 1, "success_rate": 1.0, "success_ci95": [0.5, 1.0],
         "impact_velocity": {"median": 0.1, "median_ci95": None, "p95": 0.1, "p95_ci95": None},
         "time_to_land": {"median": 1.0, "median_ci95": None}, "inference_us": {"p50": 1.0, "p50_ci95": None}}
    console = Console(width=200, record=True)
    console.print(leaderboard_table({"suite": "[b]s", "controllers": {"ppo@[red]x": g}}))
    text = console.export_text()
    assert "ppo@[red]x" in text and "[b]s" in text


def _worker_messages(suite, controller: str, positions, keys) -> list:
    """Everything one worker process sends for one task (``positions`` paired with ``keys``),
    up to its "idle"."""
    from dockbench.harness import WorkItem, _context, _worker_main
    from dockbench.registry import resolve_controller

    ctx = _context()
    parent, child = ctx.Pipe(duplex=True)
    proc = ctx.Process(target=_worker_main, args=(child, suite, [resolve_controller(f"{UC}:{controller}")]),
                       daemon=True)
    proc.start()
    try:
        parent.send([(i, WorkItem(0, k)) for i, k in zip(positions, keys)])
        msgs = []
        while not msgs or msgs[-1][0] != "idle":
            assert parent.poll(60), msgs
            msgs.append(parent.recv())
        parent.send(None)
        proc.join(timeout=10)
    finally:
        if proc.is_alive():
            proc.kill()
    return msgs


def test_a_worker_announces_each_unbatched_episode_before_running_it(smoke_suite):
    """The driver's deadline is the in-flight episodes' count times one episode's limit: a
    worker must announce ("start", [i]) before each episode of an unbatched task, or a hang
    in its first episode would be given the whole task's time."""
    from dockbench.scenarios import scenario_keys

    keys = scenario_keys(smoke_suite, episodes=2)
    msgs = _worker_messages(smoke_suite, "SimplePD", range(len(keys)), keys)
    kinds = [(m[0], m[1] if m[0] == "start" else [i for i, _ in m[1]] if m[0] == "results" else None)
             for m in msgs]
    expected = [x for i in range(len(keys)) for x in (("start", [i]), ("results", [i]))] + [("idle", None)]
    # the whole task is announced first (its set-up is under a deadline), then each episode
    assert kinds == [("start", list(range(len(keys))))] + expected


def test_a_worker_sends_a_batchs_rows_in_one_message_in_order(smoke_suite):
    """A batched task's rows are ready together: the worker announces the task and the batch,
    then sends every (position, row) in one "results" message, in the task's order."""
    from dockbench.scenarios import scenario_keys

    keys = scenario_keys(smoke_suite, episodes=3)
    ids = [i + 10 for i in range(len(keys))]
    msgs = _worker_messages(smoke_suite, "BatchPD", ids, keys)
    assert [m[0] for m in msgs] == ["start", "start", "results", "idle"]
    assert msgs[0][1] == msgs[1][1] == ids
    assert [i for i, _ in msgs[2][1]] == ids
    assert [(r.condition, r.scenario) for _, r in msgs[2][1]] == [(k.condition, k.index) for k in keys]


def test_a_worker_that_died_idle_is_replaced_not_a_crash(smoke_suite, monkeypatch):
    """Sending a task to a worker that died while idle raised BrokenPipeError out of the run."""
    from dockbench import harness
    from dockbench.registry import resolve_controller
    from dockbench.scenarios import scenario_keys

    original = harness._Pool.__init__

    def init(self, n, suite, specs, **kwargs):
        original(self, n, suite, specs, **kwargs)
        self.workers[1].proc.kill()  # dead before it was given anything
        self.workers[1].proc.join()

    monkeypatch.setattr(harness._Pool, "__init__", init)
    specs = [resolve_controller(f"{UC}:SimplePD")]
    items = [harness.WorkItem(0, k) for k in scenario_keys(smoke_suite, episodes=4)]
    out = []
    harness.run_items(smoke_suite, specs, items, out.append, workers=2)
    assert len(out) == len(items) and not any(r.failure_reason == "worker_crash" for r in out)


def test_resume_refuses_another_policy_file_under_the_same_id(tmp_path):
    """Every `dockbench train` output is named ppo@policy: resuming with another policy file
    must be refused, not finish the run with other weights than the manifest records."""
    import shutil

    pol = ROOT / "agents" / "policies"
    for sub, stem in (("a", "ppo"), ("b", "ppo-paper")):
        (tmp_path / sub).mkdir()
        for ext in (".npz", ".json"):
            shutil.copy(pol / f"{stem}{ext}", tmp_path / sub / f"policy{ext}")
    out = tmp_path / "run"
    base = ["run", "--suite", "smoke", "--episodes", "1", "--workers", "0", "--no-report", "--out", str(out)]
    assert cli(*base, "--controllers", f"ppo={tmp_path / 'a' / 'policy.npz'}").returncode == 0
    r = cli("run", "--out", str(out), "--resume", "--controllers", f"ppo={tmp_path / 'b' / 'policy.npz'}")
    assert r.returncode == 2 and "controller 'ppo@policy' is not the one" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    r = cli("run", "--out", str(out), "--resume", "--controllers", f"ppo={tmp_path / 'a' / 'policy.npz'}")
    assert r.returncode == 0, r.stderr
    (tmp_path / "a").rename(tmp_path / "moved")  # the same weights elsewhere: still the same controller
    r = cli("run", "--out", str(out), "--resume", "--controllers", f"ppo={tmp_path / 'moved' / 'policy.npz'}")
    assert r.returncode == 0, r.stderr


def test_resume_keeps_the_runs_trajectory_setting(tmp_path):
    out = tmp_path / "run"
    r = cli("run", "--suite", "smoke", "--controllers", f"{UC}:SimplePD", "--episodes", "3", "--workers", "0",
            "--no-report", "--trajectories", "0", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "manifest.json").read_text())["trajectories"] == 0
    with sqlite3.connect(out / "results.sqlite") as db:  # as if the run had been interrupted
        db.execute("DELETE FROM episodes WHERE scenario = 0")
    again = ("--controllers", f"{UC}:SimplePD")  # code is named on the command line, never by the run
    r = cli("run", "--out", str(out), "--resume", "--trajectories", "2", *again)
    assert r.returncode == 2 and "stores trajectories of 0 scenarios per sea state" in r.stderr
    r = cli("run", "--out", str(out), "--resume", "--workers", "0", "--no-report", *again)
    assert r.returncode == 0, r.stderr
    with sqlite3.connect(out / "results.sqlite") as db:
        assert db.execute("SELECT COUNT(*) FROM episodes").fetchone()[0] == 6
        assert db.execute("SELECT COUNT(*) FROM trajectories").fetchone()[0] == 0  # not the default 3


def test_a_run_directory_in_use_is_refused(tmp_path):
    """A second run into a directory a run is writing -- with --force, or resuming it -- is
    refused while the first holds its lock; the first finishes with everything it wrote."""
    # the first run's controller waits at its second decision until the test opens the gate: it
    # holds the directory while two other runs are refused, however slow the machine
    gate = tmp_path / "gate"
    gate.touch()
    args = ["run", "--suite", "smoke", "--controllers", f"{UC}:Gated", "--episodes", "12", "--workers", "1"]
    out = tmp_path / "busy"
    proc = subprocess.Popen([sys.executable, "-m", "dockbench.cli", *args, "--out", str(out), "--no-report"],
                            env={**ENV, "DOCKBENCH_TEST_GATE": str(gate)}, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (out / "manifest.json").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, "the first run ended before the test could race it"
        for extra in (["--force"], ["--resume"]):
            r = cli(*(args if extra == ["--force"] else ["run", "--controllers", f"{UC}:Gated"]), "--out", str(out),
                    *extra)
            assert r.returncode == 2 and "is in use by another dockbench run" in r.stderr, (extra, r.stderr)
        assert proc.poll() is None  # it was still running, holding the lock, throughout
    finally:
        gate.unlink(missing_ok=True)
        _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert len(comparable_rows(out)) == 24 and (out / "summary.json").exists()


def test_a_user_class_named_like_a_builtin_is_recorded_as_the_users():
    from dockbench.benchmark import _spec_dict
    from dockbench.registry import ControllerSpec, resolve_controller

    mine = _spec_dict(ControllerSpec("pid", f"{UC}:SimplePD"))
    assert mine["kind"] == "user" and mine["summary"] == ""
    assert _spec_dict(resolve_controller("pid"))["kind"] == "baseline"


def test_a_directory_holding_only_a_lock_is_empty(tmp_path):
    """A run that failed after taking its lock and before writing anything leaves DIR/.lock:
    that directory is free for a new run, without --force."""
    out = tmp_path / "run"
    out.mkdir()
    (out / ".lock").write_text("")
    r = cli("run", "--suite", "smoke", "--controllers", f"{UC}:SimplePD", "--episodes", "1", "--workers", "0",
            "--out", str(out))
    assert r.returncode == 0, r.stderr


def test_two_runs_started_in_one_second_get_two_directories(tmp_path, monkeypatch):
    """Another run takes the default directory between this run's check and its lock: this run
    moves on to <name>-2; with an explicit --out it is refused, and nothing of the other is touched."""
    import types

    from dockbench import benchmark, rundir
    from dockbench.benchmark import RunOptions, run_benchmark
    from dockbench.errors import RunDirectoryError

    monkeypatch.chdir(tmp_path)  # default_out_dir is runs/<suite>-<time> here
    monkeypatch.setattr(rundir, "time", types.SimpleNamespace(strftime=lambda fmt: "20261212-000000"))
    taken = Path("runs") / "smoke-20261212-000000"
    original = benchmark.check_out_dir

    def check_then_race(out, **kw):
        original(out, **kw)
        out.mkdir(parents=True, exist_ok=True)
        (out / "manifest.json").write_text("{}")  # the other run's

    monkeypatch.setattr(benchmark, "check_out_dir", check_then_race)
    opts = dict(suite="smoke", controllers=f"{UC}:SimplePD", episodes=1, workers=0, progress=False)
    out, _ = run_benchmark(RunOptions(**opts))
    assert out == taken.with_name(taken.name + "-2") and (out / "summary.json").exists()
    assert (taken / "manifest.json").read_text() == "{}"
    with pytest.raises(RunDirectoryError, match="is in use by another dockbench run"):
        run_benchmark(RunOptions(**opts, out=str(tmp_path / "mine")))


def test_the_run_directory_stays_locked_while_reports_and_check_are_written(tmp_path, monkeypatch):
    """`dockbench run` writes its reports and check.json into the run directory after the
    episodes: another run's --force or --resume must not get the directory in between."""
    import dockbench.reports
    from dockbench import benchmark

    out = tmp_path / "run"
    seen = []

    def build_reports(run_dir, formats):
        try:
            handle = benchmark._lock(Path(run_dir))
        except benchmark._Taken:
            seen.append("locked")
        else:
            handle.close()
            seen.append("free")
        return []

    monkeypatch.setattr(dockbench.reports, "build_reports", build_reports)
    assert main(["run", "--suite", "smoke", "--controllers", f"{UC}:SimplePD", "--episodes", "1",
                 "--workers", "0", "--out", str(out), "--no-progress"]) == 0
    assert seen == ["locked"]
    handle = benchmark._lock(out)  # and free once the command is done
    handle.close()


def test_a_ray_task_is_not_charged_for_waiting_behind_others():
    """The Ray driver's deadline: a task's clock starts when it is among the oldest `cpus`
    pending tasks, not when it was submitted, so episodes queued behind long batches (a crashed
    batch's retries) are not cancelled for the wait; a running task that overruns is, once."""
    from dockbench.raybackend import _TaskClock

    clock = _TaskClock(cpus=1, limit_s=10.0, startup_s=0.0)
    pending, episodes = ["big", "retry-1", "retry-2"], {"big": 3, "retry-1": 1, "retry-2": 1}
    assert clock.tick(pending, episodes, now=0.0) == []
    assert clock.tick(pending, episodes, now=25.0) == []  # big has 30 s; the others wait
    pending.remove("big")
    assert clock.finished("big") is False
    assert clock.tick(pending, episodes, now=25.0) == []  # retry-1 starts now, not at 0
    assert clock.tick(pending, episodes, now=34.0) == []
    assert clock.tick(pending, episodes, now=36.0) == ["retry-1"]  # 11 s > 10 s: cancel it
    assert clock.tick(pending, episodes, now=50.0) == []  # once; retry-2 has not started
    pending.remove("retry-1")
    assert clock.finished("retry-1") is True  # its failure is wall_timeout, not a crash
    assert clock.tick(pending, episodes, now=50.0) == []
    assert clock.tick(pending, episodes, now=61.0) == ["retry-2"]


def test_a_ray_task_is_allowed_its_workers_start_up_before_its_episodes():
    """Review of a flaky test: under load a fresh Ray worker's imports took longer than one
    episode's allowance, and healthy episodes were cancelled before they began."""
    from dockbench.raybackend import TASK_STARTUP_S, _TaskClock

    clock = _TaskClock(cpus=1, limit_s=10.0)
    assert clock.allowed_s(3) == TASK_STARTUP_S + 30.0 and TASK_STARTUP_S >= 30.0
    assert clock.tick(["t"], {"t": 1}, now=0.0) == []
    assert clock.tick(["t"], {"t": 1}, now=10.0 + TASK_STARTUP_S - 1.0) == []
    assert clock.tick(["t"], {"t": 1}, now=10.0 + TASK_STARTUP_S + 1.0) == ["t"]


@pytest.mark.parametrize("workers", ["0", "1"])
def test_what_a_controller_prints_goes_to_stderr(tmp_path, workers):
    """`dockbench run > board.txt`: stdout is the leaderboard and the closing lines; a
    controller's prints (Python's or a C library's) go to stderr, for any worker count."""
    env = {k: v for k, v in ENV.items() if k != "PYTHONUNBUFFERED"}  # C's stdout is then buffered
    r = subprocess.run([sys.executable, "-m", "dockbench.cli", "run", "--suite", "smoke", "--controllers",
                        f"{UC}:Chatty", "--episodes", "1", "--workers", workers, "--out", str(tmp_path / "run"),
                        "--no-progress", "--no-report"], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "chatty python" not in r.stdout and "chatty libc" not in r.stdout, r.stdout
    assert "run directory:" in r.stdout and "chatty python t=0.00" in r.stderr and "chatty libc" in r.stderr


def test_stdout_comes_back_even_when_stderr_is_broken(monkeypatch):
    """The redirect restores file descriptor 1 and leaks none, even if flushing stderr fails
    (a closed pipe) or the run raises."""
    import io

    from dockbench.harness import _stdout_to_stderr

    class BrokenPipe(io.StringIO):
        def flush(self):
            raise BrokenPipeError

    def fd_state():
        return os.fstat(1).st_ino, len(os.listdir("/proc/self/fd"))

    before = fd_state()
    monkeypatch.setattr(sys, "stderr", BrokenPipe())
    with pytest.raises(KeyError), _stdout_to_stderr():
        assert os.fstat(1).st_ino == os.fstat(2).st_ino
        raise KeyError("the run failed")
    assert fd_state() == before


@pytest.mark.parametrize("workers", ["0", "1"])
def test_scenario_facts_come_with_the_episodes(tmp_path, workers):
    """The store's scenario facts are made where each scenario is built for its episodes (not
    built a second time by the driver), one row per scenario, equal to Scenario.metadata; an
    episode that killed its worker gets its scenario's facts from the driver."""
    from dockbench.scenarios import make_scenario
    from dockbench.suites import load_suite

    out = tmp_path / "run"
    ids = f"{UC}:SimplePD" if workers == "0" else f"{UC}:CrashesWorker"  # (it kills its process)
    assert main(["run", "--suite", "smoke", "--controllers", ids, "--episodes", "3", "--workers", workers,
                 "--out", str(out), "--no-progress", "--no-report"]) == 0
    with ResultStore(out / "results.sqlite", readonly=True) as s:
        stored, episodes = s.scenarios(), s.episodes()
    assert workers == "0" or any(r["failure_reason"] == "worker_crash" for r in episodes)
    suite = load_suite("smoke")
    expected = [{"condition": c, "scenario": i, "split": "eval", **make_scenario(suite, c, i).metadata()}
                for c in ("ss3", "ss5") for i in range(3)]
    assert stored == expected


def test_an_interrupted_run_stores_facts_with_every_episode(tmp_path, monkeypatch):
    """Ctrl-C right after the driver stored a crashed worker's episode (a row no process that
    built the scenario sent): that episode's scenario has its facts already."""
    from dockbench import store as store_mod

    original = store_mod.ResultStore.add_episode

    def add_episode(self, row, *args, **kwargs):
        stored = original(self, row, *args, **kwargs)
        if row.get("failure_reason") == "worker_crash":
            raise KeyboardInterrupt
        return stored

    monkeypatch.setattr(store_mod.ResultStore, "add_episode", add_episode)
    out = tmp_path / "run"
    assert main(["run", "--suite", "smoke", "--controllers", f"{UC}:CrashesWorker", "--episodes", "3",
                 "--workers", "1", "--out", str(out), "--no-progress", "--no-report"]) == 130
    with ResultStore(out / "results.sqlite", readonly=True) as s:
        episodes = {(r["condition"], r["scenario"]): r["failure_reason"] for r in s.episodes()}
        facts = {(r["condition"], r["scenario"]) for r in s.scenarios()}
    assert "worker_crash" in episodes.values() and set(episodes) <= facts


def test_batches_that_mix_cached_and_new_scenarios_survive_cache_eviction(smoke_suite, monkeypatch):
    """A batch's new scenarios go into the process's scenario cache and can evict others of
    the same batch: those must still be returned (review finding: a KeyError killed the run
    once a process had seen more scenarios than the cache holds)."""
    from dockbench.harness import WorkItem, _Runner, run_items
    from dockbench.registry import resolve_controller
    from dockbench.scenarios import make_scenario, scenario_keys

    monkeypatch.setattr(_Runner, "_SCENARIO_CACHE", 4)
    runner = _Runner(smoke_suite, [], facts=True)
    keys = scenario_keys(smoke_suite, episodes=4)  # 8 keys, cache of 4
    runner.scenarios(keys[:4])
    got = runner.scenarios(keys[::-1])  # four cached ones first, then four new ones evicting them
    assert [sc.key for sc in got] == keys[::-1]
    assert [sc.deck.phases_rad.tobytes() for sc in got] == \
        [make_scenario(smoke_suite, k.condition, k.index).deck.phases_rad.tobytes() for k in keys[::-1]]

    specs = [resolve_controller("lqr"), resolve_controller("pid")]
    items = [WorkItem(c, k, False) for c in range(2) for k in keys]

    def rows(batch_size):
        out = []
        run_items(smoke_suite, specs, items, out.append, workers=0, batchable={0, 1}, batch_size=batch_size)
        return sorted((r.controller, r.condition, r.scenario, r.impact_velocity_mps, r.steps) for r in out)

    small_cache = rows(3)
    monkeypatch.setattr(_Runner, "_SCENARIO_CACHE", 1024)
    assert small_cache == rows(3) and len(small_cache) == 16


def test_a_run_spares_the_objects_it_started_with_from_the_collector(smoke_suite):
    """A full collection walks every tracked object (~200 000 after the imports; ~130 ms on
    the 2-core VM, a fifth of a 1600-episode LQR run): run_items freezes what exists when it
    starts and unfreezes it at the end, and leaves a caller's own freeze alone."""
    import gc

    from dockbench.harness import WorkItem, run_items
    from dockbench.registry import resolve_controller
    from dockbench.scenarios import scenario_keys

    specs = [resolve_controller(f"{UC}:SimplePD")]
    items = [WorkItem(0, k) for k in scenario_keys(smoke_suite, episodes=2)]
    assert gc.get_freeze_count() == 0
    seen: list[int] = []
    run_items(smoke_suite, specs, items, lambda r: seen.append(gc.get_freeze_count()), workers=0)
    assert len(seen) == len(items) and min(seen) > 10_000  # the interpreter's and the imports' objects
    assert gc.get_freeze_count() == 0
    gc.freeze()
    try:
        mine = gc.get_freeze_count()
        run_items(smoke_suite, specs, items, lambda r: None, workers=0)
        # not unfrozen, nothing added (frozen objects that reference counting frees leave it)
        assert mine - 100 <= gc.get_freeze_count() <= mine
    finally:
        gc.unfreeze()


def test_a_worker_spares_its_imports_from_the_collector(smoke_suite):
    from dockbench.harness import run_items
    from tests.fixtures.user_controllers import frozen_counts

    assert min(frozen_counts(run_items, smoke_suite)) > 10_000


def test_workers_are_forked_from_a_server_that_loaded_the_kernels(smoke_suite):
    """The fork server imports dockbench.workerinit (the harness and the compiled kernels),
    so a worker does not load numba and the kernels itself (~0.45 s per worker)."""
    import multiprocessing as mp

    from dockbench.harness import run_items
    from tests.fixtures.user_controllers import worker_reports

    if "forkserver" not in mp.get_all_start_methods():
        pytest.skip("no forkserver start method here (workers are spawned)")
    assert worker_reports(run_items, smoke_suite, "ReportsPreloaded") == [1] * len(smoke_suite.conditions)


def test_the_fork_server_freezes_what_it_loaded_before_it_forks():
    """What dockbench.workerinit loads is frozen (gc.freeze) in the fork server, so a worker's
    collections neither walk it nor copy its pages by writing to object headers."""
    code = ("import gc; n = gc.get_freeze_count(); import dockbench.workerinit; "
            "print(n, gc.get_freeze_count(), len(gc.get_objects()))")
    before, frozen, left = map(int, subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                                                   text=True).stdout.split())
    assert before == 0 and frozen > 50_000 and left < frozen / 10
