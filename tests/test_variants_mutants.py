"""The literature's ILC laws (ilc_mj/control/laws/variants.py) on cases small enough to solve
by hand: every weight, default, bound, branch and error message of each law (milliseconds,
no physics: the fast selection `make mutation` runs against the laws).

The plants: G2 = [[1, 0], [1, 1]] (2 samples) and G3 (3 samples), the lifted matrices of
x_{k+1} = 0.5 x_k + u_k, y_k = x_k + u_k (Markov parameters D = 1, CB = 1, CAB = 0.5), which
FIRST_ORDER is as a LinearSystem; every expected number is derived in the comments.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy import signal

from ilc_mj.control import lifted
from ilc_mj.control.laws import variants as v
from ilc_mj.control.lifted import LinearSystem
from ilc_mj.errors import IlcError

FIRST_ORDER = LinearSystem(np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[1.0]]))
G3 = np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.5, 1.0, 1.0]])
G2 = G3[:2, :2]
# Two channels of FIRST_ORDER side by side: lifted rows k·p + i, so G2 ⊗ I₂.
TWIN = LinearSystem(0.5 * np.eye(2), np.eye(2), np.eye(2), np.eye(2))
G2_TWIN = np.kron(G2, np.eye(2))


def col(*x) -> np.ndarray:
    """Returns a (N, 1) single-channel trial."""
    return np.array(x, dtype=float)[:, None]


def _random_ltv(n: int, seed: int = 5) -> LinearSystem:
    """A time-varying system with 2 states, 2 inputs and 2 outputs whose matrices differ at
    every sample (so a law that reads sample 0's, or the wrong sample's, is wrong)."""
    rng = np.random.default_rng(seed)
    return LinearSystem(
        0.4 * rng.standard_normal((n, 2, 2)),
        rng.standard_normal((n, 2, 2)),
        rng.standard_normal((n, 2, 2)),
        0.3 * rng.standard_normal((n, 2, 2)),
    )


# --- weights ---------------------------------------------------------------------------------


def test_weight_matrix_of_a_scalar_and_of_a_matrix():
    np.testing.assert_array_equal(v.weight_matrix(2.5, 3), 2.5 * np.eye(3))
    w = v.weight_matrix(np.array([[2, 1], [1, 3]]), 2)  # integers: returned as floats
    assert w.dtype == np.float64
    np.testing.assert_array_equal(w, [[2.0, 1.0], [1.0, 3.0]])


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((np.ones(3), 2), "weight: expected a scalar or a (2, 2) matrix, got shape (3,)"),
        ((np.ones((3, 3)), 2, "q"), "q: expected a scalar or a (2, 2) matrix, got shape (3, 3)"),
        ((np.array([[1.0, 0.5], [0.0, 1.0]]), 2, "r"), "r: the weight matrix must be symmetric"),
    ],
)
def test_weight_matrix_errors(args, message):
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        v.weight_matrix(*args)


def test_weights_accept_zero_q_and_s_and_reject_what_makes_the_update_not_unique():
    qm, rm, sm = v._weights(0.0, 1e-9, 0.0, 2, 1)  # Q = 0, S = 0 are semi-definite: allowed
    np.testing.assert_array_equal(qm, np.zeros((2, 2)))
    np.testing.assert_array_equal(rm, [[1e-9]])
    np.testing.assert_array_equal(sm, [[0.0]])
    qm, rm, sm = v._weights(np.array([[2.0, 1.0], [1.0, 2.0]]), 0.0, 0.5, 2, 1)  # R = 0, S > 0
    np.testing.assert_array_equal(qm, [[2.0, 1.0], [1.0, 2.0]])
    np.testing.assert_array_equal(sm, [[0.5]])


@pytest.mark.parametrize(
    ("q", "r", "s", "message"),
    [
        (-1.0, 1.0, 0.0, "q: the weight must be positive semi-definite"),
        (np.array([[1.0, 2.0], [2.0, 1.0]]), 1.0, 0.0, "q: the weight must be positive semi-definite"),
        (1.0, 1.0, -0.5, "s: the weight must be positive semi-definite"),
        (1.0, -0.5, 1.0, "r: the weight must be positive semi-definite"),
        (1.0, 0.0, 0.0, "r + s: must be positive definite (r > 0 for the norm-optimal update)"),
        (np.ones((3, 3)), 1.0, 0.0, "q: expected a scalar or a (2, 2) matrix, got shape (3, 3)"),
        (1.0, np.ones((2, 2)), 0.0, "r: expected a scalar or a (1, 1) matrix, got shape (2, 2)"),
        (1.0, 1.0, np.ones((2, 2)), "s: expected a scalar or a (1, 1) matrix, got shape (2, 2)"),
    ],
)
def test_weights_errors(q, r, s, message):
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        v._weights(q, r, s, 2, 1)


def test_block_diagonal_helpers_are_the_kronecker_product():
    w = np.array([[1.0, 2.0], [3.0, 4.0]])
    h = np.ones((6, 6))
    v._add_block_diagonal(h, w, 3)
    np.testing.assert_array_equal(h, 1.0 + np.kron(np.eye(3), w))
    np.testing.assert_array_equal(v._block_diag(w, 3).toarray(), np.kron(np.eye(3), w))


def test_norm_optimal_cost_every_term():
    # G2, u = [1, 0], u⁺ = [2, 1]: Δu = [1, 1], GΔu = [1, 2], e = [3, 3] → e⁺ = [2, 1].
    # J = Q·5 + R·2 + S·(4 + 1) with Q = 2, R = 3, S = 0.5: 10 + 6 + 2.5 = 18.5.
    args = (col(2, 1), col(1, 0), col(3, 3), G2)
    assert v.norm_optimal_cost(*args, 2.0, 3.0, 0.5) == pytest.approx(18.5, rel=1e-15)
    assert v.norm_optimal_cost(*args, 2.0, 3.0) == pytest.approx(16.0, rel=1e-15)  # S = 0 by default
    # two outputs of one input: Q a matrix over the outputs, e⁺ = [1, 2] at one sample:
    # e⁺ᵀ[[2, 1], [1, 3]]e⁺ = 2 + 4 + 12 = 18; Δu = 1 with R = 1, u⁺ = 1 with S = 1.
    g = np.array([[1.0], [1.0]])
    cost = v.norm_optimal_cost(
        np.array([[1.0]]), np.zeros((1, 1)), np.array([[2.0, 3.0]]), g, [[2, 1], [1, 3]], 1.0, 1.0
    )
    assert cost == pytest.approx(20.0, rel=1e-15)


# --- qpd ---------------------------------------------------------------------------------------


def test_qpd_learning_matrix_by_hand():
    # n = 3, Δ = 0.5 s: np.gradient's matrix is [[−1, 1, 0], [−½, 0, ½], [0, −1, 1]]/Δ
    # = [[−2, 2, 0], [−1, 0, 1], [0, −2, 2]]; L = kp·I + kd·D, lead 1 takes row min(k + 1, 2).
    d = np.array([[-2.0, 2.0, 0.0], [-1.0, 0.0, 1.0], [0.0, -2.0, 2.0]])
    l0 = 3.0 * np.eye(3) + 0.5 * d
    np.testing.assert_allclose(v.qpd_learning_matrix(3, 3.0, 0.5, 0, 0.5), l0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(v.qpd_learning_matrix(3, 3.0, 0.5, 1, 0.5), l0[[1, 2, 2]], rtol=0, atol=1e-15)


def _butter_filtfilt(x: np.ndarray, cutoff_hz: float, dt: float, order: int) -> np.ndarray:
    """The zero-phase Butterworth written out with scipy (odd padding 3·(order + 1))."""
    b, a = signal.butter(order, cutoff_hz * 2.0 * dt)
    return signal.filtfilt(b, a, x, axis=0, padtype="odd", padlen=min(3 * (order + 1), x.shape[0] - 1))


def test_lowpass_matrix_is_the_q_filter_and_second_order_by_default():
    n, dt = 40, 0.01
    x = np.random.default_rng(1).standard_normal(n)
    for order in (1, 2):
        m = v.lowpass_matrix(n, 5.0, dt, order)
        np.testing.assert_allclose(m @ x, _butter_filtfilt(x, 5.0, dt, order), rtol=0, atol=1e-12)
    np.testing.assert_allclose(v.lowpass_matrix(n, 5.0, dt) @ x, _butter_filtfilt(x, 5.0, dt, 2), atol=1e-12)
    np.testing.assert_array_equal(v.lowpass_matrix(4, 0.0, dt), np.eye(4))  # cutoff 0: Q = I


def test_qpd_update_filters_with_a_second_order_q_by_default():
    n, dt = 40, 0.01
    rng = np.random.default_rng(2)
    u, e = rng.standard_normal((n, 1)), rng.standard_normal((n, 1))
    raw = u + 2.0 * e  # kp = 2, kd = 0, lead 0: L e = 2e
    np.testing.assert_allclose(
        v.qpd_update(u, e, 2.0, 0.0, 0, 5.0, dt), _butter_filtfilt(raw, 5.0, dt, 2), atol=1e-12
    )
    np.testing.assert_allclose(
        v.qpd_update(u, e, 2.0, 0.0, 0, 5.0, dt, order=1), _butter_filtfilt(raw, 5.0, dt, 1), atol=1e-12
    )


def test_qpd_iteration_matrix_by_hand():
    # No Q, kd = 0, lead 1, kp = 0.5 on G3: L = 0.5·[[0, 1, 0], [0, 0, 1], [0, 0, 1]],
    # L G3 = 0.5·[[1, 1, 0], [0.5, 1, 1], [0.5, 1, 1]], M = I − L G3.
    expected = np.array([[0.5, -0.5, 0.0], [-0.25, 0.5, -0.5], [-0.25, -0.5, 0.5]])
    m = v.qpd_iteration_matrix(G3, 0.5, 0.0, 1, 0.0, 0.01)
    np.testing.assert_allclose(m, expected, rtol=0, atol=1e-15)
    # with Q (second order by default): Q·M, Q the filter's matrix
    n, dt = 30, 0.01
    g = lifted.lifted(FIRST_ORDER, n)
    plain = v.qpd_iteration_matrix(g, 0.5, 0.0, 1, 0.0, dt)
    for order, kwargs in ((2, {}), (1, {"order": 1})):
        m_q = v.qpd_iteration_matrix(g, 0.5, 0.0, 1, 5.0, dt, **kwargs)
        q = np.stack([_butter_filtfilt(col_, 5.0, dt, order) for col_ in np.eye(n)], axis=1)
        np.testing.assert_allclose(m_q, q @ plain, rtol=0, atol=1e-12, err_msg=f"order {order}")


def test_frequency_response_of_a_first_order_system_and_its_lti_check():
    # G(z) = C B/(z − A) + D = 1/(z − 0.5) + 1; at 0 Hz: 1/0.5 + 1 = 3; at Nyquist (z = −1): 1/3.
    out = v.frequency_response(FIRST_ORDER, [0, 25], 0.02)
    assert out.shape == (2, 1, 1)
    np.testing.assert_allclose(out[:, 0, 0], [3.0, 1.0 / 3.0], rtol=1e-14, atol=1e-15)
    ltv = FIRST_ORDER.over(3)
    with pytest.raises(ValueError, match=r"^frequency_response: needs an LTI LinearSystem$"):
        v.frequency_response(ltv, [1.0], 0.02)


def test_frequency_response_of_two_states_and_one_input():
    # A = diag(0.5, −0.5), B = [1, 1]ᵀ, C = [1, 1], D = 0: G(z) = 1/(z − 0.5) + 1/(z + 0.5);
    # at z = 1: 2 + 2/3 = 8/3; at z = −1: −2/3 − 2 = −8/3.
    two = LinearSystem(np.diag([0.5, -0.5]), np.ones((2, 1)), np.ones((1, 2)), np.zeros((1, 1)))
    out = v.frequency_response(two, np.array([0.0, 25.0]), 0.02)
    np.testing.assert_allclose(out[:, 0, 0], [8 / 3, -8 / 3], rtol=1e-14)


def test_frequency_response_is_the_per_frequency_solve_bitwise():
    # a MIMO system (5 states, 3 inputs, 2 outputs, D ≠ 0): the stacked solve is LAPACK's per
    # frequency, as C (zI − A)⁻¹B + D written one frequency at a time
    rng = np.random.default_rng(3)
    system = LinearSystem(
        0.3 * rng.standard_normal((5, 5)),
        rng.standard_normal((5, 3)),
        rng.standard_normal((2, 5)),
        rng.standard_normal((2, 3)),
    )
    freqs, dt = np.linspace(0.01, 50.0, 301), 0.01
    one_by_one = [
        system.c @ np.linalg.solve(z * np.eye(5) - system.a, system.b) + system.d
        for z in np.exp(1j * 2.0 * np.pi * freqs * dt)
    ]
    out = v.frequency_response(system, freqs, dt)
    assert out.shape == (301, 2, 3)
    np.testing.assert_array_equal(out, np.array(one_by_one))


def test_qpd_frequency_factor_at_a_quarter_of_the_sample_rate():
    # G = z⁻¹, lead 0, f = 1/(4Δ): z = j, z⁻¹ = −j, (z − z⁻¹)/(2Δ) = j/Δ, so
    # L G = (kp + j kd/Δ)(−j) = kd/Δ − j kp and |1 − L G|² = (1 − kd/Δ)² + kp².
    # kp = 0.5, kd/Δ = 0.25: √(0.5625 + 0.25).
    delay = LinearSystem(np.zeros((1, 1)), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1)))
    dt = 0.01
    out = v.qpd_frequency_factor(delay, np.array([25.0]), dt, 0.5, 0.25 * dt, 0, 0.0)
    np.testing.assert_allclose(out, math.sqrt(0.8125), rtol=1e-12)
    # a cut-off of exactly 1 Hz is on (only ≤ 0 is off): |H|² = ½ at 1 Hz
    out = v.qpd_frequency_factor(delay, np.array([1.0]), dt, 0.5, 0.0, 1, cutoff_hz=1.0)
    np.testing.assert_allclose(out, 0.25, rtol=1e-9)


def test_qpd_frequency_factor_derivative_term_and_a_cutoff_above_nyquist():
    # G = z⁻¹, lead 1, kp = 0: L G = kd (z − z⁻¹)/(2Δ) = j kd sin(ωΔ)/Δ, so the factor is
    # √(1 + (kd sin(ωΔ)/Δ)²).
    delay = LinearSystem(np.zeros((1, 1)), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1)))
    dt, kd = 0.01, 0.004
    freqs = np.array([2.0, 12.5])
    expected = np.sqrt(1.0 + (kd * np.sin(2 * np.pi * freqs * dt) / dt) ** 2)
    out = v.qpd_frequency_factor(delay, freqs, dt, kp=0.0, kd=kd, lead=1, cutoff_hz=0.0)
    np.testing.assert_allclose(out, expected, rtol=1e-12)
    # kp = 1, kd = 0: 1 − L G = 0 at every frequency; lead 0 instead: |1 − z⁻¹| = 2|sin(ωΔ/2)|.
    np.testing.assert_allclose(v.qpd_frequency_factor(delay, freqs, dt, 1.0, 0.0, 1, 0.0), 0.0, atol=1e-15)
    np.testing.assert_allclose(
        v.qpd_frequency_factor(delay, freqs, dt, 1.0, 0.0, 0, 0.0),
        2 * np.abs(np.sin(np.pi * freqs * dt)),
        rtol=1e-12,
    )
    # A cutoff past Nyquist is held at 0.99 of it; Q is second order by default: |H|².
    wn = 2 * np.pi * freqs * dt
    for order in (2, 3):
        sos = signal.butter(order, 0.99, output="sos")
        q = np.abs(signal.sosfreqz(sos, worN=wn)[1]) ** 2
        kwargs = {} if order == 2 else {"order": order}
        out = v.qpd_frequency_factor(delay, freqs, dt, 0.5, 0.0, 1, cutoff_hz=80.0, **kwargs)
        np.testing.assert_allclose(out, 0.5 * q, rtol=1e-12)


# --- gradient ------------------------------------------------------------------------------------


def test_gradient_step_bound_of_g2():
    # G2 G2ᵀ = [[1, 1], [1, 2]]: σ_max² = (3 + √5)/2, so 2/σ² = 4/(3 + √5) = 3 − √5.
    assert v.gradient_step_bound(G2, 2) == pytest.approx(3.0 - math.sqrt(5.0), rel=1e-14)
    assert v.gradient_step_bound(FIRST_ORDER, 2) == pytest.approx(3.0 - math.sqrt(5.0), rel=1e-8)


def test_optimal_step_of_a_small_gradient_and_of_none():
    # Gᵀe = [0.1, 0]: G Gᵀe = [0.1, 0.1], β* = 0.01/0.02 = 0.5 (a denominator below 1).
    assert v.optimal_step(G2, col(0.1, 0.0)) == pytest.approx(0.5, rel=1e-14)
    # Gᵀe = 0 (no error): no step, not 0/0.
    assert v.optimal_step(G2, col(0.0, 0.0)) == 0.0
    np.testing.assert_array_equal(v.gradient_update(col(1, 2), col(0, 0), G2), col(1, 2))


# --- norm-optimal ----------------------------------------------------------------------------


def test_norm_optimal_defaults_are_q_1_r_1e_3_s_0():
    # Δu = (GᵀG + 10⁻³ I)⁻¹ Gᵀe on G2, e = [1, 1]: GᵀG = [[2, 1], [1, 1]], Gᵀe = [2, 1].
    h = np.array([[2.001, 1.0], [1.0, 1.001]])
    expected = np.linalg.solve(h, [2.0, 1.0])
    for model in (G2, FIRST_ORDER):
        out = v.norm_optimal_update(col(0, 0), col(1, 1), model)
        np.testing.assert_allclose(out[:, 0], expected, rtol=1e-11)
    assert v.norm_optimal_update(col(1, 1), col(0, 0), G2) == pytest.approx(col(1, 1), rel=1e-14)  # s = 0


def test_norm_optimal_step_lifted_has_no_s_term_by_default():
    # G2, Q = R = 1, u = [1, 0], e = [1, 1]: Δu = (GᵀG + I)⁻¹Gᵀe = [0.6, 0.2] whatever u is
    np.testing.assert_allclose(v.norm_optimal_step_lifted(col(1, 0), col(1, 1), G2, 1.0, 1.0), col(0.6, 0.2))


def test_norm_optimal_with_two_outputs_and_a_q_matrix():
    # One sample, one input, two outputs y = [u, u] (D = [1, 1]ᵀ), Q = [[2, 1], [1, 2]],
    # e = [1, 0], R = 1: GᵀQG = 6, GᵀQe = 3 → Δu = 3/7; with S = 1 and u = 1: (3 − 1)/8.
    q = np.array([[2.0, 1.0], [1.0, 2.0]])
    g = np.array([[1.0], [1.0]])
    one = LinearSystem(np.array([[0.3]]), np.array([[1.0]]), np.array([[0.7], [-0.2]]), g)
    e = np.array([[1.0, 0.0]])
    for model in (g, one):
        np.testing.assert_allclose(
            v.norm_optimal_update(np.zeros((1, 1)), e, model, q, 1.0), [[3 / 7]], rtol=1e-14
        )
        np.testing.assert_allclose(
            v.norm_optimal_update(np.ones((1, 1)), e, model, q, 1.0, 1.0), [[1.25]], rtol=1e-14
        )


def test_riccati_on_a_time_varying_system_equals_the_lifted_solution():
    n = 5
    ltv = _random_ltv(n)
    rng = np.random.default_rng(6)
    u, e = rng.standard_normal((n, 2)), rng.standard_normal((n, 2))
    q = np.array([[2.0, 0.5], [0.5, 1.0]])
    r = np.array([[0.3, 0.1], [0.1, 0.2]])
    s = np.array([[0.2, 0.0], [0.0, 0.1]])
    g = lifted.lifted(ltv, n)
    dense = v.norm_optimal_update(u, e, g, q, r, s)
    # the lifted solution written out: (GᵀQ̄G + R̄ + S̄)Δu = GᵀQ̄e − S̄u, bars: I_N ⊗ W
    qb, rb, sb = (np.kron(np.eye(n), w) for w in (q, r, s))
    by_hand = np.linalg.solve(g.T @ qb @ g + rb + sb, g.T @ qb @ e.reshape(-1) - sb @ u.reshape(-1))
    np.testing.assert_allclose(dense - u, by_hand.reshape(n, 2), rtol=1e-10, atol=1e-12)
    gains = v.riccati_gains(ltv, n, q, r, s)
    np.testing.assert_allclose(v.riccati_step(gains, u, e), by_hand.reshape(n, 2), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(
        v.norm_optimal_update(u, e, ltv, q, r, s, gains=gains), dense, rtol=1e-9, atol=1e-12
    )
    # a longer LTV system is used over the trial's first n samples
    longer = LinearSystem(*(np.concatenate([x, x[:2]]) for x in (ltv.a, ltv.b, ltv.c, ltv.d)))
    np.testing.assert_allclose(v.norm_optimal_update(u, e, longer, q, r, s), dense, rtol=1e-9, atol=1e-12)


def test_riccati_gains_by_hand_and_their_reuse():
    # FIRST_ORDER over 2 samples, Q = R = 1: error system z_{k+1} = 0.5 z_k + Δ_k,
    # ŷ_k = z_k + Δ_k. Last stage (P_2 = 0): H = [[1, 1], [1, 2]] → H_uu = 2, K_1 = −½,
    # P_1 = 1 − ½ = ½. First: H = [[1, 1], [1, 2]] + [0.5, 1]ᵀ·½·[0.5, 1] = [[1.125, 1.25], [1.25, 2.5]]
    # → K_0 = −0.5, H_uu⁻¹ = 0.4; (A + B K)ᵀ = 0.5 − 0.5 = 0 at both samples.
    gains = v.riccati_gains(FIRST_ORDER, 2, 1.0, 1.0)
    np.testing.assert_allclose(gains.k[:, 0, 0], [-0.5, -0.5], rtol=1e-15)
    np.testing.assert_allclose(gains.huu_inv[:, 0, 0], [0.4, 0.5], rtol=1e-15)
    np.testing.assert_allclose(gains.acl_t[:, 0, 0], [0.0, 0.0], atol=1e-15)
    # they keep the weights they were built for, as matrices
    np.testing.assert_array_equal(gains.q, [[1.0]])
    np.testing.assert_array_equal(gains.r, [[1.0]])
    np.testing.assert_array_equal(gains.s, [[0.0]])
    # reused, the gains decide the weights: R = 1 gives [0.6, 0.2] even if r says otherwise
    out = v.norm_optimal_update(col(0, 0), col(1, 1), FIRST_ORDER, r=5.0, gains=gains)
    np.testing.assert_allclose(out, col(0.6, 0.2), rtol=1e-14)


def test_riccati_step_checks_the_trial_length():
    gains = v.riccati_gains(FIRST_ORDER, 3, 1.0, 1.0)
    message = "riccati_step: the gains are for 3 samples, got u (3, 1), e (2, 1)"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        v.riccati_step(gains, np.zeros((3, 1)), np.zeros((2, 1)))
    message = "riccati_step: the gains are for 3 samples, got u (4, 1), e (3, 1)"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        v.riccati_step(gains, np.zeros((4, 1)), np.zeros((3, 1)))


# --- inversion -----------------------------------------------------------------------------------


def test_inversion_defaults_and_its_riccati_weights():
    # α = 1, ε = 10⁻⁸ by default: G2⁻¹[1, 1] = [1, 0] to ~1e-8.
    for model in (G2, FIRST_ORDER):
        np.testing.assert_allclose(v.inversion_update(col(0, 0), col(1, 1), model), col(1, 0), atol=1e-7)
    # ε = 1 by Riccati: Q = I, R = εI, S = 0 → (GᵀG + I)⁻¹Gᵀe = [0.6, 0.2] (as lifted); α = 0.5
    for model in (G2, FIRST_ORDER):
        out = v.inversion_update(col(2, 2), col(1, 1), model, 0.5, 1.0)
        np.testing.assert_allclose(out, col(2.3, 2.1), rtol=1e-13)
    # reused gains (R = 1 here): ε is then theirs, only α applies
    gains = v.riccati_gains(FIRST_ORDER, 2, 1.0, 1.0, 0.0)
    out = v.inversion_update(col(0, 0), col(1, 1), FIRST_ORDER, alpha=2.0, eps=1e-6, gains=gains)
    np.testing.assert_allclose(out, col(1.2, 0.4), rtol=1e-13)


def test_inversion_rejects_a_negative_eps_only():
    with pytest.raises(ValueError, match=r"^inversion_update: eps -0\.5 must be >= 0$"):
        v.inversion_update(col(0, 0), col(1, 1), FIRST_ORDER, 1.0, -0.5)
    # ε = 0 on a dense G: least squares, exact on the invertible G2
    np.testing.assert_allclose(v.inversion_update(col(0, 0), col(1, 3), G2, 1.0, 0.0), col(1, 2), atol=1e-14)
    # two channels (lifted rows k·p + i): each is G2⁻¹ of its own error, [1, 1] → [1, 0], [1, 3] → [1, 2]
    out = v.inversion_update(np.zeros((2, 2)), np.array([[1.0, 1.0], [1.0, 3.0]]), G2_TWIN, 1.0, 0.0)
    np.testing.assert_allclose(out, [[1.0, 1.0], [0.0, 2.0]], atol=1e-14)


# --- constrained ---------------------------------------------------------------------------------


def _both(kind: str):
    """G2 (dense, condensed QP) or FIRST_ORDER (state-space QP): the same 2-sample plant."""
    return G2 if kind == "dense" else FIRST_ORDER


@pytest.mark.parametrize("kind", ["dense", "state-space"])
def test_constrained_active_bound_with_the_s_term(kind):
    # G2, Q = R = S = 1, u = [1, 0], e = [1, 1]; free optimum u⁺ = [13, 3]/11 (u⁺(0) > 1).
    # With u⁺(0) ≤ 1 active (Δ0 = 0): J(Δ1) = 1 + (1 − Δ1)² + Δ1² + 1 + Δ1² → Δ1 = ⅓;
    # ∂J/∂Δ0 there = −2 − 2·⅔ + 0 + 2 = −4/3 < 0, so the bound holds: u⁺ = [1, ⅓].
    out = v.constrained_update(col(1, 0), col(1, 1), _both(kind), 1, 1.0, 1.0, 1.0, u_max=col(1.0, np.inf))
    np.testing.assert_allclose(out, col(1.0, 1 / 3), atol=1e-9)
    free = v.constrained_update(col(1, 0), col(1, 1), _both(kind), 1, 1.0, 1.0, 1.0)
    np.testing.assert_allclose(free, col(13 / 11, 3 / 11), atol=1e-9)
    # a lower bound: u⁺(1) ≥ 0.5 active → Δ1 = 0.5, then ∂J/∂Δ0 = 0:
    # −2(1 − Δ0) − 2(0.5 − Δ0) + 2Δ0 + 2(1 + Δ0) = 8Δ0 − 1 → Δ0 = ⅛; u⁺ = [1.125, 0.5].
    low = v.constrained_update(col(1, 0), col(1, 1), _both(kind), 1, 1.0, 1.0, 1.0, u_min=col(-np.inf, 0.5))
    np.testing.assert_allclose(low, col(1.125, 0.5), atol=1e-9)


@pytest.mark.parametrize("kind", ["dense", "state-space"])
def test_constrained_defaults_are_the_norm_optimal_defaults(kind):
    # q = 1, r = 1e-3, s = 0, no bounds: (GᵀG + 10⁻³ I)⁻¹Gᵀe on G2, e = [1, 1]
    expected = np.linalg.solve(np.array([[2.001, 1.0], [1.0, 1.001]]), [2.0, 1.0])
    out = v.constrained_update(col(0, 0), col(1, 1), _both(kind), 1)
    np.testing.assert_allclose(out[:, 0], expected, rtol=0, atol=1e-6)
    qp = v.ConstrainedQP(_both(kind), 2)
    np.testing.assert_allclose(qp.solve(col(0, 0), col(1, 1), 1)[:, 0], expected, rtol=0, atol=1e-6)


@pytest.mark.parametrize("kind", ["dense", "state-space"])
def test_constrained_zero_rate_and_equal_bounds(kind):
    # rate 0: u⁺(1) = u⁺(0) = d, J = (1 − d)² + (1 − 2d)² + 2d² (Q = R = 1, u = 0, e = [1, 1])
    # → 14d − 6 = 0, d = 3/7.
    out = v.constrained_update(col(0, 0), col(1, 1), _both(kind), 1, 1.0, 1.0, rate=0.0)
    np.testing.assert_allclose(out, col(3 / 7, 3 / 7), atol=1e-9)
    # the rate bounds u⁺'s own change, u⁺(1) − u⁺(0) = u(1) − u(0) + Δ1 − Δ0: from u = [0, 1]
    # with rate 0 the answer is the same u⁺
    out = v.constrained_update(col(0, 1), col(1, 0), _both(kind), 1, 1.0, 1.0, rate=0.0)
    # e⁺ = e − GΔ with Δ = [d, d − 1]: e⁺ = [1 − d, 0 − 2d + 1]; J = (1 − d)² + (1 − 2d)² + d² + (d − 1)²
    # → −2(1 − d) − 4(1 − 2d) + 2d + 2(d − 1) = 14d − 8 = 0, d = 4/7.
    np.testing.assert_allclose(out, col(4 / 7, 4 / 7), atol=1e-9)
    # u_min = u_max pins u⁺ (allowed: the bounds are not crossed)
    pinned = v.constrained_update(
        col(0, 0), col(1, 1), _both(kind), 1, 1.0, 1.0, u_min=col(0.2, -0.1), u_max=col(0.2, -0.1)
    )
    np.testing.assert_allclose(pinned, col(0.2, -0.1), atol=1e-9)


@pytest.mark.parametrize("kind", ["dense", "state-space"])
def test_constrained_rate_per_channel(kind):
    # Two independent copies of the 2-sample plant: rate 0 on channel 0 (→ 3/7, 3/7 above),
    # none on channel 1 (inf: the free optimum [0.6, 0.2]).
    model = G2_TWIN if kind == "dense" else TWIN
    e = np.ones((2, 2))
    out = v.constrained_update(np.zeros((2, 2)), e, model, 1, 1.0, 1.0, rate=[0.0, np.inf])
    np.testing.assert_allclose(out, [[3 / 7, 0.6], [3 / 7, 0.2]], atol=1e-9)
    # u_max per sample and channel, broadcast from (2, 2)
    capped = v.constrained_update(
        np.zeros((2, 2)), e, model, 1, 1.0, 1.0, u_max=[[0.3, np.inf], [np.inf, 0.1]]
    )
    # channel 0: [0.3, 0.35] (u⁺(0) ≤ 0.3); channel 1, u⁺(1) ≤ 0.1: Δ1 = 0.1 then
    # ∂J/∂Δ0 = −2(1 − Δ0) − 2(0.9 − Δ0) + 2Δ0 = 6Δ0 − 3.8 → Δ0 = 19/30.
    np.testing.assert_allclose(capped, [[0.3, 19 / 30], [0.35, 0.1]], atol=1e-9)


@pytest.mark.parametrize("kind", ["dense", "state-space"])
def test_constrained_with_two_outputs_and_a_q_matrix(kind):
    # One input, two outputs y = [x + u, x + u] over 2 samples (each output FIRST_ORDER's),
    # Q = [[2, 1], [1, 2]], R = 1: the free Δu is the norm-optimal one; u⁺ ≤ 0.2 caps both.
    system = LinearSystem(
        np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0], [1.0]]), np.array([[1.0], [1.0]])
    )
    g = lifted.lifted(system, 2)
    model = g if kind == "dense" else system
    q = np.array([[2.0, 1.0], [1.0, 2.0]])
    e = np.array([[1.0, 0.0], [0.5, 0.5]])
    # Σ over outputs of Q: y = [1, 1]ᵀ·(GΔ) per sample, so the problem is G2's with Q = 6 and
    # (GᵀQe)_j = Σ_k G2[k, j]·[1, 1]Q e_k = G2ᵀ[3, 3] = [6, 3]: (6 G2ᵀG2 + I)Δ = [6, 3].
    h = 6.0 * G2.T @ G2 + np.eye(2)
    free = np.linalg.solve(h, [6.0, 3.0])
    out = v.constrained_update(np.zeros((2, 1)), e, model, 1, q, 1.0)
    np.testing.assert_allclose(out[:, 0], free, atol=1e-8)
    capped = v.constrained_update(np.zeros((2, 1)), e, model, 1, q, 1.0, u_max=0.2)
    # free = [24, 3]/55; with u⁺(0) = 0.2 held: 7Δ1 = 3 − 6·0.2 → Δ1 = 1.8/7 > 0.2, also held
    # (the gradients 13·0.2 + 6·0.2 − 6 and 6·0.2 + 7·0.2 − 3 are both < 0 there)
    np.testing.assert_allclose(capped, col(0.2, 0.2), atol=1e-8)


@pytest.mark.parametrize("kind", ["dense", "state-space"])
def test_constrained_free_optimum_inside_the_bounds_skips_osqp(kind, monkeypatch):
    # G2, Q = R = S = 1, u = [1, 0], e = [1, 1]: the free optimum [13, 3]/11 (above) is inside
    # [−2, 2] and its change 10/11 within a rate of 1: it is the answer, OSQP never set up.
    qp = v.ConstrainedQP(_both(kind), 2, 1.0, 1.0, 1.0, u_min=-2.0, u_max=2.0, rate=1.0)
    # a clock of our own, 0.25 s a reading: the free step's solve_time is its two readings'
    # difference (no real clock read, so nothing here depends on the machine's speed)
    ticks = iter(np.arange(1, 100) * 0.25 + 10.0)
    monkeypatch.setattr(v.time, "perf_counter", lambda: float(next(ticks)))
    out = qp.solve(col(1, 0), col(1, 1), 1)
    monkeypatch.undo()
    np.testing.assert_allclose(out, col(13 / 11, 3 / 11), rtol=0, atol=1e-14)
    assert qp._solver is None
    assert qp.info.iter == 0 and qp.info.status == "free optimum feasible"
    assert qp.info.status_polish is None and qp.info.status_val is None
    assert qp.info.solve_time == 0.25  # the seconds of the free step: end − start
    # it is the norm-optimal update: bitwise the Riccati one on a LinearSystem, the lifted
    # Cholesky one to round-off on the dense G
    free = v.norm_optimal_update(col(1, 0), col(1, 1), _both(kind), 1.0, 1.0, 1.0)
    if kind == "state-space":
        np.testing.assert_array_equal(out, free)
    np.testing.assert_allclose(out, free, rtol=0, atol=1e-15)
    # OSQP's answer to the same QP (free_first off) agrees to its tolerances (no bound active:
    # nothing to polish, ADMM's 1e-6)
    forced = v.ConstrainedQP(_both(kind), 2, 1.0, 1.0, 1.0, u_min=-2.0, u_max=2.0, rate=1.0, free_first=False)
    np.testing.assert_allclose(forced.solve(col(1, 0), col(1, 1), 1), out, rtol=0, atol=1e-6)
    assert forced.info.status == "solved" and forced.info.iter > 0
    # a bound crossed at the next solve: OSQP set up then, and its answer is the active one
    qp.u_max = np.broadcast_to(col(1.0, np.inf), (2, 1))
    np.testing.assert_allclose(qp.solve(col(1, 0), col(1, 1), 2), col(1.0, 1 / 3), atol=1e-9)
    assert qp._solver is not None and qp.info.status == "solved"


@pytest.mark.parametrize("kind", ["dense", "state-space"])
def test_constrained_free_optimum_on_a_bound_is_feasible_and_past_it_is_not(kind):
    # the free optimum [0.6, 0.2] (G2, Q = R = 1, u = 0, e = [1, 1]) exactly on u_max, u_min and
    # rate = 0.4 holds; one ulp inside any of them sends the QP to OSQP
    free = v.norm_optimal_update(col(0, 0), col(1, 1), _both(kind), 1.0, 1.0)
    step = np.diff(free, axis=0)[0, 0]  # −0.4 (the exact free change, to round-off)
    for bounds, feasible in (
        ({"u_max": free}, True),
        ({"u_min": free}, True),
        ({"rate": abs(step)}, True),
        ({"u_max": col(np.nextafter(free[0, 0], 0.0), np.inf)}, False),
        ({"u_min": col(-np.inf, np.nextafter(free[1, 0], 1.0))}, False),
        ({"rate": np.nextafter(abs(step), 0.0)}, False),
    ):
        qp = v.ConstrainedQP(_both(kind), 2, 1.0, 1.0, **bounds)
        assert qp.feasible(free) is feasible, bounds
        qp.solve(col(0, 0), col(1, 1), 1)
        assert (qp.info.status == "free optimum feasible") is feasible, bounds


def test_constrained_feasible_refuses_nan_and_checks_every_sample_and_channel():
    qp = v.ConstrainedQP(G2_TWIN, 2, 1.0, 1.0, u_min=-1.0, u_max=1.0, rate=[0.5, 2.0])
    assert qp.feasible(np.array([[1.0, -1.0], [0.5, 1.0]]))  # channel 1 changes by 2 = its rate
    assert not qp.feasible(np.array([[1.0, -1.0], [0.4, 1.0]]))  # channel 0 by 0.6 > 0.5
    assert not qp.feasible(np.array([[0.0, 0.0], [0.0, 1.5]]))  # above u_max at the last sample
    assert not qp.feasible(np.array([[0.0, -1.5], [0.0, 0.0]]))  # below u_min at the first
    assert not qp.feasible(np.array([[0.0, np.nan], [0.0, 0.0]]))
    no_rate = v.ConstrainedQP(G2_TWIN, 2, 1.0, 1.0, u_min=-1.0, u_max=1.0)
    assert no_rate.feasible(np.array([[-1.0, 1.0], [1.0, -1.0]]))  # changes of 2: no rate bound


def test_constrained_qp_takes_given_riccati_gains_for_its_free_step(monkeypatch):
    # gains of S = 1 handed to a QP of S = 0: the free step is theirs (the caller's promise),
    # and none are computed
    gains = v.riccati_gains(FIRST_ORDER, 2, 1.0, 1.0, 1.0)
    monkeypatch.setattr(v, "riccati_gains", lambda *a, **k: pytest.fail("gains recomputed"))
    qp = v.ConstrainedQP(FIRST_ORDER, 2, 1.0, 1.0, 0.0, gains=gains)
    out = qp.solve(col(1, 0), col(1, 1), 1)
    np.testing.assert_array_equal(out, col(1, 0) + v.riccati_step(gains, col(1, 0), col(1, 1)))
    np.testing.assert_allclose(out, col(13 / 11, 3 / 11), atol=1e-14)
    message = "ConstrainedQP: gains are for a LinearSystem over the QP's 3 samples"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        v.ConstrainedQP(FIRST_ORDER, 3, gains=gains)  # gains over 2 samples
    with pytest.raises(ValueError, match="gains are for a LinearSystem over the QP's 2 samples"):
        v.ConstrainedQP(G2, 2, gains=gains)  # a dense G has no Riccati gains


def test_constrained_update_passes_free_first_on():
    # e = [1, 1] on G2, Q = R = 1, no bounds: with free_first the Cholesky step, exact to
    # round-off (OSQP's ADMM to 1e-6 is what free_first=False gives without polishing)
    exact = col(0.6, 0.2)
    out = v.constrained_update(col(0, 0), col(1, 1), G2, 1, 1.0, 1.0, settings={"polishing": False})
    np.testing.assert_allclose(out, exact, rtol=0, atol=1e-15)
    osqp = v.constrained_update(
        col(0, 0),
        col(1, 1),
        G2,
        1,
        1.0,
        1.0,
        settings={"polishing": False, "eps_abs": 1e-3, "eps_rel": 1e-3},
        free_first=False,
    )
    assert 1e-9 < np.max(np.abs(osqp - exact)) < 1e-2


def test_constrained_qp_records_the_solver_and_polishes_silently(capfd):
    qp = v.ConstrainedQP(G2, 2, 1.0, 1.0, u_max=col(0.3, np.inf))
    assert qp.info is None
    capfd.readouterr()
    out = qp.solve(col(0, 0), col(1, 1), iteration=1)
    assert capfd.readouterr().out == ""  # OSQP is quiet (verbose off)
    assert qp.info.status == "solved"
    assert qp.info.status_polish == 1  # polished: the active set's exact solution
    np.testing.assert_allclose(out, col(0.3, 0.35), rtol=0, atol=1e-12)
    # reused (only the linear term and the bounds change): e = [2, 2], Δ0 = 0.3 held,
    # ∂J/∂Δ1 = −2(1.7 − Δ1) + 2Δ1 = 0 → Δ1 = 0.85
    np.testing.assert_allclose(qp.solve(col(0, 0), col(2, 2), iteration=2), col(0.3, 0.85), atol=1e-12)


def test_constrained_qp_is_accurate_without_polishing():
    # ADMM alone stops at its tolerances (1e-6 absolute and relative): the answer is within
    # them of the optimum [0.3, 0.35] (OSQP's own 1e-3 is 2e-5 off on the dense QP).
    out = v.constrained_update(
        col(0, 0), col(1, 1), G2, 1, 1.0, 1.0, u_max=col(0.3, np.inf), settings={"polishing": False}
    )
    np.testing.assert_allclose(out, col(0.3, 0.35), rtol=0, atol=1e-6)
    ss = v.constrained_update(
        col(0, 0), col(1, 1), FIRST_ORDER, 1, 1.0, 1.0, u_max=col(0.3, np.inf), settings={"polishing": False}
    )
    np.testing.assert_allclose(ss, col(0.3, 0.35), rtol=0, atol=1e-6)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"u_min": 1.0, "u_max": col(2.0, 0.5)}, "ConstrainedQP: u_min exceeds u_max"),
        ({"rate": -0.1}, "ConstrainedQP: rate -0.1 must be >= 0"),
        ({"rate": [0.1, -1.0]}, "ConstrainedQP: rate [0.1, -1.0] must be >= 0"),
        ({"r": 0.0}, "r + s: must be positive definite (r > 0 for the norm-optimal update)"),
    ],
)
def test_constrained_qp_argument_errors(kwargs, message):
    model = G2_TWIN if isinstance(kwargs.get("rate"), list) else G2
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        v.ConstrainedQP(model, 2, **kwargs)


def test_constrained_qp_unsolved_message():
    with pytest.raises(IlcError) as info:
        v.constrained_update(
            col(0, 0), col(1, 1), G2, 7, 1.0, 1.0, u_min=col(5, -5), u_max=col(5, -5), rate=1.0
        )
    assert re.fullmatch(
        r"constrained ILC, iteration 7: OSQP did not solve the QP "
        r"\(status 'primal infeasible' after \d+ ADMM iterations\)",
        str(info.value),
    ), str(info.value)


def test_constrained_qp_state_space_matches_dense_on_a_time_varying_system():
    n = 4
    ltv = _random_ltv(n, seed=8)
    rng = np.random.default_rng(9)
    u, e = rng.standard_normal((n, 2)), rng.standard_normal((n, 2))
    args = dict(q=np.array([[2.0, 0.5], [0.5, 1.0]]), r=0.2, s=0.1, u_min=-0.4, u_max=0.4, rate=0.3)
    dense = v.constrained_update(u, e, lifted.lifted(ltv, n), 1, **args)
    ss = v.constrained_update(u, e, ltv, 1, **args)
    np.testing.assert_allclose(ss, dense, rtol=0, atol=1e-8)
    assert np.max(np.abs(dense)) <= 0.4 + 1e-9
    assert np.max(np.abs(np.diff(dense, axis=0))) <= 0.3 + 1e-9
    free = v.constrained_update(u, e, ltv, 1, q=args["q"], r=0.2, s=0.1)
    np.testing.assert_allclose(free, v.norm_optimal_update(u, e, ltv, args["q"], 0.2, 0.1), atol=1e-8)


# --- model-free --------------------------------------------------------------------------------------


def test_time_reverse_reverses_time_only():
    x = np.array([[1, 2], [3, 4], [5, 6]])
    out = v.time_reverse(x)
    np.testing.assert_array_equal(out, [[5, 6], [3, 4], [1, 2]])
    assert out.flags.c_contiguous


def test_probe_input_default_scale_and_its_shape_check():
    np.testing.assert_array_equal(v.probe_input(col(1, 1, 1), col(0, 0, 2)), col(3, 1, 1))  # γ = 1
    message = "probe_input: u (3, 1) and e (3, 2) must match (one input per output)"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        v.probe_input(np.zeros((3, 1)), np.zeros((3, 2)))


def test_adjoint_estimate_default_scale():
    # γ = 1: T(y_probe − y_base)
    np.testing.assert_array_equal(v.adjoint_estimate(col(1, 2, 4), col(0, 1, 1)), col(3, 1, 1))
