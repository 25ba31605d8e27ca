"""Contracts over every baseline id, one test per configuration error, solver faults.

Every registered baseline, built through the registry as the harness builds it: finite
thrust within the limits on smoke scenarios; the same scenario twice gives the identical
episode; an episode does not depend on which episodes the controller ran before. Then every
ConfigError message, exactly. Then an MPC whose solver is starved of iterations falls back,
counts it, and still returns finite thrust.
"""

from __future__ import annotations

import math

import pytest

from dockbench.baselines.kalman import KalmanDeckPredictor
from dockbench.baselines.kf_controllers import KFLQRController, KFMPCController
from dockbench.baselines.lqr import LQRController
from dockbench.baselines.mpc import MPCController
from dockbench.baselines.oracle import OracleMPCController
from dockbench.baselines.pid import PIDController
from dockbench.episode import run_episode
from dockbench.errors import ConfigError
from dockbench.registry import build_controller, resolve_controller
from dockbench.scenarios import make_scenario

BASELINE_IDS = ("pid", "lqr", "mpc", "kf-lqr", "kf-mpc", "oracle-mpc")


class _Checked:
    """Wraps a controller and asserts each action is finite and within the thrust limits."""

    def __init__(self, inner):
        self.inner, self.name = inner, inner.name
        self.privileged = getattr(inner, "privileged", False)
        self.actions = 0

    def reset(self, spec):
        self.lo, self.hi = spec.u_min_mps2, spec.u_max_mps2
        self.inner.reset(spec)

    def act(self, obs):
        u = self.inner.act(obs)
        assert isinstance(u, float) and math.isfinite(u), f"{self.name} returned {u!r}"
        assert self.lo <= u <= self.hi, f"{self.name} returned {u} outside [{self.lo}, {self.hi}]"
        self.actions += 1
        return u

    def episode_info(self):
        info = getattr(self.inner, "episode_info", None)
        return info() if info else {}


def _build(cid):
    spec = resolve_controller(cid)
    return spec, build_controller(spec)


@pytest.fixture(scope="module")
def smoke_scenarios(smoke_suite):
    return [make_scenario(smoke_suite, c.name, 0) for c in smoke_suite.conditions]


@pytest.mark.parametrize("cid", BASELINE_IDS)
def test_baseline_lands_with_finite_actions_within_limits(cid, smoke_scenarios):
    spec, ctrl = _build(cid)
    assert spec.privileged == (cid == "oracle-mpc")
    checked = _Checked(ctrl)
    for sc in smoke_scenarios:
        res = run_episode(sc, checked, controller_id=spec.id, privileged=spec.privileged)
        assert res.error is None, res.error
        assert res.landed, f"{cid} on {sc.key}: {res.failure_reason}"
    assert checked.actions > 0


@pytest.mark.parametrize("cid", BASELINE_IDS)
def test_same_scenario_twice_gives_the_same_episode(cid, smoke_scenarios):
    spec, ctrl = _build(cid)
    sc = smoke_scenarios[-1]
    first = run_episode(sc, ctrl, controller_id=spec.id, privileged=spec.privileged).comparable()
    second = run_episode(sc, ctrl, controller_id=spec.id, privileged=spec.privileged).comparable()
    assert first == second


@pytest.mark.parametrize("cid", BASELINE_IDS)
def test_episode_does_not_depend_on_earlier_episodes(cid, smoke_suite):
    a = make_scenario(smoke_suite, "ss5", 1)
    b = make_scenario(smoke_suite, "ss3", 2)
    spec, warm = _build(cid)
    run_episode(a, warm, controller_id=spec.id, privileged=spec.privileged)
    after_a = run_episode(b, warm, controller_id=spec.id, privileged=spec.privileged).comparable()
    _, fresh = _build(cid)
    alone = run_episode(b, fresh, controller_id=spec.id, privileged=spec.privileged).comparable()
    assert after_a == alone


def test_mpc_solver_failure_falls_back_and_is_counted(smoke_scenarios):
    ctrl = _Checked(KFMPCController(solver_settings={"max_iter": 1, "polishing": False}))
    res = run_episode(smoke_scenarios[0], ctrl, controller_id="kf-mpc")
    assert res.error is None
    assert res.solver_fallbacks == res.steps > 0  # one iteration never converges
    ok = run_episode(smoke_scenarios[0], KFMPCController(), controller_id="kf-mpc")
    assert ok.solver_fallbacks < res.solver_fallbacks  # the counter is per episode


def test_oracle_without_the_deck_is_refused(smoke_scenarios):
    ctrl = OracleMPCController()
    with pytest.raises(ConfigError, match=r"^oracle-mpc needs the exact deck motion"):
        ctrl.reset(smoke_scenarios[0].episode_spec(privileged=False))


@pytest.mark.parametrize("factory,message", [
    (lambda: PIDController(kp=-1.0), "pid.kp must be >= 0, got -1.0"),
    (lambda: PIDController(kd=float("nan")), "pid.kd must be a finite number, got nan"),
    (lambda: PIDController(ki="1"), "pid.ki must be a number, got '1'"),
    (lambda: PIDController(derivative_filter_s=0.0), "pid.derivative_filter_s must be > 0, got 0.0"),
    (lambda: PIDController(integral_limit=-2.0), "pid.integral_limit must be >= 0, got -2.0"),
    (lambda: LQRController(q_height=-5.0), "lqr.q_height must be >= 0, got -5.0"),
    (lambda: LQRController(r_thrust=0.0), "lqr.r_thrust must be > 0, got 0.0"),
    (lambda: LQRController(q_height=0.0, q_rate=0.0),
     "lqr.q_height and lqr.q_rate must not both be 0, got 0 and 0"),
    (lambda: LQRController(reference="time"), "lqr.reference must be one of 'trajectory', 'field', got 'time'"),
    (lambda: LQRController(deck_accel_noise=0.0), "lqr.deck_accel_noise must be > 0, got 0.0"),
    (lambda: MPCController(horizon=0), "mpc.horizon must be an integer >= 1, got 0"),
    (lambda: MPCController(horizon=2.5), "mpc.horizon must be an integer >= 1, got 2.5"),
    (lambda: MPCController(q_rate=-1.0), "mpc.q_rate must be >= 0, got -1.0"),
    (lambda: MPCController(r_thrust=0.0), "mpc.r_thrust must be > 0, got 0.0"),
    (lambda: MPCController(deck_forecast="kalman"),
     "mpc.deck_forecast must be one of 'still', 'constant-velocity', got 'kalman'"),
    (lambda: MPCController(solver_settings={"max_iter": 0}),
     "mpc.solver_settings.max_iter must be an integer in [1, 10000000], got 0"),
    (lambda: MPCController(solver_settings={"eps_abs": -1e-3}),
     "mpc.solver_settings.eps_abs must be > 0, got -0.001"),
    (lambda: MPCController(solver_settings={"polishing": 1}),
     "mpc.solver_settings.polishing must be true or false, got 1"),
    (lambda: MPCController(solver_settings={"max_iters": 10}),
     "unknown key 'max_iters' in mpc.solver_settings; valid: adaptive_rho_interval, alpha, "
     "check_termination, eps_abs, eps_rel, max_iter, polishing, rho, sigma, verbose, "
     "warm_starting (did you mean 'max_iter'?)"),
    (lambda: MPCController(solver_settings=[1]), "mpc.solver_settings must be a table of OSQP settings, got [1]"),
    (lambda: MPCController(ratio=(1.0,)),
     "unknown key 'ratio' in mpc; valid: closing_speed_mps, deck_accel_noise, deck_forecast, flare_height_m, horizon, "
     "q_height, q_rate, r_slew, r_thrust, reference, rho_floor, solver_settings, w_terminal"),
    (lambda: KFMPCController(horizon=-3), "kf-mpc.horizon must be an integer >= 1, got -3"),
    (lambda: KFMPCController(damping=3.0), "kf-mpc.damping must be <= 2, got 3.0"),
    (lambda: KFMPCController(ratios=()), "kf-mpc.ratios must be a non-empty list of numbers, got ()"),
    (lambda: KFMPCController(ratios=(1.0, -0.5)), "kf-mpc.ratios[1] must be > 0, got -0.5"),
    (lambda: KFMPCController(weights="flat"),
     "kf-mpc.weights must be one of 'fit', 'band', 'equal', got 'flat'"),
    (lambda: KFMPCController(dampig=0.1),
     "unknown key 'dampig' in kf-mpc; valid: bias_noise, closing_speed_mps, damping, deck_accel_noise, deck_forecast, "
     "deck_model, flare_height_m, horizon, own_accel_noise, q_height, q_rate, r_slew, r_thrust, "
     "ratios, reference, rho_floor, solver_settings, w_terminal, weights (did you mean 'damping'?)"),
    (lambda: KFLQRController(q_heigth=1.0),
     "unknown key 'q_heigth' in kf-lqr; valid: accel_feedforward, bias_noise, damping, "
     "deck_accel_noise, deck_model, flare_height_m, own_accel_noise, q_height, q_rate, r_thrust, "
     "ratios, reference, weights (did you mean 'q_height'?)"),
    (lambda: LQRController(flare_height_m=2.0), "lqr.flare_height_m must be <= 1, got 2.0"),
    (lambda: KFLQRController(accel_feedforward=1.5), "kf-lqr.accel_feedforward must be <= 1, got 1.5"),
    (lambda: KFLQRController(deck_model="ar"),
     "kf-lqr.deck_model must be one of 'oscillators', 'constant-velocity', got 'ar'"),
    (lambda: KalmanDeckPredictor(bias_noise=-1.0), "kalman.bias_noise must be >= 0, got -1.0"),
    (lambda: KFLQRController(ratios=(1e6,)),
     "kf-lqr.ratios must each be in (0, 8] (multiples of the peak frequency), got [1000000.0]"),
    (lambda: KFLQRController(ratios=(2.0, 1.0)), "kf-lqr.ratios must be strictly increasing, got [2.0, 1.0]"),
    (lambda: OracleMPCController(plan_intervals=2), "oracle-mpc.plan_intervals must be an integer in [4, 400], got 2"),
    (lambda: OracleMPCController(qp_solver="gurobi"),
     "oracle-mpc.qp_solver must be one of 'osqp', 'qrqp', 'highs', got 'gurobi'"),
    (lambda: OracleMPCController(replan_s=0.0), "oracle-mpc.replan_s must be > 0, got 0.0"),
])
def test_config_error_messages(factory, message):
    with pytest.raises(ConfigError) as err:
        factory()
    assert str(err.value) == message


def test_registry_options_reach_the_controller():
    from dockbench.registry import ControllerSpec

    base = resolve_controller("pid")
    ctrl = build_controller(ControllerSpec(base.id, base.target, (("kp", 2.5),)))
    assert ctrl.kp == 2.5
    with pytest.raises(ConfigError, match=r"^pid.kp must be >= 0, got -1.0$"):
        build_controller(ControllerSpec(base.id, base.target, (("kp", -1.0),)))


def test_kf_mpc_aims_for_its_own_closing_speed(smoke_suite):
    """closing_speed_mps replaces the suite's v_f in the controller's reference only."""
    from dockbench.baselines.kf_controllers import KFMPCController
    from dockbench.episode import run_episode
    from dockbench.scenarios import make_scenario

    sc = make_scenario(smoke_suite, "ss3", 0)
    soft = run_episode(sc, KFMPCController(closing_speed_mps=0.1))
    suite_vf = run_episode(sc, KFMPCController(closing_speed_mps=None))
    assert soft.success and suite_vf.success
    assert soft.time_to_land_s > suite_vf.time_to_land_s  # a softer aim lands later
    assert KFMPCController().closing_speed == 0.13


def test_a_plugin_controller_keeps_its_privileged_flag(monkeypatch):
    """An entry-point controller is privileged when its class says so, as with module:attr:
    otherwise a plugin oracle never gets the deck and fails every episode."""
    import types

    import dockbench.registry as registry

    eps = [types.SimpleNamespace(name="my-oracle", value="dockbench.baselines.oracle:OracleMPCController",
                                 dist=types.SimpleNamespace(name="my-plugin")),
           types.SimpleNamespace(name="my-pd", value="tests.fixtures.user_controllers:SimplePD", dist=None)]
    monkeypatch.setattr(registry, "entry_points", lambda group: eps)
    assert registry.resolve_controller("my-oracle").privileged is True
    assert registry.resolve_controller("my-pd").privileged is False
    assert registry.resolve_controller("lqr").privileged is False


def test_every_point_of_the_tuning_scripts_default_grids_builds():
    """Review finding: the default grids of benchmarks/tune_baselines.py named options that no
    longer exist (accel_noise, bias_noise, w_rate), so the documented tuning did not run."""
    import importlib.util
    import itertools
    from pathlib import Path

    from dockbench.registry import ControllerSpec, build_controller, resolve_controller

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "tune_baselines.py"
    spec = importlib.util.spec_from_file_location("tune_baselines", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    for cid, grid in mod.DEFAULT_GRIDS.items():
        base = resolve_controller(cid)
        for values in itertools.product(*grid.values()):
            build_controller(ControllerSpec(base.id, base.target, tuple(sorted(zip(grid, values))), base.privileged))
