"""Suite files: the shipped ones load; every bad value is named with its allowed range."""

from __future__ import annotations

import pytest

from dockbench.errors import ConfigError
from dockbench.suites import load_suite, parse_suite, shipped_suites, suite_to_dict

BASE = {"suite": {"name": "t", "seed": 1, "episodes": 2},
        "conditions": [{"name": "ss4", "hs_m": 2.0, "tp_s": 8.0, "gamma": 3.3}]}


def _with(path: str, value):
    import copy

    data = copy.deepcopy(BASE)
    keys = path.split(".")
    node = data
    for k in keys[:-1]:
        node = node[int(k)] if k.isdigit() else node.setdefault(k, {})
    node[keys[-1]] = value
    return data


def test_shipped_suites_load():
    names = set(shipped_suites())
    assert {"smoke", "paper", "offshore"} <= names
    off = load_suite("offshore")
    assert [c.name for c in off.conditions] == ["ss2", "ss3", "ss4", "ss5"]
    assert [c.hs_m for c in off.conditions] == [0.3, 0.88, 1.88, 3.25]
    assert off.sensors.height_noise_m > 0 and off.dynamics.actuator_tau_s > 0
    assert off.randomization.mass_rel > 0
    paper = load_suite("paper")
    assert paper.dynamics.drag_model == "paper" and paper.dynamics.dt_s == 0.1
    assert paper.max_steps == 100
    assert (paper.dynamics.u_min_mps2, paper.dynamics.u_max_mps2) == (8.81, 10.81)


def test_minimal_suite_from_file_gets_defaults(write_suite):
    s = load_suite(write_suite())
    assert s.name == "mini" and s.episodes == 2
    assert s.dynamics.dt_s == 0.05 and s.success.impact_velocity_max_mps == 0.5
    d = suite_to_dict(s)
    assert d["conditions"][0]["hs_m"] == 2.0 and d["dynamics"]["integrator"] == "exact"


@pytest.mark.parametrize("path,value,message", [
    ("conditions.0.tp_s", -3.0, "conditions[ss4].tp_s must be > 0 s, got -3.0"),
    ("conditions.0.hs_m", 0, "conditions[ss4].hs_m must be > 0 m, got 0"),
    ("conditions.0.gamma", 0.5, "conditions[ss4].gamma must be >= 1, got 0.5"),
    ("conditions.0.hs_m", "2", "conditions[ss4].hs_m must be a number, got str '2'"),
    ("conditions.0.hs_m", float("nan"), "conditions[ss4].hs_m must be a finite number (in m), got nan"),
    ("suite.episodes", 0, "suite.episodes must be >= 1, got 0"),
    ("suite.episodes", 2.5, "suite.episodes must be an integer, got float 2.5"),
    ("suite.seed", -1, "suite.seed must be >= 0, got -1"),
    ("dynamics.dt_s", 0.0, "dynamics.dt_s must be > 0 s, got 0.0"),
    ("dynamics.integrator", "rk4", "dynamics.integrator must be one of 'exact', 'lsoda', got 'rk4'"),
    ("sensors.height_noise_m", -0.1, "sensors.height_noise_m must be >= 0 m, got -0.1"),
    ("sensors.latency_steps", True, "sensors.latency_steps must be an integer, got bool True"),
    ("initial.height_m", [4.0, 3.0], "initial.height_m must be [low, high] with low <= high, got [4, 3]"),
    ("initial.height_m", [3.0], "initial.height_m must have 2 elements, got 1"),
    ("success.time_limit_s", 1e9, "success.time_limit_s must be <= 3600 s, got 1000000000.0"),
    ("dynamics.u_min_mps2", 12.0, "dynamics: hover thrust g = 9.81 m/s^2 must lie inside "
                                  "[u_min_mps2, u_max_mps2] = [12, 19.62]"),
    ("suite.name", "../etc", "suite.name must be 1-64 characters of letters, digits, '_', '.', '-' "
                             "starting with a letter or digit, got '../etc'"),
])
def test_bad_values_are_named(path, value, message):
    with pytest.raises(ConfigError) as exc:
        parse_suite(_with(path, value))
    assert str(exc.value) == message


def test_unknown_key_lists_valid_and_suggests():
    data = _with("conditions.0.hs", 2.0)
    with pytest.raises(ConfigError) as exc:
        parse_suite(data)
    assert str(exc.value) == ("unknown key 'hs' in conditions[ss4]; valid: description, gamma, hs_m, "
                              "name, tp_s (did you mean 'hs_m'?)")
    with pytest.raises(ConfigError, match=r"unknown section 'sensor' in the suite file; .*did you mean 'sensors'"):
        parse_suite({**BASE, "sensor": {}})


def test_structural_errors():
    with pytest.raises(ConfigError, match="at least one \\[\\[conditions\\]\\]"):
        parse_suite({"suite": BASE["suite"]})
    with pytest.raises(ConfigError, match="missing \\[suite\\] table"):
        parse_suite({"conditions": BASE["conditions"]})
    dup = {**BASE, "conditions": BASE["conditions"] * 2}
    with pytest.raises(ConfigError, match="duplicate condition name 'ss4'"):
        parse_suite(dup)
    with pytest.raises(ConfigError, match="missing required key conditions\\[x\\].hs_m"):
        parse_suite({**BASE, "conditions": [{"name": "x", "tp_s": 8.0}]})


def test_file_errors(tmp_path, write_suite):
    with pytest.raises(ConfigError, match="unknown suite 'smok'; shipped: .*did you mean 'smoke'"):
        load_suite("smok")
    with pytest.raises(ConfigError, match="suite file not found"):
        load_suite(str(tmp_path / "nope.toml"))
    with pytest.raises(ConfigError, match="is not valid TOML"):
        load_suite(write_suite("[suite\nname="))
    with pytest.raises(ConfigError, match="is not UTF-8"):
        p = tmp_path / "bin.toml"
        p.write_bytes(b"\xff\xfe\x00garbage")
        load_suite(p)
    with pytest.raises(ConfigError, match="is a directory"):
        load_suite(str(tmp_path) + "/")


def test_overrides_are_validated(smoke_suite):
    assert smoke_suite.with_overrides(seed=5, episodes=3).seed == 5
    with pytest.raises(ConfigError, match="--episodes must be an integer in \\[1, 1000000\\], got 0"):
        smoke_suite.with_overrides(episodes=0)
    with pytest.raises(ConfigError, match="unknown condition 'ss9' in conditions of suite 'smoke'"):
        smoke_suite.condition("ss9")
