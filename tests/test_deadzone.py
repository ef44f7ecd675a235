import numpy as np
import pytest

import ilc_mj
from ilc_mj.control.laws.deadzone import deadzone_inverse, smooth_inverse, smooth_weights
from ilc_mj.env.deadzone import deadzone

BENCH = dict(b_r=0.28, b_l=-0.10, m_r=1.0, m_l=0.85)  # benchmark dead-zone, docs/conventions.md §8


def test_deadzone_branches():
    v = np.array([-2.0, -0.10, -0.05, 0.0, 0.2, 0.28, 3.0])
    expected = [0.85 * (-2.0 + 0.10), 0.0, 0.0, 0.0, 0.0, 0.0, 3.0 - 0.28]
    np.testing.assert_allclose(deadzone(v, **BENCH), expected)


def test_exact_inverse_is_a_right_inverse():
    u = np.linspace(-5, 5, 101)
    np.testing.assert_allclose(deadzone(deadzone_inverse(u, **BENCH), **BENCH), u, atol=1e-12)


def test_smooth_inverse_tends_to_exact_inverse_away_from_zero():
    xi = [BENCH["m_r"], BENCH["m_r"] * BENCH["b_r"], BENCH["m_l"], BENCH["m_l"] * BENCH["b_l"]]
    u = np.concatenate([np.linspace(-3, -0.2, 20), np.linspace(0.2, 3, 20)])
    np.testing.assert_allclose(smooth_inverse(u, xi, eps0=0.01), deadzone_inverse(u, **BENCH), atol=1e-6)


def test_smooth_weights_sum_to_one_without_overflow():
    phi_r, phi_l = smooth_weights(np.array([-1e3, 0.0, 1e3]), 1e-3)
    np.testing.assert_allclose(phi_r + phi_l, 1.0)
    np.testing.assert_allclose(phi_r, [0.0, 0.5, 1.0])


def test_wrapper_applies_deadzone_to_named_channel_and_is_stateless():
    env = ilc_mj.load("srv02_flex/sine", horizon_steps=20, disturbances=False)
    env.reset()
    env.step(np.array([0.2]))  # inside the dead-zone
    assert env.physics.data.ctrl[0] == 0.0
    env.step(np.array([1.28]))
    assert env.physics.data.ctrl[0] == pytest.approx(1.0)
    assert not [k for k in vars(env) if k not in ("_env", "deadzone_spec", "_channels")]


def test_deadzone_off_override():
    env = ilc_mj.load("srv02_flex/sine", deadzone=False, disturbances=False)
    env.reset()
    env.step(np.array([0.2]))
    assert env.physics.data.ctrl[0] == pytest.approx(0.2)


def test_scalar_and_array_paths_agree():
    v = np.linspace(-2, 2, 81)
    np.testing.assert_array_equal([deadzone(x, **BENCH) for x in v], deadzone(v, **BENCH))
    assert isinstance(deadzone(0.5, **BENCH), float)
