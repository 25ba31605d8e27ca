"""User controllers that misbehave outside ``act()`` -- print, end their process, hang, leave
threads, change what they are handed -- or return what is not a number, and signals to a
running ``dockbench run``: none of it may corrupt the run's verdict, its stdout (the
leaderboard) or its exit status. Each case is a real ``dockbench`` process."""

from __future__ import annotations

import os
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
