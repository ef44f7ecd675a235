"""The pure learning laws (ilc_mj/control/laws/) against hand-computed values: every term,
sign, index and bound of each equation, on small arrays (milliseconds; the fast selection
`make mutation` runs against these modules)."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from scipy import signal

from ilc_mj.control import lifted
from ilc_mj.control.laws import classic, deadzone, flexible, hierarchical, variants
from ilc_mj.control.lifted import LinearSystem

# --- classic (eqs. 2.4, 3.29, 3.45–3.49, 2.33/2.44) --------------------------------------


def test_shift_ahead_advances_and_holds_the_last_sample():
    x = np.array([[1.0], [2.0], [3.0], [4.0]])
    assert classic.shift_ahead(x, 0) is x
    np.testing.assert_array_equal(classic.shift_ahead(x, 1)[:, 0], [2, 3, 4, 4])
    np.testing.assert_array_equal(classic.shift_ahead(x, 2)[:, 0], [3, 4, 4, 4])
    np.testing.assert_array_equal(classic.shift_ahead(x, 9)[:, 0], [4, 4, 4, 4])


def test_p_type_update_eq_2_4():
    u, e = np.array([1.0, 2.0, 3.0]), np.array([0.5, 1.0, 2.0])
    np.testing.assert_allclose(classic.p_type_update(u, e, 3.0), [2.5, 5.0, 9.0])
    np.testing.assert_allclose(classic.p_type_update(u, e, 3.0, lead=1), [4.0, 8.0, 9.0])


def test_pd_type_update_eq_3_29():
    u, e, e_dot = np.array([1.0, -1.0]), np.array([2.0, 4.0]), np.array([3.0, -2.0])
    # u + Γ(ė − R e), Γ = 0.5, R = −0.25
    np.testing.assert_allclose(classic.pd_type_update(u, e, e_dot, 0.5, -0.25), [2.75, -1.5])


def test_sliding_variable_eq_3_47():
    assert classic.sliding_variable(2.0, 3.0, 0.5) == pytest.approx(4.0)


def test_project_clips_to_the_symmetric_bound():
    x = np.array([-3.0, -0.5, 0.5, 3.0])
    np.testing.assert_allclose(classic.project(x, 1.0), [-1.0, -0.5, 0.5, 1.0])
    np.testing.assert_allclose(classic.project(x, np.array([1.0, 0.1, 2.0, 5.0])), [-1.0, -0.1, 0.5, 3.0])
    np.testing.assert_allclose(classic.project(x, np.inf), x)


def _adaptive_case():
    h = np.array([[0.1], [0.2]])
    theta = np.array([[1.0, 2.0], [3.0, 4.0]])
    s = np.array([[0.5], [-1.0]])
    y = np.array([[[1.0, 2.0]], [[3.0, 4.0]]])  # (N, ch, params)
    return h, theta, s, y


def test_adaptive_update_eqs_3_48_3_49():
    h, theta, s, y = _adaptive_case()
    h_next, th_next = classic.adaptive_update(h, theta, s, y, 2.0, 3.0, np.inf, np.inf)
    np.testing.assert_allclose(h_next, [[3.1], [-5.8]])  # H + β L s
    np.testing.assert_allclose(th_next, [[2.0, 4.0], [-3.0, -4.0]])  # Θ̂ + β Yᵀ s
    h_next, th_next = classic.adaptive_update(h, theta, s, y, 2.0, 3.0, 1.0, 3.0)
    np.testing.assert_allclose(h_next, [[1.0], [-1.0]])
    np.testing.assert_allclose(th_next, [[2.0, 3.0], [-3.0, -3.0]])


def test_adaptive_control_eqs_3_45_3_46_per_sample_and_per_trial():
    h, theta, s, y = _adaptive_case()
    # sample 0: β L s + H + Y(Θ̂ + β Yᵀ s) = 3 + 0.1 + [1, 2]·([1, 2] + 2·[0.5, 1]) = 13.1
    assert classic.adaptive_control(s[0], h[0], theta[0], y[0], 2.0, 3.0) == pytest.approx([13.1])
    # sample 1: −6 + 0.2 + [3, 4]·([3, 4] + 2·[−3, −4]) = −5.8 − 25 = −30.8
    np.testing.assert_allclose(classic.adaptive_control(s, h, theta, y, 2.0, 3.0), [[13.1], [-30.8]])


def test_zero_phase_lowpass_passes_dc_halves_the_cutoff_and_keeps_phase():
    dt, n = 0.002, 4000
    t = np.arange(n) * dt
    x = np.ones(n) * 0.7
    assert classic.zero_phase_lowpass(x, 0.0, dt) is x
    assert classic.zero_phase_lowpass(x, -1.0, dt) is x
    for order in (1, 2, 4):
        np.testing.assert_allclose(classic.zero_phase_lowpass(x, 5.0, dt, order), x, atol=1e-9)
    # at the cut-off the forward-backward magnitude is |H|² = 1/2, with no phase lag
    wave = np.sin(2 * np.pi * 5.0 * t)
    mid = slice(n // 4, 3 * n // 4)
    for order in (2, 4):
        out = classic.zero_phase_lowpass(wave, 5.0, dt, order)
        gain = np.dot(out[mid], wave[mid]) / np.dot(wave[mid], wave[mid])
        assert gain == pytest.approx(0.5, abs=0.01)
        assert np.max(np.abs(out[mid] - gain * wave[mid])) < 0.01
    fast = np.sin(2 * np.pi * 60.0 * t)
    assert np.max(np.abs(classic.zero_phase_lowpass(fast, 5.0, dt)[mid])) < 0.01
    # the default order is 2: the 2nd-order response, not the 1st or the 4th
    ref2 = classic.zero_phase_lowpass(fast, 20.0, dt, 2)
    np.testing.assert_array_equal(classic.zero_phase_lowpass(fast, 20.0, dt), ref2)
    assert not np.allclose(classic.zero_phase_lowpass(fast, 20.0, dt, 1), ref2)
    # columns filtered along time, each alone
    both = classic.zero_phase_lowpass(np.stack([wave, fast], axis=1), 5.0, dt)
    np.testing.assert_allclose(both[:, 0], classic.zero_phase_lowpass(wave, 5.0, dt))
    # a cut-off above Nyquist is clipped (no error); a short trial is padded as it allows
    np.testing.assert_allclose(classic.zero_phase_lowpass(x, 1e4, dt), x, atol=1e-9)
    np.testing.assert_allclose(classic.zero_phase_lowpass(np.array([1.0, 1.0, 1.0]), 5.0, dt), 1.0)
    with pytest.raises(ValueError, match="order"):
        classic.zero_phase_lowpass(x, 5.0, dt, 0)


def test_zero_phase_lowpass_is_scipy_s_filter_with_odd_padding_of_its_length():
    """Written out with scipy: up to 2nd order the (b, a) form and filtfilt, above it
    second-order sections and sosfiltfilt, both with odd padding of 3·(order + 1) samples
    (N − 1 for a shorter trial). The 3rd order at a low cut-off tells the two forms apart
    (they differ by 2e-10 of the signal there), the ends tell the paddings apart."""
    dt = 0.002
    x = np.cumsum(np.random.default_rng(7).standard_normal((600, 2)), axis=0)
    scale = np.max(np.abs(x))
    for order, cutoff in ((3, 0.5), (4, 5.0)):
        sos = signal.butter(order, cutoff * 2.0 * dt, output="sos")
        expected = signal.sosfiltfilt(sos, x, axis=0, padtype="odd", padlen=3 * (order + 1))
        out = classic.zero_phase_lowpass(x, cutoff, dt, order)
        np.testing.assert_allclose(out, expected, rtol=0, atol=1e-13 * scale, err_msg=f"order {order}")
    short = x[:6, 0]  # 6 samples: padded by 5, not the 9 of a 2nd-order filter
    b, a = signal.butter(2, 50.0 * 2.0 * dt)
    expected = signal.filtfilt(b, a, short, padtype="odd", padlen=5)
    np.testing.assert_allclose(classic.zero_phase_lowpass(short, 50.0, dt), expected, rtol=0, atol=1e-13)
    with pytest.raises(ValueError, match=r"^zero_phase_lowpass: order 0 must be >= 1$"):
        classic.zero_phase_lowpass(x, 5.0, dt, 0)


# --- dead-zone inverses (eqs. 3.62–3.64) --------------------------------------------------


def test_deadzone_inverse_eq_3_62():
    out = deadzone.deadzone_inverse(np.array([0.5, -0.5, 0.0]), 0.3, -0.1, 2.0, 0.5)
    np.testing.assert_allclose(out, [0.55, -1.1, 0.0])


def test_smooth_weights_eq_3_64():
    phi_r, phi_l = deadzone.smooth_weights(np.array([0.2, -0.2, 0.0]), 0.1)
    e2 = math.exp(2.0)
    np.testing.assert_allclose(phi_r, [e2 / (e2 + 1 / e2), (1 / e2) / (e2 + 1 / e2), 0.5])
    np.testing.assert_allclose(phi_l, 1.0 - phi_r)


def test_smooth_inverse_eq_3_63():
    xi = (2.0, 0.6, 0.5, -0.05)  # m̂_r, m̂_r b̂_r, m̂_l, m̂_l b̂_l
    u = np.array([0.2, -0.3, 0.0])
    phi_r = 0.5 * (1 + np.tanh(u / 0.1))
    expected = phi_r * (u + 0.6) / 2.0 + (1 - phi_r) * (u - 0.05) / 0.5
    np.testing.assert_allclose(deadzone.smooth_inverse(u, xi, 0.1), expected)
    assert float(deadzone.smooth_inverse(0.0, xi, 0.1)) == pytest.approx(0.5 * 0.3 + 0.5 * -0.1)
    for v in u:
        assert flexible.smooth_inverse_scalar(float(v), xi, 0.1) == pytest.approx(
            float(deadzone.smooth_inverse(v, xi, 0.1))
        )


# --- hierarchical (eqs. 4.13–4.14, 4.21, 4.26–4.28) --------------------------------------


def test_sliding_ilc_update_plain_law():
    h, theta = np.array([[0.1, 0.2], [0.3, 0.4]]), np.array([[1.0, 1.0], [2.0, 2.0]])
    s, y = np.array([[0.5, -1.0], [2.0, 1.0]]), np.array([[3.0, 4.0], [5.0, 6.0]])
    gain_l, gamma = np.array([2.0, 3.0]), np.array([0.5, 0.25])
    h_next, th_next = hierarchical.sliding_ilc_update(h, theta, s, y, 0.5, gain_l, gamma, 10.0, 10.0)
    np.testing.assert_allclose(h_next, h + 0.5 * gain_l * s)
    np.testing.assert_allclose(th_next, theta + 0.5 * gamma * y * s)
    np.testing.assert_allclose(h_next, [[0.6, -1.3], [2.3, 1.9]])
    # bounds per channel
    h_next, th_next = hierarchical.sliding_ilc_update(
        h, theta, s, y, 0.5, gain_l, gamma, np.array([1.0, 1.5]), np.array([1.1, 2.5])
    )
    np.testing.assert_allclose(h_next, [[0.6, -1.3], [1.0, 1.5]])
    np.testing.assert_allclose(th_next, [[1.1, 0.5], [1.1, 2.5]])


def test_sliding_ilc_update_lead_and_rate_ratio():
    h, theta = np.zeros((3, 1)), np.zeros((3, 1))
    s, y = np.array([[1.0], [2.0], [4.0]]), np.array([[1.0], [10.0], [100.0]])
    h_next, th_next = hierarchical.sliding_ilc_update(
        h, theta, s, y, 1.0, 2.0, 1.0, 99.0, 999.0, lead=1, rho=0.5
    )
    np.testing.assert_allclose(h_next[:, 0], [2.0, 4.0, 4.0])  # ρ β L s(k + 1)
    np.testing.assert_allclose(th_next[:, 0], [10.0, 200.0, 200.0])  # ρ β Γ Y(k + 1) s(k + 1)


def test_sliding_ilc_update_q_filter_smooths_both_memories():
    n = 400
    alternating = np.where(np.arange(n) % 2, 1.0, -1.0)[:, None]
    ones = np.ones((n, 1))
    h_next, th_next = hierarchical.sliding_ilc_update(
        np.zeros((n, 1)),
        np.zeros((n, 1)),
        alternating,
        ones,
        1.0,
        1.0,
        1.0,
        9.0,
        9.0,
        q_cutoff_hz=2.0,
        dt=0.01,
    )
    assert np.max(np.abs(h_next[n // 4 : -n // 4])) < 0.01
    assert np.max(np.abs(th_next[n // 4 : -n // 4])) < 0.01
    # the default sample time is 0.01 s
    h_default, _ = hierarchical.sliding_ilc_update(
        np.zeros((n, 1)), np.zeros((n, 1)), alternating, ones, 1.0, 1.0, 1.0, 9.0, 9.0, q_cutoff_hz=2.0
    )
    np.testing.assert_array_equal(h_default, h_next)


def test_sliding_ilc_control_eqs_4_21_4_28():
    # Θ̂·Y + β(L + Γ Y²)s + H = 2·3 + 0.5·(4 + 0.1·9)·2 + 1
    assert hierarchical.sliding_ilc_control(2.0, 1.0, 2.0, 3.0, 0.5, 4.0, 0.1) == pytest.approx(11.9)


# --- flexible arm (eqs. 3.63–3.83) --------------------------------------------------------


def test_reference_velocity_and_sliding_s_eqs_3_74_3_76():
    assert flexible.reference_velocity(0.2, 0.3, 1.0, 2.0, 5.0) == pytest.approx((2.0, 3.5))
    assert flexible.sliding_s(0.2, 0.3, 5.0) == pytest.approx(-1.3)


def test_p_reference_accel_eq_3_75():
    theta = (0.0, 0.0, 0.0, 2.0, 3.0, 4.0)
    expected = (1.5 * math.tanh(0.3) + 0.2 - 3.0 * 0.5 - 4.0 * 0.1) / 2.0
    assert flexible.p_reference_accel(0.5, 0.1, 0.3, 0.2, theta, 1.5, 0.01) == pytest.approx(expected)
    small = (0.0, 0.0, 0.0, 0.001, 3.0, 4.0)  # Θ̂₄ below ε: divided by ε
    assert flexible.p_reference_accel(0.5, 0.1, 0.3, 0.2, small, 1.5, 0.01) == pytest.approx(
        expected * 2.0 / 0.01
    )


def test_regressors():
    assert flexible.regressors(1.0, 2.0, 3.0, 4.0, 5.0) == (
        (1.0, 2.0, 3.0, 0.0, 0.0, 0.0),
        (0.0, 0.0, 0.0, 3.0, 4.0, 5.0),
    )


def test_tracking_torque_eq_3_79():
    y, theta = (1.0, 2.0, 3.0, 0.0, 0.0, 0.0), (0.5, 0.25, 1.0, 7.0, 7.0, 7.0)
    expected = -2.0 * math.tanh(0.6) + (0.5 + 0.5 + 3.0) - 0.1
    assert flexible.tracking_torque(0.2, y, theta, 0.1, 2.0, 3.0) == pytest.approx(expected)


def test_theta_rate_eq_3_82_both_branches():
    out = flexible.theta_rate(
        (1.0, 0.001, 0.01), (2.0, 3.0, 1.0), (4.0, 5.0, 2.0), 0.5, 0.25, 2.0, 0.01, 0.04
    )
    # Θ_u = −(Y_θ s + Y_p r): −2, −2.75, −1; Θ̂ ≥ ε: γΘ_u, else γ√(Θ_u² + ε₁)
    assert out == pytest.approx((-4.0, 2.0 * math.sqrt(2.75**2 + 0.04), -2.0))


def test_theta_step_euler_and_bounds():
    out = flexible.theta_step((1.0, 0.1, 5.0), (2.0, -50.0, 100.0), 0.01, 5.5)
    assert out == pytest.approx((1.02, 0.0, 5.5))


def test_psi_bar_eq_3_72():
    phi_r = 0.5 * (1.0 + math.tanh(0.1 / 0.05))
    assert flexible.psi_bar(0.1, 2.0, 0.05) == pytest.approx(
        (-phi_r * 2.0, phi_r, -(1 - phi_r) * 2.0, 1 - phi_r)
    )


def test_xi_step_eq_3_73_and_its_projection():
    xi = (1.0, 0.2, 0.9, -0.1)
    psi = flexible.psi_bar(0.1, 2.0, 0.05)
    k = -3.0 * 0.4 * 0.002  # −Γ s Δ
    free = flexible.xi_step(xi, 0.1, 2.0, 0.4, 3.0, 0.05, 0.002, 0.1, 10.0, 5.0)
    assert free == pytest.approx(tuple(x + k * p for x, p in zip(xi, psi, strict=True)))
    # a large step: m̂ within [m_min, m_max], 0 ≤ m̂_r b̂_r ≤ mb_max, −mb_max ≤ m̂_l b̂_l ≤ 0
    assert flexible.xi_step(xi, 0.1, 2.0, 400.0, 3.0, 0.05, 0.002, 0.5, 1.5, 0.3) == pytest.approx(
        (1.5, 0.0, 0.9 + (-3.0 * 400.0 * 0.002) * psi[2], -0.1 + (-3.0 * 400.0 * 0.002) * psi[3])
    )
    lo = flexible.xi_step(xi, 0.1, 2.0, -400.0, 3.0, 0.05, 0.002, 0.5, 1.5, 0.3)
    assert lo[0] == pytest.approx(0.5) and lo[1] == pytest.approx(0.3)
    neg = flexible.xi_step(xi, -0.1, 2.0, -400.0, 3.0, 0.05, 0.002, 0.5, 1.5, 0.3)
    assert neg[2] == pytest.approx(0.5) and neg[3] == pytest.approx(0.0)
    pos = flexible.xi_step(xi, -0.1, 2.0, 400.0, 3.0, 0.05, 0.002, 0.5, 1.5, 0.3)
    assert pos[2] == pytest.approx(1.5) and pos[3] == pytest.approx(-0.3)


# The per-step functions clip with conditional expressions instead of min/max (speed); the
# module promises bitwise the plain formulas' results, signed zeros and NaN included.
EDGES = (-2.0, -1.0, -0.5, -0.0, 0.0, 0.3, 0.5, 1.0, 1.5, 2.0, math.inf, -math.inf, math.nan)


def _bits(values) -> list[bytes]:
    return [struct.pack("<d", float(x)) for x in values]


@pytest.mark.parametrize("x", EDGES)
def test_theta_step_clips_as_min_max_bitwise(x):
    bound = 1.5
    # a rate of −0: Θ̂ + Δ·(−0) is Θ̂ itself, −0 included (+0 would turn −0 into +0)
    out = flexible.theta_step((x, 0.25), (-0.0, -0.0), 0.002, bound)
    plain = [min(max(th + 0.002 * -0.0, 0.0), bound) for th in (x, 0.25)]
    assert _bits(out) == _bits(plain), (out, plain)


@pytest.mark.parametrize("x", EDGES)
def test_xi_step_projects_as_min_max_bitwise(x):
    m_min, m_max, mb_max = 0.5, 1.5, 1.0
    # s = 0: no adaptation, ξ̂ is only projected
    out = flexible.xi_step((x, x, x, x), 0.1, 2.0, 0.0, 3.0, 0.05, 0.002, m_min, m_max, mb_max)
    plain = (
        min(max(x, m_min), m_max),
        min(max(x, 0.0), mb_max),
        min(max(x, m_min), m_max),
        min(max(x, -mb_max), 0.0),
    )
    assert _bits(out) == _bits(plain), (out, plain)


@pytest.mark.parametrize("m_pp", EDGES)
def test_p_reference_accel_divides_by_max_of_theta4_and_eps_bitwise(m_pp):
    theta, eps = (0.0, 0.0, 0.0, m_pp, 3.0, 4.0), 0.5
    out = flexible.p_reference_accel(0.5, 0.1, 0.3, 0.2, theta, 1.5, eps)
    plain = (1.5 * math.tanh(0.3) + 0.2 - 3.0 * 0.5 - 4.0 * 0.1) / max(m_pp, eps)
    assert _bits([out]) == _bits([plain])


def test_vectors_of_different_lengths_are_refused():
    with pytest.raises(ValueError, match=r"^vectors of different lengths: 2 and 3$"):
        flexible.tracking_torque(0.2, (1.0, 2.0), (0.5, 0.25, 1.0), 0.1, 2.0, 3.0)
    with pytest.raises(ValueError):
        flexible.theta_rate((1.0, 1.0), (2.0, 3.0), (4.0,), 0.5, 0.25, 2.0, 0.01, 0.04)
    with pytest.raises(ValueError):
        flexible.theta_rate((1.0,), (2.0, 3.0), (4.0, 5.0), 0.5, 0.25, 2.0, 0.01, 0.04)
    with pytest.raises(ValueError):  # Y_θ and Y_p differ, Θ̂ as long as the shorter
        flexible.theta_rate((1.0,), (2.0, 3.0), (4.0,), 0.5, 0.25, 2.0, 0.01, 0.04)


def test_learn_disturbance_eq_3_80():
    w, s = np.array([0.1, -0.2, 0.3]), np.array([1.0, 2.0, -10.0])
    np.testing.assert_allclose(flexible.learn_disturbance(w, s, 0.5, 1.0), [0.6, 0.8, -1.0])
    # dt = 0 turns Q off whatever the cut-off; with dt, Q smooths the update
    np.testing.assert_allclose(flexible.learn_disturbance(w, s, 0.5, 1.0, q_cutoff_hz=1.0), [0.6, 0.8, -1.0])
    n = 4000
    alternating = np.where(np.arange(n) % 2, 1.0, -1.0)
    out = flexible.learn_disturbance(np.zeros(n), alternating, 0.5, 9.0, q_cutoff_hz=1.0, dt=0.002)
    assert np.max(np.abs(out[n // 4 : -n // 4])) < 0.01


def test_zero_phase_lowpass_of_a_trial_shorter_than_the_default_padding():
    """A 10-sample trial through the 4th-order filter: padded as far as it allows, no error."""
    x = np.full(10, 0.3)
    np.testing.assert_allclose(classic.zero_phase_lowpass(x, 5.0, 0.002, 4), x, atol=1e-9)
    np.testing.assert_allclose(classic.zero_phase_lowpass(x, 5.0, 0.002, 6), x, atol=1e-6)


def test_the_flexible_laws_reject_vectors_of_different_lengths():
    """A regressor and an estimate of different lengths are an error, not a silent
    truncation to the shorter one."""
    six, five = (1.0,) * 6, (1.0,) * 5
    with pytest.raises(ValueError):
        flexible.tracking_torque(0.1, six, five, 0.0, 1.0, 1.0)
    with pytest.raises(ValueError):
        flexible.theta_rate(five, six, six, 0.1, 0.1, 1.0, 0.01, 0.01)
    with pytest.raises(ValueError):
        flexible.theta_step(six, five, 0.01, 1.0)
    with pytest.raises(ValueError):
        flexible.xi_step((1.0, 0.2, 0.9, -0.1, 0.0), 0.1, 2.0, 0.4, 3.0, 0.05, 0.002, 0.1, 10.0, 5.0)


def test_learn_disturbance_defaults_to_no_q_filter_and_clips_both_ways():
    w, s = np.array([0.9, -0.9, 0.0, 0.5]), np.array([1.0, -1.0, 4.0, -1.0])
    expected = [1.0, -1.0, 1.0, 0.0]  # ŵ + φ s with φ = 0.5, within ±1
    np.testing.assert_allclose(flexible.learn_disturbance(w, s, 0.5, 1.0), expected)
    np.testing.assert_allclose(flexible.learn_disturbance(w, s, 0.5, 1.0, dt=0.002), expected)


def test_the_deadzone_inverses_compute_in_double_precision():
    """A float32 command (a policy's or a recorder's array) gives the float64 result of its
    value: the inverses do not round to the input's precision."""
    u32 = np.array([0.1, -0.7, 0.3], dtype=np.float32)
    u64 = u32.astype(np.float64)
    exact = deadzone.deadzone_inverse(u32, 0.28, -0.1, 1.0, 0.85)
    assert exact.dtype == np.float64
    np.testing.assert_array_equal(exact, deadzone.deadzone_inverse(u64, 0.28, -0.1, 1.0, 0.85))
    phi_r, phi_l = deadzone.smooth_weights(u32, 0.3)
    assert phi_r.dtype == phi_l.dtype == np.float64
    np.testing.assert_array_equal(phi_r, deadzone.smooth_weights(u64, 0.3)[0])
    xi = (1.0, 0.28, 0.85, -0.085)
    np.testing.assert_array_equal(
        deadzone.smooth_inverse(u32, xi, 0.3), deadzone.smooth_inverse(u64, xi, 0.3)
    )


# --- the literature's variants (laws/variants.py) -----------------------------------------

G2 = np.array([[1.0, 0.0], [1.0, 1.0]])  # a 2-sample lifted plant


def test_inversion_on_a_dense_model_with_regularisation():
    # (GᵀG + εI)⁻¹Gᵀe with ε = 1, e = [1, 1]: [[3, 1], [1, 2]]⁻¹ [2, 1] = [0.6, 0.2]
    u, e = np.array([[2.0], [2.0]]), np.array([[1.0], [1.0]])
    np.testing.assert_allclose(variants.inversion_update(u, e, G2, 0.5, 1.0), [[2.3], [2.1]], rtol=1e-12)
    with pytest.raises(ValueError, match="eps -1.0 must be >= 0"):
        variants.inversion_update(u, e, G2, 1.0, -1.0)


def _mimo(n_steps=6):
    rng = np.random.default_rng(3)
    a = 0.5 * rng.standard_normal((2, 2)) / 2
    return LinearSystem(
        a, rng.standard_normal((2, 2)), rng.standard_normal((2, 2)), 0.1 * rng.standard_normal((2, 2))
    ), n_steps


def test_norm_optimal_riccati_equals_the_lifted_solution_with_two_inputs():
    """The Riccati recursion solves the same problem as the lifted matrices, also for an
    LTI and an LTV system with two inputs and outputs, with the S term."""
    system, n = _mimo()
    rng = np.random.default_rng(4)
    u, e = rng.standard_normal((n, 2)), rng.standard_normal((n, 2))
    g = lifted.lifted(system, n)
    for q, r, s in ((1.0, 0.1, 0.0), (2.0, 0.5, 0.3)):
        dense = variants.norm_optimal_update(u, e, g, q, r, s)
        np.testing.assert_allclose(
            variants.norm_optimal_update(u, e, system, q, r, s), dense, rtol=1e-9, atol=1e-12
        )
    ltv = LinearSystem(*(np.repeat(x[None], n, axis=0) for x in (system.a, system.b, system.c, system.d)))
    np.testing.assert_allclose(
        variants.norm_optimal_update(u, e, ltv, 2.0, 0.5, 0.3),
        variants.norm_optimal_update(u, e, g, 2.0, 0.5, 0.3),
        rtol=1e-9,
        atol=1e-12,
    )


def test_frequency_response_is_scipy_s():
    system, _ = _mimo()
    freqs, dt = np.array([0.0, 1.0, 7.5, 20.0]), 0.01
    out = variants.frequency_response(system, freqs, dt)
    for i in range(2):  # scipy: one input and one output at a time
        for j in range(2):
            sys_ij = signal.dlti(
                system.a, system.b[:, j : j + 1], system.c[i : i + 1], system.d[i : i + 1, j : j + 1], dt=dt
            )
            _, h = signal.dfreqresp(sys_ij, w=2 * np.pi * freqs * dt)
            np.testing.assert_allclose(out[:, i, j], h, rtol=1e-10)
