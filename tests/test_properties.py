"""Property-based tests (hypothesis) of the suite parser and the core."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dockbench.dynamics import ExactPlant, PlantParams, free_fall_height
from dockbench.errors import ConfigError
from dockbench.scenarios import make_scenario
from dockbench.simulation import LandingSim
from dockbench.suites import parse_suite

finite = dict(allow_nan=False, allow_infinity=False)


@st.composite
def valid_suites(draw):
    dt = draw(st.floats(0.02, 0.2, **finite))
    lo = draw(st.floats(0.5, 8.0, **finite))
    hi = lo + draw(st.floats(0.0, 3.0, **finite))
    g = 9.81
    u_max = draw(st.floats(g + 1.0, 3 * g, **finite))
    u_min = draw(st.floats(0.0, g - 1.0, **finite))
    return {
        "suite": {"name": "prop", "seed": draw(st.integers(0, 2**32)), "episodes": 1},
        "dynamics": {"dt_s": dt, "mass_kg": draw(st.floats(0.2, 20.0, **finite)),
                     "drag_coeff": draw(st.floats(0.0, 2.0, **finite)),
                     "drag_model": draw(st.sampled_from(["velocity", "paper"])),
                     "u_min_mps2": u_min, "u_max_mps2": u_max, "delta_u_mps2": 0.5,
                     "actuator_tau_s": draw(st.sampled_from([0.0, 0.02, 0.1]))},
        "randomization": {"mass_rel": draw(st.floats(0.0, 0.3, **finite)),
                          "drag_rel": draw(st.floats(0.0, 0.5, **finite))},
        "initial": {"height_m": [lo, hi], "velocity_mps": draw(st.floats(-2.0, 2.0, **finite))},
        "sensors": {"height_noise_m": draw(st.floats(0.0, 0.2, **finite)),
                    "velocity_noise_mps": draw(st.floats(0.0, 0.2, **finite)),
                    "latency_steps": draw(st.integers(0, 3))},
        "waves": {"n_components": draw(st.integers(8, 300)), "jitter": draw(st.booleans()),
                  "amplitudes": draw(st.sampled_from(["deterministic", "rayleigh"])),
                  "rao_natural_period_s": draw(st.sampled_from([0.0, 3.0, 8.0]))},
        "success": {"time_limit_s": draw(st.floats(2.0, 15.0, **finite)), "max_height_m": 30.0},
        "conditions": [{"name": "c", "hs_m": draw(st.floats(0.05, 8.0, **finite)),
                        "tp_s": draw(st.floats(1.0, 20.0, **finite)),
                        "gamma": draw(st.floats(1.0, 7.0, **finite))}],
    }


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=valid_suites(), u_frac=st.floats(0.0, 1.0, **finite), index=st.integers(0, 1000))
def test_any_valid_suite_gives_finite_decks_and_episodes_that_end(data, u_frac, index):
    suite = parse_suite(data)
    sc = make_scenario(suite, "c", index)
    t = np.linspace(0.0, suite.success.time_limit_s, 200)
    assert np.all(np.isfinite(sc.deck.position(t))) and np.all(np.isfinite(sc.deck.velocity(t)))
    sim = LandingSim(sc)
    obs = sim.reset()
    d = suite.dynamics
    u = d.u_min_mps2 + u_frac * (d.u_max_mps2 - d.u_min_mps2)
    for _ in range(suite.max_steps + 1):
        assert math.isfinite(obs.height_m)
        out = sim.step(u)
        obs = out.obs
        if out.done:
            break
    assert out.done and out.reason in ("landed", "timeout", "out_of_bounds")
    if out.touchdown is not None:
        assert 0.0 < out.touchdown.t_s <= suite.success.time_limit_s + 1e-9
        assert math.isfinite(out.touchdown.impact_velocity_mps)


INVALID = [
    ("dynamics", "dt_s", st.floats(-10.0, 0.0, **finite)),
    ("dynamics", "mass_kg", st.floats(-100.0, 0.0, **finite)),
    ("dynamics", "actuator_tau_s", st.floats(1.01, 1e6, **finite)),
    ("sensors", "height_noise_m", st.floats(-5.0, -1e-9, **finite)),
    ("sensors", "latency_steps", st.integers(51, 10**6)),
    ("success", "time_limit_s", st.floats(3600.1, 1e12, **finite)),
    ("waves", "f_max_factor", st.floats(-5.0, 1.0, **finite)),
    ("randomization", "mass_rel", st.floats(0.5, 100.0, **finite)),
    ("reference", "final_speed_mps", st.floats(-3.0, 0.0, **finite)),
    ("suite", "episodes", st.integers(-10**6, 0)),
    ("dynamics", "integrator", st.text(min_size=1, max_size=8).filter(lambda s: s not in ("exact", "lsoda"))),
    ("sensors", "velocity_noise_mps", st.just(float("nan"))),
]


@settings(max_examples=60, deadline=None)
@given(case=st.sampled_from(INVALID), data=st.data())
def test_any_invalid_value_is_rejected_with_its_field_named(case, data):
    section, key, strategy = case
    base = {"suite": {"name": "prop", "seed": 1, "episodes": 1},
            "conditions": [{"name": "c", "hs_m": 1.0, "tp_s": 6.0}]}
    base.setdefault(section, {})[key] = data.draw(strategy)
    with pytest.raises(ConfigError) as exc:
        parse_suite(base)
    assert f"{section}.{key}" in str(exc.value)


@settings(max_examples=50, deadline=None)
@given(mass=st.floats(0.1, 50.0, **finite), drag=st.floats(0.0, 5.0, **finite),
       z0=st.floats(-50.0, 50.0, **finite), v0=st.floats(-10.0, 10.0, **finite),
       dt=st.floats(0.005, 0.5, **finite), steps=st.integers(1, 40))
def test_zero_thrust_is_free_fall_with_drag(mass, drag, z0, v0, dt, steps):
    p = PlantParams(mass_kg=mass, drag_coeff=drag)
    plant = ExactPlant(p, dt)
    x = [z0, v0]
    for _ in range(steps):
        x = plant.step(x, 0.0)
    expected = free_fall_height(z0, v0, steps * dt, p.c_v)
    assert x[0] == pytest.approx(expected, rel=1e-9, abs=1e-9 * (1 + abs(expected)))


@settings(max_examples=40, deadline=None)
@given(mass=st.floats(0.1, 50.0, **finite), drag=st.floats(0.0, 5.0, **finite),
       gain=st.floats(0.5, 1.5, **finite), tau=st.sampled_from([0.0, 0.05]),
       dt=st.floats(0.01, 0.2, **finite), frac=st.floats(0.0, 1.0, **finite))
def test_state_inside_a_step_is_continuous_and_ends_at_the_step(mass, drag, gain, tau, dt, frac):
    p = PlantParams(mass_kg=mass, drag_coeff=drag, thrust_gain=gain, actuator_tau_s=tau)
    plant = ExactPlant(p, dt)
    x = p.initial_state(3.0, -0.5, 9.0)
    np.testing.assert_allclose(plant.state_at(x, 12.0, dt), plant.step(x, 12.0), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(plant.state_at(x, 12.0, 0.0), x, atol=1e-15)
    a = plant.state_at(x, 12.0, frac * dt)
    b = plant.state_at(x, 12.0, min(dt, frac * dt + 1e-7))
    assert np.all(np.abs(a - b) < 1e-4)


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 10**6), hs=st.floats(0.2, 6.0, **finite), tp=st.floats(2.0, 14.0, **finite),
       h=st.floats(-0.01, 0.5, **finite), v=st.floats(-3.0, 3.0, **finite), u=st.floats(0.0, 30.0, **finite),
       ua=st.floats(0.0, 30.0, **finite), t0=st.floats(0.0, 25.0, **finite), lag=st.booleans())
def test_the_contact_guard_never_skips_a_crossing(seed, hs, tp, h, v, u, ua, t0, lag):
    from dockbench.waves import DeckMotion

    deck = DeckMotion.from_jonswap(hs, tp, duration_s=30, seed=seed)
    p = PlantParams(mass_kg=1.5, drag_coeff=0.2, thrust_gain=1.04, actuator_tau_s=0.05 if lag else 0.0)
    dt = 0.05
    plant = ExactPlant(p, dt, deck_jerk_max=deck.jerk_bound())
    zw0 = deck.position(t0)
    x = [zw0 + h, v, ua] if lag else [zw0 + h, v]
    _, guarded = plant.advance(x, u, t0, deck, zw0, deck.position(t0 + dt),
                               deck.acceleration(t0), deck.acceleration(t0 + dt))
    always = plant.locate(x, u, t0, deck, x[0] - zw0)  # search every step, no guard
    assert guarded == always
