"""End-to-end CLI: version, suites, waves, controllers and bad input (exit 2, one line)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from dockbench import __version__
from dockbench.cli import main


def run(*args):
    return subprocess.run([sys.executable, "-m", "dockbench.cli", *args], capture_output=True, text=True)


def test_version():
    r = run("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"dockbench {__version__}"


def test_suites_lists_conditions(capsys):
    assert main(["suites"]) == 0
    out = capsys.readouterr().out
    for name in ("smoke", "paper", "offshore", "ss2", "ss5", "Hs  3.25 m"):
        assert name in out


def test_waves_prints_spectrum_and_record(tmp_path, capsys):
    png = tmp_path / "w.png"
    assert main(["waves", "--hs-m", "2", "--tp-s", "8", "--gamma", "3.3", "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.startswith("Hs = 4 sqrt(m0)"))
    spec_hs, rec_hs = map(float, row.split()[-2:])
    assert spec_hs == pytest.approx(2.0, rel=3e-3) and rec_hs == pytest.approx(2.0, rel=0.05)
    assert "heave-rate sigma" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("args,message", [
    (["waves", "--hs-m", "-1", "--tp-s", "8"], "dockbench: error: hs_m must be > 0 m, got -1.0"),
    (["waves", "--hs-m", "2", "--tp-s", "0"], "dockbench: error: tp_s must be > 0 s, got 0.0"),
    (["waves", "--hs-m", "2", "--tp-s", "8", "--gamma", "0.9"], "dockbench: error: gamma must be in [1, 7], got 0.9"),
    (["waves", "--hs-m", "2", "--tp-s", "8", "--plot", "x.gif"],
     "dockbench: error: --plot must name a .png, .svg or .pdf file, got 'x.gif'"),
])
def test_bad_input_exits_2_with_one_line(args, message, tmp_path):
    r = subprocess.run([sys.executable, "-m", "dockbench.cli", *args], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.strip() == message
    assert "Traceback" not in r.stderr
    assert not list(tmp_path.iterdir())


def test_controllers_lists_every_builtin(capsys):
    assert main(["controllers"]) == 0
    out = capsys.readouterr().out
    for cid in ("pid", "lqr", "mpc", "kf-lqr", "kf-mpc", "oracle-mpc", "dqn", "double-dqn", "dueling-dqn", "ppo"):
        assert cid in out
    assert "[privileged]" in out
