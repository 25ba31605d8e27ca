"""User controllers that misbehave outside ``act()`` -- print, end their process, hang, leave
threads, change what they are handed -- or return what is not a number, and signals to a
running ``dockbench run``: none of it may corrupt the run's verdict, its stdout (the
leaderboard) or its exit status. Each case is a real ``dockbench`` process."""

from __future__ import annotations

import os
import shlex
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.fixtures.misbehaving_controllers import MARKER
from tests.test_bad_inputs import ENV, GOOD_SUITE, ROOT, UC, assert_clean_failure, snapshot
from tests.test_harness import comparable_rows

MC = "tests.fixtures.misbehaving_controllers"
FAST_SUITE = GOOD_SUITE + "\n[success]\nwall_time_limit_s = 1.0\n"
"""Two episodes; a step of a controller's probe may take 1.0 x 1.5 + 5 = 6.5 s."""
QUIET = ["--no-report", "--no-progress"]


def run(args, cwd, *, timeout=120, **env):
    return subprocess.run([sys.executable, "-m", "dockbench.cli", *args], capture_output=True, text=True,
                          cwd=cwd, env={**ENV, **env}, timeout=timeout)


def fast_suite(tmp_path: Path) -> str:
    p = tmp_path / "fast.toml"
    p.write_text(FAST_SUITE)
    return str(p)


def episodes(out: Path) -> dict[str, list[dict]]:
    by: dict[str, list[dict]] = {}
    for r in comparable_rows(out):
        by.setdefault(r["controller"], []).append(r)
    return by


# -- what a controller prints is not the leaderboard's ----------------------------------------
@pytest.mark.parametrize("controller,env,where", [
    ("Plain", {"MISBEHAVE_AT_IMPORT": "print"}, "at import"),
    ("PrintsInInit", {}, "in __init__"),
    ("PrintsInConfig", {}, "in config()"),
], ids=["import", "init", "config"])
def test_what_a_controller_prints_goes_to_stderr(tmp_path, controller, env, where):
    """`dockbench run ... > board.txt`: stdout holds the leaderboard and nothing a controller
    printed while it was imported, built or described -- in the driver (--workers 0) too."""
    r = run(["run", "--suite", fast_suite(tmp_path), "--controllers", f"{MC}:{controller}", "--workers", "0",
             "--out", str(tmp_path / "out"), *QUIET], tmp_path, **env)
    assert r.returncode == 0, r.stderr
    assert MARKER not in r.stdout, r.stdout
    assert f"{MARKER} {where}" in r.stderr
    assert r.stdout.lstrip().startswith("dockbench - mini"), r.stdout[:200]


# -- a controller that ends, hangs or keeps the process -----------------------------------------
@pytest.mark.parametrize("controller,env,extra,message", [
    ("Plain", {"MISBEHAVE_AT_IMPORT": "exit"}, ["--check", "gate.toml"],
     f"controller {MC}:Plain: the process that loads it ended (exit status 0) while importing it"),
    ("ExitsInAct", {}, ["--workers", "0"],
     "the process that loads it ended (exit status 0) while calling reset() and act() on a first observation"),
], ids=["exit-at-import-with-check", "exit-in-act-workers-0"])
def test_a_controller_that_ends_its_process_is_bad_input(tmp_path, controller, env, extra, message):
    """os._exit(0) at import made `dockbench run --check FILE` exit 0 with nothing written --
    a pass, to a CI gate. It is probed in a process of its own: exit 2, nothing written."""
    (tmp_path / "gate.toml").write_text("[plain-pd]\nsuccess_rate = { min = 0.0 }\n")
    before = snapshot(tmp_path)
    r = run(["run", "--suite", fast_suite(tmp_path), "--controllers", f"{MC}:{controller}", *extra,
             "--out", str(tmp_path / "out"), *QUIET], tmp_path, **env)
    assert_clean_failure(r, message)
    assert not (tmp_path / "out").exists()
    assert {k: v for k, v in snapshot(tmp_path).items() if k != "fast.toml"} == before


def test_a_hanging_constructor_is_stopped_at_the_suites_deadline(tmp_path):
    """A sleeping __init__ hung validation forever; now its probe is killed after the suite's
    deadline for one episode (here 1.0 x 1.5 + 5 = 6.5 s), and the error says how to raise it."""
    start = time.monotonic()
    r = run(["run", "--suite", fast_suite(tmp_path), "--controllers", f"{MC}:SleepsInInit",
             "--out", str(tmp_path / "out"), *QUIET], tmp_path, timeout=60)
    assert_clean_failure(r, "controller 'sleeps-in-init' (tests.fixtures.misbehaving_controllers:SleepsInInit): "
                            "building it took longer than 6.5 s")
    assert "raise success.wall_time_limit_s" in r.stderr
    assert time.monotonic() - start < 40
    assert not (tmp_path / "out").exists()


def test_a_thread_left_running_does_not_keep_the_run_alive(tmp_path):
    """A non-daemon thread started at import kept `dockbench run` from exiting after its
    summary. In worker processes (which end without waiting for it) the run ends."""
    out = tmp_path / "out"
    start = time.monotonic()
    r = run(["run", "--suite", fast_suite(tmp_path), "--controllers", f"{MC}:Plain", "--workers", "1",
             "--out", str(out), *QUIET], tmp_path, timeout=60, MISBEHAVE_AT_IMPORT="thread")
    assert r.returncode == 0, r.stderr
    assert (out / "summary.json").exists() and len(comparable_rows(out)) == 2
    assert time.monotonic() - start < 40


def test_a_thread_left_running_is_refused_in_this_process(tmp_path):
    """--workers 0 runs controllers in the driver, where such a thread would keep the process
    alive: refused before anything is written, saying what to do."""
    r = run(["run", "--suite", fast_suite(tmp_path), "--controllers", f"{MC}:Plain", "--workers", "0",
             "--out", str(tmp_path / "out"), *QUIET], tmp_path, timeout=60, MISBEHAVE_AT_IMPORT="thread")
    assert_clean_failure(r, "'plain-pd' leaves a non-daemon thread running once imported and built ('never-ends')")
    assert "--workers 1 or more" in r.stderr
    assert not (tmp_path / "out").exists()


PROCESSES_STARTED = """
import sys
import multiprocessing.forkserver as forkserver
from dockbench.cli import main

status = main(["run", "--suite", "smoke", "--controllers", sys.argv[1], "--episodes", "1", "--workers", "0",
               "--out", sys.argv[2], "--no-report", "--no-progress"])
print(status, forkserver._forkserver._forkserver_pid is not None)
"""


def test_only_users_controllers_are_probed_in_a_process_of_their_own(tmp_path):
    """dockbench's own controllers are built in the driver as before -- a run of built-ins in
    this process (--workers 0) starts no process at all -- while a user's is probed in one
    (forked from the harness's fork server)."""
    for controllers, probed in (("pid,lqr", False), (f"{UC}:SimplePD,lqr", True)):
        r = subprocess.run([sys.executable, "-c", PROCESSES_STARTED, controllers, str(tmp_path / controllers[:3])],
                           capture_output=True, text=True, env=ENV, cwd=tmp_path, timeout=120)
        assert r.returncode == 0, r.stderr
        assert r.stdout.strip().splitlines()[-1] == f"0 {probed}", controllers


# -- what act() returns --------------------------------------------------------------------------
REFUSED = [  # (fixture, what the error says it returned)
    ("ReturnsNone", "act() returned NoneType None"),
    ("ReturnsText", "act() returned str 'thrust'"),
    ("ReturnsNumericText", "act() returned str '"),  # "9.81"-like: no longer taken for a number
    ("ReturnsTrue", "act() returned bool True"),
    ("ReturnsNumpyBool", "act() returned bool np.True_"),
    ("ReturnsTwoElementArray", "act() returned a float64 array of shape (2,)"),
    ("ReturnsComplex", "act() returned complex ("),
    ("BatchReturnsText", "act_batch() returned a <U"),
    ("BatchReturnsBools", "act_batch() returned a bool array of shape (1,)"),  # (batches of one, after the fault)
]
SAME_AS_PLAIN = ["ReturnsFloat64", "ReturnsZeroDimArray", "ReturnsOneElementArray"]
"""Return exactly SimplePD's number (as numpy's float64, a 0-d array, a one-element array)."""
ACCEPTED = ["ReturnsInt", "ReturnsNumpyInt", "ReturnsFloat32"]
"""Real numbers of other types (their rounding makes other episodes)."""


@pytest.fixture(scope="module")
def return_values_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("returns")
    names = ["Plain", *[c for c, _ in REFUSED], *SAME_AS_PLAIN, *ACCEPTED]
    out = d / "out"
    r = run(["run", "--suite", fast_suite(d), "--controllers", ",".join(f"{MC}:{n}" for n in names),
             "--workers", "0", "--out", str(out), *QUIET], d)
    assert r.returncode == 0, r.stderr
    from tests.fixtures import misbehaving_controllers as m

    rows = episodes(out)
    return {n: rows[getattr(m, n).name] for n in names}


@pytest.mark.parametrize("controller,message", REFUSED, ids=[c for c, _ in REFUSED])
def test_act_must_return_one_real_number(return_values_run, controller, message):
    """None, a string, a bool, an array of two: the episode fails as controller_error saying
    what act() returned (None and "thrust" were "returned nan"; "9.81" and True were flown)."""
    for row in return_values_run[controller]:
        assert row["failure_reason"] == "controller_error", row
        assert row["error"].startswith(message), row["error"]
        assert "at t = 0.00 s; it must return one real number" in row["error"]


def test_real_numbers_of_any_numeric_type_are_flown(return_values_run):
    """An int, a numpy number or an array holding exactly one number is the thrust it holds
    (a one-element array was "returned nan")."""
    def strip(rows):
        return [{k: v for k, v in r.items() if k != "controller"} for r in rows]

    for controller in SAME_AS_PLAIN + ACCEPTED:
        rows = return_values_run[controller]
        assert all(r["failure_reason"] not in ("controller_error", "nonfinite_action") for r in rows), rows
        assert all(r["steps"] > 10 for r in rows)
        if controller in SAME_AS_PLAIN:
            assert strip(rows) == strip(return_values_run["Plain"]), controller


# -- what a controller is handed is its own --------------------------------------------------------
def test_changing_the_nominal_plant_changes_no_other_episode(tmp_path):
    """A controller that rewrote the shared nominal PlantParams (and the reference) through
    object.__setattr__ changed the episodes of the controllers after it in the same worker."""
    a, b = tmp_path / "with", tmp_path / "without"
    others = f"{UC}:SimplePD,lqr"
    r = run(["run", "--suite", "smoke", "--episodes", "3", "--controllers", f"{MC}:MutatesNominal,{others}",
             "--workers", "1", "--out", str(a), *QUIET], tmp_path)
    assert r.returncode == 0, r.stderr
    r = run(["run", "--suite", "smoke", "--episodes", "3", "--controllers", others, "--workers", "1",
             "--out", str(b), *QUIET], tmp_path)
    assert r.returncode == 0, r.stderr
    with_mutator, without = episodes(a), episodes(b)
    assert len(with_mutator["mutates-nominal"]) == 6
    assert with_mutator["simple-pd"] == without["simple-pd"]
    assert with_mutator["lqr"] == without["lqr"]


def test_a_privileged_controller_gets_a_deck_of_its_own():
    """The exact deck handed to a privileged controller was the scenario's own record, which
    the simulation and every later controller use: replacing its phases changed their sea."""
    from dockbench.scenarios import make_scenario
    from dockbench.suites import load_suite

    suite = load_suite("smoke")
    sc = make_scenario(suite, suite.conditions[0].name, 0)
    before = sc.deck.state(2.0)
    deck = sc.episode_spec(privileged=True).deck_oracle
    assert deck.state(2.0) == before
    deck.phases_rad = deck.phases_rad + 1.0
    assert sc.deck.state(2.0) == before
    assert sc.episode_spec(privileged=True).deck_oracle.state(2.0) == before


# -- BaseException from act() in this process --------------------------------------------------------
def test_a_base_exception_from_act_fails_only_its_episode(tmp_path):
    """With --workers 0 a BaseException that is no Exception (a class of the controller's own,
    GeneratorExit) killed the run with a traceback; it is that episode's controller_error."""
    out = tmp_path / "out"
    r = run(["run", "--suite", fast_suite(tmp_path), "--controllers", f"{MC}:RaisesBaseException,"
             f"{MC}:RaisesGeneratorExit,{MC}:Plain", "--workers", "0", "--out", str(out), *QUIET], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    rows = episodes(out)
    for cid, error in (("raises-boom", "Boom: deliberately not an Exception"),
                       ("raises-generator-exit", "GeneratorExit: deliberately not an Exception")):
        assert [(x["failure_reason"], x["error"], x["steps"]) for x in rows[cid]] == [("controller_error", error, 2)] * 2
    assert len(rows["plain-pd"]) == 2 and (out / "summary.json").exists()


# -- signals ------------------------------------------------------------------------------------------
SLOW = ["run", "--suite", "smoke", "--controllers", f"{UC}:Slow", "--episodes", "5", "--workers", "2", *QUIET]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("full") / "run"
    r = run([*SLOW, "--out", str(out)], out.parent, timeout=300)
    assert r.returncode == 0, r.stderr
    return comparable_rows(out)


def _stored(db: Path) -> int:
    try:
        with sqlite3.connect(db, timeout=1) as c:
            return c.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]
    except sqlite3.Error:
        return 0


def _wait_for_episodes(proc, db: Path, n: int) -> None:
    deadline = time.monotonic() + 120
    while _stored(db) < n:
        assert proc.poll() is None, "the run ended before it could be interrupted"
        assert time.monotonic() < deadline, "no episodes stored"
        time.sleep(0.02)


@pytest.mark.parametrize("sig,to_group,status", [
    (signal.SIGTERM, False, 143), (signal.SIGTERM, True, 143), (signal.SIGINT, True, 130),
], ids=["sigterm-driver", "sigterm-group", "sigint-group"])
def test_a_signalled_run_says_how_to_resume_it(tmp_path, uninterrupted, sig, to_group, status):
    """SIGTERM (to the driver, or to the process group as a CI runner sends it) and Ctrl-C
    (SIGINT to the group) end the run with 143 / 130, the command that continues it and no
    worker's traceback; continued, its episodes are those of an uninterrupted run."""
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "dockbench.cli", *SLOW, "--out", str(out)], env=ENV, cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        _wait_for_episodes(proc, out / "results.sqlite", 2)
        if to_group:
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == status, err
    resume = f"dockbench run --out {out} --resume --controllers {UC}:Slow"  # (a run directory names no code)
    assert err.strip().splitlines()[-1] == f"dockbench: interrupted; continue with: {resume}"
    assert "Traceback" not in err and "Error" not in err, err
    stored = _stored(out / "results.sqlite")
    assert 2 <= stored < 10 and not (out / "summary.json").exists()
    r = run([*shlex.split(resume)[1:], *QUIET], tmp_path, timeout=300)  # the command as printed
    assert r.returncode == 0, r.stderr
    assert comparable_rows(out) == uninterrupted


def _children(pid: int) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = Path(f"/proc/{d}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d))
    return out


def test_sigint_to_workers_changes_no_mpc_episode(tmp_path):
    """OSQP installs a SIGINT handler of its own around each solve, over the workers' SIG_IGN,
    and stops the solve: SIGINTs sent to the workers of an MPC run (not to the driver, which
    would stop) gave solver fallbacks and other landings. Workers block SIGINT now."""
    args = ["run", "--suite", "smoke", "--controllers", "mpc", "--episodes", "6", "--workers", "1", *QUIET]
    full = tmp_path / "full"
    r = run([*args, "--out", str(full)], tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "signalled"
    proc = subprocess.Popen([sys.executable, "-m", "dockbench.cli", *args, "--out", str(out)], env=ENV, cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    sent = 0
    try:
        _wait_for_episodes(proc, out / "results.sqlite", 1)
        while proc.poll() is None:  # the fork server's children: the workers
            for pid in (g for c in _children(proc.pid) for g in _children(c)):
                try:
                    os.kill(pid, signal.SIGINT)
                    sent += 1
                except OSError:
                    pass
            time.sleep(0.005)
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert sent > 20, "too few signals reached the workers for the test to mean anything"
    assert "interrupted" not in err
    assert comparable_rows(out) == comparable_rows(full)


SOLVE_INTERRUPTED = """
import sys
from dockbench.baselines.mpc import MPCController
from dockbench.episode import run_episode
from dockbench.scenarios import make_scenario
from dockbench.suites import load_suite

suite = load_suite("smoke")
scenario = make_scenario(suite, suite.conditions[0].name, 0)
slow = MPCController(solver_settings={"eps_abs": 1e-14, "eps_rel": 1e-14, "max_iter": 2_000_000,
                                      "polishing": False})  # one solve takes seconds
slow.reset(scenario.episode_spec())  # its QP built and OSQP imported: the episode starts with a solve
print("solving", flush=True)
try:
    res = run_episode(scenario, slow, wall_time_limit_s=2.0)
except KeyboardInterrupt:
    print("interrupted", flush=True)
else:
    print(f"recorded {res.failure_reason} with {res.solver_fallbacks} fallbacks", flush=True)
"""


def test_ctrl_c_during_an_osqp_solve_stops_the_episode():
    """In the driver's own process (--workers 0) OSQP's handler took Ctrl-C for itself: the
    solve came back "interrupted", the MPC fell back and the episode went on to be recorded.
    An interrupted solve is Ctrl-C: KeyboardInterrupt, and the episode is not recorded."""
    proc = subprocess.Popen([sys.executable, "-c", SOLVE_INTERRUPTED], env=ENV, cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "solving"
        time.sleep(0.5)  # inside the first solve
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert out.strip().splitlines()[-1] == "interrupted", (out, err)  # (after OSQP's own "Solver interrupted")
