"""A catalogue of malformed inputs: each exits 2 with one line naming the field or file, no
traceback, and nothing written or overwritten."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
UC = "tests.fixtures.user_controllers"
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}

GOOD_SUITE = """
[suite]
name = "mini"
seed = 1
episodes = 2
[[conditions]]
name = "ss4"
hs_m = 2.0
tp_s = 8.0
"""


def _suite_with(old: str, new: str) -> str:
    assert old in GOOD_SUITE
    return GOOD_SUITE.replace(old, new)


SUITE_CASES = [
    ("empty", "", "missing [suite] table"),
    ("garbage", b"\x00\xff\xfe\x9c binary", "is not UTF-8 text"),
    ("bad-toml", "[suite\nname = 'x'", "is not valid TOML"),
    ("hs-negative", _suite_with("hs_m = 2.0", "hs_m = -2.0"), "conditions[ss4].hs_m must be > 0 m, got -2.0"),
    ("tp-nan", _suite_with("tp_s = 8.0", "tp_s = nan"), "conditions[ss4].tp_s must be a finite number s, got nan"),
    ("gamma-string", _suite_with("tp_s = 8.0", "tp_s = 8.0\ngamma = 'high'"),
     "conditions[ss4].gamma must be a number, got str 'high'"),
    ("episodes-huge", _suite_with("episodes = 2", "episodes = 1000000000"), "suite.episodes must be <= 1e+06"),
    ("typo-key", _suite_with("hs_m = 2.0", "hs = 2.0"), "unknown key 'hs' in conditions[ss4]"),
    ("typo-section", GOOD_SUITE + "\n[sensor]\nheight_noise_m = 0.1\n", "unknown section 'sensor'"),
    ("duplicate-condition", GOOD_SUITE + "\n[[conditions]]\nname = 'ss4'\nhs_m = 1.0\ntp_s = 6.0\n",
     "duplicate condition name 'ss4'"),
    ("no-conditions", "[suite]\nname = 'x'\n", "needs at least one [[conditions]]"),
    ("dt-zero", GOOD_SUITE + "\n[dynamics]\ndt_s = 0.0\n", "dynamics.dt_s must be > 0 s, got 0.0"),
    ("thrust-inverted", GOOD_SUITE + "\n[dynamics]\nu_min_mps2 = 15.0\nu_max_mps2 = 12.0\n",
     "dynamics.u_min_mps2 must be < u_max_mps2"),
    ("height-reversed", GOOD_SUITE + "\n[initial]\nheight_m = [5.0, 2.0]\n", "initial.height_m must be [low, high]"),
    ("too-many-steps", GOOD_SUITE + "\n[dynamics]\ndt_s = 0.001\n[success]\ntime_limit_s = 3600.0\n",
     "must be <= 1e6 steps"),
    ("condition-path", _suite_with('name = "ss4"', 'name = "../../etc"'),
     "conditions[../../etc].name must be 1-64 characters"),
    ("latency-negative", GOOD_SUITE + "\n[sensors]\nlatency_steps = -1\n", "sensors.latency_steps must be >= 0"),
    ("start-above-box", GOOD_SUITE + "\n[initial]\nheight_m = [40.0, 40.0]\n",
     "initial.height_m must stay below success.max_height_m"),
    ("wrong-type-table", GOOD_SUITE + "\n[dynamics]\nmass_kg = [1.0]\n", "dynamics.mass_kg must be a number, got list"),
]


def run(args, cwd):
    return subprocess.run([sys.executable, "-m", "dockbench.cli", *args], capture_output=True, text=True,
                          cwd=cwd, env=ENV, timeout=120)


def snapshot(path: Path) -> dict[str, str]:
    return {str(p.relative_to(path)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(path.rglob("*")) if p.is_file()}


def assert_clean_failure(r, message):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("dockbench: error: ") and message in lines[0], lines[0]
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("name,text,message", SUITE_CASES, ids=[c[0] for c in SUITE_CASES])
def test_bad_suite_files(tmp_path, name, text, message):
    p = tmp_path / "suite.toml"
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    before = snapshot(tmp_path)
    r = run(["run", "--suite", str(p), "--controllers", f"{UC}:SimplePD", "--out", str(tmp_path / "out")], tmp_path)
    assert_clean_failure(r, message)
    assert snapshot(tmp_path) == before  # nothing written, nothing touched


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bad") / "run"
    r = run(["run", "--suite", "smoke", "--controllers", f"{UC}:SimplePD", "--episodes", "2", "--workers", "0",
             "--out", str(out), "--no-report", "--no-progress"], out.parent)
    assert r.returncode == 0, r.stderr
    return out


THRESHOLD_CASES = [
    ("empty", "", "has no bounds"),
    ("garbage", b"\x89PNG\x00\x00", "is not a UTF-8 text file"),
    ("unknown-controller", "[lqr]\nsuccess_rate = { min = 0.9 }\n", "controller 'lqr' is not in this run"),
    ("unknown-metric", "[simple-pd]\nimpact = { max = 0.4 }\n", "unknown metric 'impact'"),
    ("nan-bound", "[simple-pd]\nsuccess_rate = { min = nan }\n", "success_rate.min must be a finite number"),
    ("bare-number", "[simple-pd]\nsuccess_rate = 0.9\n", "must be a table like { max = 0.4 }"),
    ("use-ci-not-bool", "[simple-pd]\nsuccess_rate = { min = 0.9, use_ci = 'yes' }\n", "use_ci must be true or false"),
]


@pytest.mark.parametrize("name,text,message", THRESHOLD_CASES, ids=[c[0] for c in THRESHOLD_CASES])
def test_bad_threshold_files(finished_run, tmp_path, name, text, message):
    t = tmp_path / "t.toml"
    t.write_bytes(text if isinstance(text, bytes) else text.encode())
    before = snapshot(finished_run)
    assert_clean_failure(run(["check", str(finished_run), "--thresholds", str(t)], tmp_path), message)
    assert snapshot(finished_run) == before


CLI_CASES = [
    ("episodes-zero", ["run", "--suite", "smoke", "--episodes", "0"], "--episodes must be an integer in [1, 1000000]"),
    ("workers-negative", ["run", "--suite", "smoke", "--workers", "-1"], "--workers must be in [0, 256]"),
    ("seed-negative", ["run", "--suite", "smoke", "--seed", "-5"], "--seed must be an integer in [0, 2^63-1]"),
    ("unknown-controller", ["run", "--suite", "smoke", "--controllers", "pdi"], "unknown controller 'pdi'"),
    ("not-callable", ["run", "--suite", "smoke", "--controllers", "math:pi"], "'math:pi' is not a class or factory"),
    ("no-attr", ["run", "--suite", "smoke", "--controllers", "math:nope"], "module 'math' has no attribute 'nope'"),
    ("not-a-controller", ["run", "--suite", "smoke", "--controllers", "collections:OrderedDict"],
     "without a callable reset()"),
    ("duplicate-controller", ["run", "--suite", "smoke", "--controllers", f"{UC}:SimplePD,{UC}:SimplePD"],
     "--controllers names 'simple-pd' twice"),
    ("missing-policy", ["run", "--suite", "smoke", "--controllers", "ppo=/nonexistent/p.npz"],
     "policy file for 'ppo' not found"),
    ("resume-without-out", ["run", "--suite", "smoke", "--resume"], "--resume needs --out DIR"),
    ("waves-duration", ["waves", "--hs-m", "2", "--tp-s", "8", "--duration-s", "1"], "--duration-s must be in [60, 36000]"),
    ("check-nothing", ["check", "."], "needs --thresholds FILE and/or --baseline DIR"),
    ("tolerance-text", ["check", ".", "--baseline", ".", "--tolerance", "lots"], "not a dockbench run directory"),
]


@pytest.mark.parametrize("name,args,message", CLI_CASES, ids=[c[0] for c in CLI_CASES])
def test_bad_cli_arguments(tmp_path, name, args, message):
    if args[0] == "run" and "--out" not in args and "--resume" not in args:
        args = [*args, "--out", str(tmp_path / "out")]
    assert_clean_failure(run(args, tmp_path), message)
    assert not (tmp_path / "out").exists() and not (tmp_path / "runs").exists()


def test_out_is_a_file(tmp_path):
    f = tmp_path / "file.txt"
    f.write_text("keep me")
    assert_clean_failure(run(["run", "--suite", "smoke", "--controllers", f"{UC}:SimplePD", "--out", str(f)], tmp_path),
                         "exists and is not a directory")
    assert f.read_text() == "keep me"


def test_resume_with_another_suite(finished_run, tmp_path):
    before = snapshot(finished_run)
    assert_clean_failure(run(["run", "--suite", "paper", "--out", str(finished_run), "--resume"], tmp_path),
                         "was made by suite 'smoke' with other settings")
    assert_clean_failure(run(["run", "--suite", "smoke", "--seed", "9", "--out", str(finished_run), "--resume"],
                             tmp_path), "with other settings")
    assert snapshot(finished_run) == before


def test_truncated_store_on_resume(finished_run, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(finished_run, copy)
    db = copy / "results.sqlite"
    db.write_bytes(db.read_bytes()[:1000])
    for extra in ("results.sqlite-wal", "results.sqlite-shm"):
        (copy / extra).unlink(missing_ok=True)
    before = snapshot(copy)
    assert_clean_failure(run(["run", "--out", str(copy), "--resume"], tmp_path), "is not a readable dockbench results store")
    assert snapshot(copy) == before


def test_damaged_manifest(finished_run, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(finished_run, copy)
    (copy / "manifest.json").write_text("{not json")
    assert_clean_failure(run(["run", "--out", str(copy), "--resume"], tmp_path), "manifest.json is not valid JSON")
    assert_clean_failure(run(["check", str(copy), "--thresholds", "x.toml"], tmp_path), "is not valid JSON")
    assert_clean_failure(run(["export", str(copy)], tmp_path), "is not valid JSON")


def test_not_a_run_directory(tmp_path):
    assert_clean_failure(run(["export", str(tmp_path)], tmp_path), "is not a dockbench run directory")
    assert_clean_failure(run(["check", str(tmp_path / "nope"), "--thresholds", "t.toml"], tmp_path),
                         "run directory not found")


def _mount_tmpfs(path: Path, options: str) -> bool:
    path.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True)
    return r.returncode == 0


def test_read_only_output_directory(tmp_path):
    ro = tmp_path / "ro"
    if not _mount_tmpfs(ro, "ro,size=1m"):
        pytest.skip("cannot mount a read-only tmpfs here (needs root)")
    try:
        assert_clean_failure(run(["run", "--suite", "smoke", "--controllers", f"{UC}:SimplePD",
                                  "--out", str(ro / "out")], tmp_path), "is not writable")
    finally:
        subprocess.run(["umount", "-l", str(ro)])


def test_disk_full_gives_a_clear_error_and_an_intact_store(tmp_path):
    import sqlite3

    tiny = tmp_path / "tiny"
    if not _mount_tmpfs(tiny, "size=256k"):
        pytest.skip("cannot mount a small tmpfs here (needs root)")
    try:
        out = tiny / "out"
        r = run(["run", "--suite", "smoke", "--controllers", f"{UC}:SimplePD", "--episodes", "300",
                 "--workers", "0", "--out", str(out), "--no-report", "--no-progress"], tmp_path)
        assert_clean_failure(r, "database or disk is full; the episodes stored so far are intact")
        db = sqlite3.connect(out / "results.sqlite")
        try:
            assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
            assert db.execute("SELECT COUNT(*) FROM episodes").fetchone()[0] > 0
        finally:
            db.close()
        assert not (out / "summary.json").exists()
    finally:
        subprocess.run(["umount", "-l", str(tiny)])
