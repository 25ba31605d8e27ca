"""A run directory is data: what ``--resume`` and ``--force`` may take from it.

A run directory may have been downloaded as a CI artifact that someone else made. Resuming
it must never run code its manifest names, nor load a pickle the user did not allow on this
command line; replacing it (``--force``) must never delete anything dockbench did not write.
Every case below exits 2 with one line, runs nothing (a marker file a payload would create
stays absent) and leaves the directory as it was.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest

from tests.test_bad_inputs import ENV, UC, _sb3_zip, assert_clean_failure, run, snapshot

MARKER = "PAYLOAD-RAN"


@pytest.fixture(scope="module")
def pid_run(tmp_path_factory):
    """A finished one-episode run of the built-in pid (a registry id, resumable from its manifest)."""
    out = tmp_path_factory.mktemp("trust") / "run"
    r = run(["run", "--suite", "smoke", "--controllers", "pid", "--episodes", "1", "--workers", "0",
             "--out", str(out), "--no-report", "--no-progress"], out.parent)
    assert r.returncode == 0, r.stderr
    return out


def _copy_with(run_dir, tmp_path, edit):
    """A copy of ``run_dir`` whose manifest's first controller was changed by ``edit(entry)``."""
    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    edit(manifest["controllers"][0])
    (copy / "manifest.json").write_text(json.dumps(manifest))
    return copy


def _episodes(run_dir) -> int:
    import sqlite3

    db = sqlite3.connect(run_dir / "results.sqlite")
    try:
        return db.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]
    finally:
        db.close()


def _forget_one_episode(run_dir) -> int:
    """Delete one stored episode (so a resume has work to do); returns the count before."""
    import sqlite3

    total = _episodes(run_dir)
    db = sqlite3.connect(run_dir / "results.sqlite")
    with db:
        db.execute("DELETE FROM episodes WHERE rowid = (SELECT MAX(rowid) FROM episodes)")
    db.close()
    assert _episodes(run_dir) == total - 1
    return total


def _marker_args(tmp_path):
    return {"args": [sys.executable, "-c", f"open({str(tmp_path / MARKER)!r}, 'w')"]}


RESUME_CASES = [
    ("subprocess-run", lambda e, t: e.update(target="subprocess:run", options=_marker_args(t)),
     "names controller 'pid' by the code reference 'subprocess:run', which is not a registered controller"),
    ("os-system", lambda e, t: e.update(target="os:system",
                                        options={"command": f"touch {t / MARKER}"}),
     "by the code reference 'os:system', which is not a registered controller"),
    ("user-class", lambda e, t: e.update(target=f"{UC}:SimplePD", kind="user"),
     f"by the code reference '{UC}:SimplePD', which is not a registered controller"),
    ("builtin-with-options", lambda e, t: e.update(options={"kp": 1e9}),
     "controller 'pid' has options ['kp']; a resumed run takes only a policy file's path"),
    ("options-not-a-table", lambda e, t: e.update(options=["policy_path"]),
     "controller 'pid' has options list"),
    ("policy-path-without-label", lambda e, t: e.update(options={"policy_path": str(t / "p.npz")}),
     "controller 'pid' has options ['policy_path']"),
]


@pytest.mark.parametrize("name,edit,message", RESUME_CASES, ids=[c[0] for c in RESUME_CASES])
def test_resume_never_runs_code_a_manifest_names(pid_run, tmp_path, name, edit, message):
    copy = _copy_with(pid_run, tmp_path, lambda e: edit(e, tmp_path))
    before = snapshot(copy)
    assert_clean_failure(run(["run", "--out", str(copy), "--resume"], tmp_path), message)
    assert not (tmp_path / MARKER).exists()
    assert snapshot(copy) == before


def test_the_marker_payload_is_live(tmp_path):
    """The marker check above means something: these options do run a command when called."""
    subprocess.run(**_marker_args(tmp_path), check=True)
    assert (tmp_path / MARKER).exists()


def test_resume_never_reads_trust_model_from_the_manifest(tmp_path):
    """A manifest whose options say trust_model and point policy_path at a pickled model: the
    pickle is refused (--trust-model was not given on this command line), nothing unpickled."""
    out = tmp_path / "run"
    r = run(["run", "--suite", "smoke", "--controllers", "pid", "--episodes", "1", "--workers", "0",
             "--out", str(out), "--no-report", "--no-progress"], tmp_path)
    assert r.returncode == 0, r.stderr
    model = _sb3_zip(tmp_path / "model")  # its pickle creates tmp_path/model/UNPICKLED

    def edit(e):
        e.update(id="ppo@model", target="dockbench.agents.policy:ppo", kind="agent",
                 options={"policy_path": str(model), "trust_model": True}, trust_model=True)

    copy = _copy_with(out, tmp_path, edit)
    before = snapshot(copy)
    assert_clean_failure(run(["run", "--out", str(copy), "--resume"], tmp_path),
                         "model.zip is a pickled stable-baselines3 model")
    assert not (tmp_path / "model" / "UNPICKLED").exists()
    assert snapshot(copy) == before


def test_a_user_controller_resumes_when_named_again(tmp_path):
    """The manifest's module:attr is refused alone, and resumes when the user names it on the
    command line (the code is then the user's choice, and must still be the run's)."""
    out = tmp_path / "run"
    base = ["run", "--workers", "0", "--out", str(out), "--no-report", "--no-progress"]
    r = run([*base, "--suite", "smoke", "--controllers", f"{UC}:SimplePD", "--episodes", "2"], tmp_path)
    assert r.returncode == 0, r.stderr
    total = _forget_one_episode(out)
    assert_clean_failure(run([*base, "--resume"], tmp_path), "name every controller again with --controllers")
    r = run([*base, "--resume", "--controllers", f"{UC}:SimplePD"], tmp_path)
    assert r.returncode == 0, r.stderr
    assert _episodes(out) == total


def test_a_registry_id_still_resumes_from_its_manifest(pid_run, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(pid_run, copy)
    total = _forget_one_episode(copy)
    r = run(["run", "--out", str(copy), "--resume", "--no-report", "--no-progress"], tmp_path)
    assert r.returncode == 0, r.stderr
    assert _episodes(copy) == total


def test_a_builtin_is_refused_before_it_is_called(tmp_path):
    """``os:system`` named on the command line is no controller factory: refused before any call
    (it would otherwise be called with no arguments, and a misnamed reference must never run)."""
    assert_clean_failure(run(["run", "--suite", "smoke", "--controllers", "os:system", "--out",
                              str(tmp_path / "out")], tmp_path), "'os:system' is not a class or factory")
    assert not (tmp_path / "out").exists()


def test_a_class_without_act_is_never_instantiated(tmp_path):
    """The class is checked before it is called: its __init__ (which would write the marker) never runs."""
    mod = tmp_path / "noact.py"
    mod.write_text(f"class NoAct:\n    def __init__(self):\n        open({str(tmp_path / MARKER)!r}, 'w')\n"
                   "    def reset(self, spec):\n        pass\n")
    env = {**ENV, "PYTHONPATH": f"{tmp_path}{os.pathsep}{ENV['PYTHONPATH']}"}
    r = subprocess.run([sys.executable, "-m", "dockbench.cli", "run", "--suite", "smoke", "--controllers",
                        "noact:NoAct", "--out", str(tmp_path / "out")], capture_output=True, text=True,
                       cwd=tmp_path, env=env, timeout=120)
    assert_clean_failure(r, "'noact:NoAct' is a class without a callable act()")
    assert not (tmp_path / MARKER).exists()


# -- --force removes only what dockbench wrote -------------------------------------------------
def _user_dir_as_report(d):
    (d / "report.html").mkdir()
    (d / "report.html" / "thesis.txt").write_text("three years of work")


def _user_dot_file(d):
    (d / ".notes.tmp").write_text("my notes")


def _link_as_summary(d):
    (d.parent / "precious.txt").write_text("keep")
    (d / "summary.json").unlink()
    (d / "summary.json").symlink_to(d.parent / "precious.txt")


def _fifo_as_check(d):
    os.mkfifo(d / "check.json")


FORCE_CASES = [
    ("directory-named-like-a-report", _user_dir_as_report, "report.html"),
    ("dot-file", _user_dot_file, ".notes.tmp"),
    ("link-named-like-a-summary", _link_as_summary, "summary.json"),
    ("fifo-named-like-check-json", _fifo_as_check, "check.json"),
]


@pytest.mark.parametrize("name,plant,shown", FORCE_CASES, ids=[c[0] for c in FORCE_CASES])
def test_force_refuses_what_dockbench_did_not_write(pid_run, tmp_path, name, plant, shown):
    copy = tmp_path / "copy"
    shutil.copytree(pid_run, copy)
    plant(copy)
    before = {p.name: p.lstat().st_mode for p in copy.iterdir()}
    r = run(["run", "--suite", "smoke", "--controllers", "pid", "--episodes", "1", "--workers", "0",
             "--out", str(copy), "--force", "--no-report", "--no-progress"], tmp_path)
    assert_clean_failure(r, f"--force replaces a dockbench run, but {copy} also holds")
    assert shown in r.stderr
    assert {p.name: p.lstat().st_mode for p in copy.iterdir()} == before
    if name == "directory-named-like-a-report":
        assert (copy / "report.html" / "thesis.txt").read_text() == "three years of work"
    if name == "link-named-like-a-summary":
        assert (tmp_path / "precious.txt").read_text() == "keep"


def test_force_replaces_dockbench_files_and_its_temporaries(pid_run, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(pid_run, copy)
    (copy / ".summary.json.ab12cd_3.tmp").write_text("{")  # an atomic write a crash left behind
    r = run(["run", "--suite", "smoke", "--controllers", "pid", "--episodes", "1", "--workers", "0",
             "--out", str(copy), "--force", "--no-report", "--no-progress"], tmp_path)
    assert r.returncode == 0, r.stderr
    assert not (copy / ".summary.json.ab12cd_3.tmp").exists()
    assert json.loads((copy / "summary.json").read_text())["controllers"]["pid"]["episodes"] >= 1
