"""The Python API (``dockbench.run``, ``dockbench.load_run``, ``Run``) as a notebook uses it."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import dockbench
from dockbench.errors import ConfigError, RunDirectoryError
from tests.fixtures.user_controllers import SimplePD
from tests.test_bad_inputs import ENV, UC

TIMING = ("inference_us_p50", "inference_us_p99", "inference_us_max", "inference_us_mean", "wall_time_s")


def _landing_columns(frame):
    return frame.drop(columns=list(TIMING)).sort_values(["controller", "condition", "scenario"]) \
        .reset_index(drop=True)


class CountingDrop:
    """Defined here, as in a notebook cell: not importable by module:attr from a worker."""

    def __init__(self):
        self.resets = 0

    def reset(self, spec):
        self.resets += 1
        self.u0 = spec.plant.hover_thrust(0.0)
        self.lo, self.hi = spec.u_min_mps2, spec.u_max_mps2

    def act(self, obs):
        v_target = -0.5 if obs.height_m > 0.5 else -0.2
        return min(max(self.u0 - 3.0 * (obs.velocity_mps - v_target), self.lo), self.hi)


def test_import_dockbench_stays_light():
    code = "import sys, dockbench; print(sorted(m for m in ('dockbench.api', 'pandas', 'scipy') if m in sys.modules))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV, check=True)
    assert r.stdout.strip() == "[]"


def test_run_with_an_object_from_a_notebook_cell(tmp_path):
    drop = CountingDrop()
    run = dockbench.run("smoke", controllers=[drop, "pid"], episodes=2, out=tmp_path / "nb")
    assert isinstance(run, dockbench.Run) and run.path == tmp_path / "nb"
    assert drop.resets == 0  # the run used copies: the object is as it was
    table = run.episodes()
    assert len(table) == 2 * 2 * 2 and set(table.controller) == {"counting-drop", "pid"}
    assert table.impact_velocity_mps.notna().any()
    assert set(run.summary["controllers"]) == {"counting-drop", "pid"}
    manifest = run.manifest
    assert manifest["command"].startswith("dockbench.run('smoke', [<tests.test_api:CountingDrop object>, 'pid']")
    assert manifest["controllers"][0]["target"] == "object:tests.test_api:CountingDrop"
    assert manifest["workers"] == 0
    again = dockbench.load_run(tmp_path / "nb")
    assert again.summary == run.summary


def test_an_object_gives_the_episodes_of_its_class_run_by_reference(tmp_path):
    """The object in this process and its class as module:attr in a worker process: the same
    episodes (the run is a pure function of suite and seed, whoever runs it)."""
    by_object = dockbench.run("smoke", controllers=[SimplePD()], episodes=3, out=tmp_path / "object")
    r = subprocess.run([sys.executable, "-m", "dockbench.cli", "run", "--suite", "smoke", "--controllers",
                        f"{UC}:SimplePD", "--episodes", "3", "--workers", "1", "--out", str(tmp_path / "ref"),
                        "--no-report", "--no-progress"], capture_output=True, text=True, env=ENV, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    by_reference = dockbench.load_run(tmp_path / "ref")
    assert _landing_columns(by_object.episodes()).equals(_landing_columns(by_reference.episodes()))


def test_check_and_report_from_python(tmp_path):
    run = dockbench.run("smoke", controllers="pid,lqr", episodes=2, workers=0, out=tmp_path / "r")
    bounds = tmp_path / "t.toml"
    bounds.write_text("[pid]\nsuccess_rate = { min = 0.0 }\n")
    outcome = run.check(bounds)
    assert outcome and outcome.passed and "1 passed, 0 failed" in str(outcome)
    assert json.loads((run.path / "check.json").read_text())["passed"] is True
    bounds.write_text("[pid]\nsuccess_rate = { min = 1.01 }\n")
    with pytest.raises(ConfigError):  # a bound nothing can meet is bad input, as on the command line
        run.check(bounds)
    assert [p.name for p in run.report(formats=["html"])] == ["report.html"]


def test_objects_need_this_process(tmp_path):
    with pytest.raises(ConfigError, match="controller objects \\('counting-drop'\\) run in the process that made them"):
        dockbench.run("smoke", controllers=[CountingDrop()], workers=2, out=tmp_path / "x")
    assert not (tmp_path / "x").exists()


def test_bad_input_is_the_command_lines_error(tmp_path):
    with pytest.raises(ConfigError, match="unknown controller 'pdi'"):
        dockbench.run("smoke", controllers=["pdi"], out=tmp_path / "x")
    with pytest.raises(ConfigError, match="object object has no callable reset"):
        dockbench.run("smoke", controllers=[object()], out=tmp_path / "x")
    with pytest.raises(RunDirectoryError, match="not a dockbench run directory"):
        dockbench.load_run(tmp_path)
    assert not (tmp_path / "x").exists()
