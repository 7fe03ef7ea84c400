"""The rotary-wing power model, the battery presets and the per-step energy drain."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import (
    BACKWARD,
    DOWN,
    FORWARD,
    HOVER,
    LEFT,
    P_HOVER_W,
    P_MOVE_W,
    PAPER_CAPACITY_J,
    RIGHT,
    UP,
    make_env,
    ref_rotor_power,
    reset_to,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from uavexp.sim.config import EnergyConfig
from uavexp.sim.energy import EnergyModel, rotor_power


def test_check_values_of_notes():
    cfg = EnergyConfig()
    assert float(rotor_power(0.0, cfg)) == pytest.approx(168.49, abs=0.01)
    assert float(rotor_power(10.0, cfg)) == pytest.approx(126.03, abs=0.01)
    assert float(rotor_power(18.3, cfg)) == pytest.approx(161.6, abs=0.05)


def test_minimum_energy_per_metre_near_18_3():
    v = np.linspace(1.0, 40.0, 39001)
    per_metre = rotor_power(v, EnergyConfig()) / v
    k = int(np.argmin(per_metre))
    assert v[k] == pytest.approx(18.3, abs=0.1)
    assert per_metre[k] == pytest.approx(8.83, abs=0.01)


@settings(max_examples=50, deadline=None)
@given(st.floats(0.0, 60.0))
def test_rotor_power_matches_formula(v):
    assert float(rotor_power(v, EnergyConfig())) == pytest.approx(ref_rotor_power(v), rel=1e-12)


def test_rotor_power_is_vectorised():
    v = np.array([[0.0, 5.0], [10.0, 20.0]])
    p = rotor_power(v, EnergyConfig())
    assert p.shape == (2, 2)
    np.testing.assert_allclose(p, [[ref_rotor_power(x) for x in row] for row in v.tolist()], rtol=1e-12)


def test_rotor_power_uses_the_config_constants():
    base = float(rotor_power(10.0, EnergyConfig()))
    assert float(rotor_power(0.0, EnergyConfig(p0_w=100.0, pi_w=50.0))) == pytest.approx(150.0)
    assert float(rotor_power(10.0, EnergyConfig(d0=1.2))) > base  # more parasite drag


def test_paper_preset_flies_3000_m():
    model = EnergyModel.from_config(EnergyConfig(), speed_mps=10.0)
    assert float(model.reachable_distance_m(model.capacity_j)) == pytest.approx(3000.0, rel=1e-12)
    assert model.capacity_j == pytest.approx(PAPER_CAPACITY_J, rel=1e-12)
    assert model.capacity_j == pytest.approx(37.8e3, rel=0.01)


def test_paper_preset_is_independent_of_the_nominal_capacity():
    model = EnergyModel.from_config(EnergyConfig(capacity_mah=1234.0), speed_mps=10.0)
    assert float(model.reachable_distance_m(model.capacity_j)) == pytest.approx(3000.0, rel=1e-12)


def test_lipo4s_preset():
    model = EnergyModel.from_config(EnergyConfig(battery_preset="lipo4s"), speed_mps=10.0)
    assert model.capacity_j == pytest.approx(4.0 * 14.8 * 3600.0, rel=1e-12)
    assert float(model.reachable_distance_m(model.capacity_j)) == pytest.approx(16.9e3, rel=0.01)


def test_literal_preset():
    model = EnergyModel.from_config(EnergyConfig(battery_preset="literal"), speed_mps=10.0)
    assert model.capacity_j == pytest.approx(4000.0, rel=1e-12)
    assert float(model.reachable_distance_m(model.capacity_j)) == pytest.approx(317.4, abs=0.1)
    assert round(float(model.reachable_distance_m(model.capacity_j))) == 317


def test_voltage_override():
    model = EnergyModel.from_config(EnergyConfig(voltage_v=10.0, capacity_mah=2000.0), speed_mps=10.0)
    assert model.capacity_j == pytest.approx(2.0 * 10.0 * 3600.0, rel=1e-12)


def test_energy_model_step_energies_and_inverse():
    model = EnergyModel.from_config(EnergyConfig(), speed_mps=10.0, dt_s=0.5)
    assert model.move_energy_j == pytest.approx(P_MOVE_W * 0.5, rel=1e-12)
    assert model.hover_energy_j == pytest.approx(P_HOVER_W * 0.5, rel=1e-12)
    assert model.climb_extra_w == 0.0
    d = np.array([0.0, 10.0, 1234.5])
    np.testing.assert_allclose(model.reachable_distance_m(model.energy_for_distance_j(d)), d, rtol=1e-12)
    # eq. (2): b / P(V) * V
    assert float(model.reachable_distance_m(P_MOVE_W)) == pytest.approx(10.0, rel=1e-12)


def test_climb_power_option_in_model():
    model = EnergyModel.from_config(EnergyConfig(climb_power=True, weight_n=25.0), speed_mps=10.0)
    assert model.climb_extra_w == pytest.approx(250.0)


# --------------------------------------------------------------- via the env


def _one_step(action, **kwargs):
    env = make_env(**kwargs)
    _, info0 = reset_to(env, battery=0.5)
    cap = env.sim.energy.capacity_j
    _, _, term, trunc, info1 = env.step(action)
    assert not term and not trunc
    return cap, info0, info1


def test_hover_step_drains_hover_power_times_dt():
    cap, info0, info1 = _one_step(HOVER)
    assert info0["energy_used_j"] == 0.0
    assert info1["energy_used_j"] == pytest.approx(P_HOVER_W, rel=1e-9)
    assert (info0["battery"] - info1["battery"]) * cap == pytest.approx(P_HOVER_W, rel=1e-9)
    assert info1["distance_m"] == 0.0
    assert info1["position"] == info0["position"]


@pytest.mark.parametrize("action", [UP, DOWN, FORWARD, BACKWARD, LEFT, RIGHT])
def test_move_step_drains_move_power_times_dt(action):
    cap, info0, info1 = _one_step(action)
    assert cap == pytest.approx(PAPER_CAPACITY_J, rel=1e-9)
    assert info1["energy_used_j"] == pytest.approx(P_MOVE_W, rel=1e-9)
    assert (info0["battery"] - info1["battery"]) * cap == pytest.approx(P_MOVE_W, rel=1e-9)
    assert info1["distance_m"] == pytest.approx(10.0)


def test_drain_scales_with_dt():
    _, _, info1 = _one_step(HOVER, dt_s=0.5)
    assert info1["energy_used_j"] == pytest.approx(0.5 * P_HOVER_W, rel=1e-9)
    _, _, info1 = _one_step(FORWARD, dt_s=0.5)
    assert info1["energy_used_j"] == pytest.approx(0.5 * P_MOVE_W, rel=1e-9)
    assert info1["distance_m"] == pytest.approx(5.0)  # stride V*dt


def test_battery_presets_in_the_env():
    for preset, capacity in [("paper", PAPER_CAPACITY_J), ("lipo4s", 4 * 14.8 * 3600.0), ("literal", 4000.0)]:
        cap, info0, info1 = _one_step(FORWARD, battery_preset=preset)
        assert cap == pytest.approx(capacity, rel=1e-9)
        assert (info0["battery"] - info1["battery"]) == pytest.approx(P_MOVE_W / capacity, rel=1e-9)


def test_climb_power_adds_weight_times_speed_on_up_only():
    extra = 20.0 * 10.0
    for action, expected in [(UP, P_MOVE_W + extra), (DOWN, P_MOVE_W), (FORWARD, P_MOVE_W), (HOVER, P_HOVER_W)]:
        cap, info0, info1 = _one_step(action, climb_power=True)
        assert info1["energy_used_j"] == pytest.approx(expected, rel=1e-9), action
        assert (info0["battery"] - info1["battery"]) * cap == pytest.approx(expected, rel=1e-9), action


def test_default_has_no_climb_power():
    _, _, info = _one_step(UP)
    assert info["energy_used_j"] == pytest.approx(P_MOVE_W, rel=1e-9)


def test_energy_accumulates_over_steps():
    env = make_env()
    reset_to(env, battery=1.0)
    actions = [HOVER, FORWARD, UP, HOVER, LEFT, DOWN]
    for a in actions:
        _, _, term, trunc, info = env.step(a)
        assert not term and not trunc
    n_hover = actions.count(HOVER)
    expected = n_hover * P_HOVER_W + (len(actions) - n_hover) * P_MOVE_W
    assert info["energy_used_j"] == pytest.approx(expected, rel=1e-9)
    assert info["battery"] == pytest.approx(1.0 - expected / PAPER_CAPACITY_J, rel=1e-9)


def test_battery_is_clamped_at_zero_but_energy_used_counts_the_full_step():
    env = make_env()
    # 60 J left: less than one move
    reset_to(env, battery=60.0 / PAPER_CAPACITY_J)
    _, _, term, _, info = env.step(FORWARD)
    assert info["battery"] == 0.0
    assert info["energy_used_j"] == pytest.approx(P_MOVE_W, rel=1e-9)
    assert term and info["outcome"] == "low_battery"


def test_reachable_distance_matches_moves_flown():
    """A full 'literal' battery (4000 J) affords floor(4000 / P(10)) = 31 moves, the 32nd empties it."""
    env = make_env(battery_preset="literal")
    reset_to(env, battery=1.0, start=[500.0, 100.0, 80.0], target=[500.0, 900.0, 80.0])
    n_moves = math.floor(4000.0 / P_MOVE_W)
    for _ in range(n_moves):
        _, _, term, _, info = env.step(LEFT)
        assert not term
    assert info["battery"] > 0.0
    _, _, term, _, info = env.step(LEFT)
    assert term and info["outcome"] == "low_battery" and info["battery"] == 0.0
    assert info["distance_m"] == pytest.approx(10.0 * (n_moves + 1))


def test_right_drains_like_forward():
    _, _, a = _one_step(RIGHT)
    _, _, b = _one_step(FORWARD)
    assert a["energy_used_j"] == b["energy_used_j"]
