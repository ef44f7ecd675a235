"""The literature's ILC update laws (ilc_mj.control.laws.variants) against hand-worked examples.

The small systems are written out by hand, and every expected number is derived in the
comments (or from the hand-written G with numpy), never from the implementation. The
bigger checks (monotone gradient ILC, one-step inversion, the QP against clipping, the
measured adjoint) run on the rigid SRV02 arm's own linearisation, N = 300 samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import pytest
from scipy import signal

import ilc_mj
from ilc_mj.control import lifted
from ilc_mj.control.laws import classic
from ilc_mj.control.laws import variants as v
from ilc_mj.control.lifted import LinearSystem
from ilc_mj.errors import IlcError

# x_{k+1} = 0.5 x_k + u_k, y_k = x_k + u_k: Markov parameters D = 1, CB = 1, CAB = 0.5.
FIRST_ORDER = LinearSystem(np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[1.0]]))
G3 = np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.5, 1.0, 1.0]])
G2 = G3[:2, :2]  # [[1, 0], [1, 1]]
N_ARM = 300


def col(*x) -> np.ndarray:
    """Returns a (N, 1) single-channel trial."""
    return np.array(x, dtype=float)[:, None]


@dataclass(frozen=True)
class Arm:
    """The rigid arm: its model, LTI model about rest (output servo_angle), dense G over N_ARM
    samples, reference y_d − y_d(0) (N_ARM, 1), control period Δ (s), physics steps per Δ."""

    model: mujoco.MjModel
    system: LinearSystem
    g: np.ndarray
    ref: np.ndarray
    dt: float
    substeps: int


@pytest.fixture(scope="module")
def arm() -> Arm:
    env = ilc_mj.load("srv02_rigid/sine", horizon_steps=N_ARM)
    env.reset()
    model = env.physics.model.ptr
    dt = env.control_timestep()
    n_sub = round(dt / model.opt.timestep)
    rows = lifted.sensor_rows(model, ["servo_angle"])
    system = lifted.linearize_state(model, n_sub, rows, qpos=env.physics.data.qpos.copy())
    reference = env.task.reference(np.arange(N_ARM) * dt)
    return Arm(model, system, lifted.lifted(system, N_ARM), reference - reference[0], dt, n_sub)


def test_hand_system_lifts_to_the_hand_written_g():
    np.testing.assert_allclose(lifted.lifted(FIRST_ORDER, 3), G3, rtol=0, atol=1e-15)


# --- qpd -------------------------------------------------------------------------------------


def test_qpd_without_q_is_the_shifted_pd_update():
    # e = [1, 2, 4], Δ = 0.5 s. np.gradient: [(2−1)/0.5, (4−1)/1, (4−2)/0.5] = [2, 3, 4].
    # Lead 1 (last sample held): e → [2, 4, 4], ė → [3, 4, 4].
    # kp = 0.5, kd = 0.1: u⁺ = u + [1 + 0.3, 2 + 0.4, 2 + 0.4] with u = [1, 1, 1].
    u, e = col(1, 1, 1), col(1, 2, 4)
    out = v.qpd_update(u, e, kp=0.5, kd=0.1, lead=1, cutoff_hz=0.0, dt=0.5)
    np.testing.assert_allclose(out, col(2.3, 3.4, 3.4), rtol=0, atol=1e-14)
    # a measured ė replaces the finite difference
    out = v.qpd_update(u, e, 0.5, 0.1, 1, 0.0, 0.5, e_dot=col(10, 20, 30))
    np.testing.assert_allclose(out, col(1 + 1 + 2, 1 + 2 + 3, 1 + 2 + 3), rtol=0, atol=1e-14)


@pytest.mark.parametrize("order", [1, 2, 4])
def test_q_filter_passes_a_constant_and_kills_nyquist(order):
    # Butterworth: unit gain at 0 Hz; a zero at Nyquist, so (−1)^k is removed away from the ends
    # (the end transients decay like the slowest pole, 0.969ⁿ for order 1: 1e-7 after 500).
    n = 3000
    const = np.full((n, 1), 3.0)
    np.testing.assert_allclose(classic.zero_phase_lowpass(const, 5.0, 0.002, order), const, atol=1e-9)
    alt = (-1.0) ** np.arange(n)
    out = classic.zero_phase_lowpass(alt, 5.0, 0.002, order)
    assert np.max(np.abs(out[1000:-1000])) < 1e-6, f"order {order}"


def test_q_filter_default_order_keeps_its_former_results():
    # The former implementation, written out: 2nd-order Butterworth, filtfilt, odd padding of 9.
    x = np.cumsum(np.random.default_rng(3).standard_normal((500, 2)), axis=0)
    b, a = signal.butter(2, 1.0 * 2.0 * 0.002)
    former = signal.filtfilt(b, a, x, axis=0, padtype="odd", padlen=9)
    np.testing.assert_array_equal(classic.zero_phase_lowpass(x, 1.0, 0.002), former)


def test_qpd_frequency_factor_of_a_one_sample_delay():
    # y_k = u_{k−1}: G(z) = z⁻¹; L = kp·z (lead 1): 1 − L G = 1 − kp at every frequency.
    # With Q (zero-phase Butterworth, |H|² = 1/2 at the cutoff): 0.5·|1 − kp| there.
    delay = LinearSystem(np.zeros((1, 1)), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1)))
    freqs = np.array([0.5, 3.0, 20.0])
    no_q = v.qpd_frequency_factor(delay, freqs, 0.002, kp=0.7, kd=0.0, lead=1, cutoff_hz=0.0)
    np.testing.assert_allclose(no_q, 0.3, rtol=1e-12)
    with_q = v.qpd_frequency_factor(delay, np.array([3.0]), 0.002, 0.7, 0.0, 1, cutoff_hz=3.0)
    np.testing.assert_allclose(with_q, 0.15, rtol=1e-9)


def test_qpd_iteration_matrix_predicts_the_update(arm):
    # u_{i+1} = Q(u_i + L(e_i)) with e_i = r − G u_i: the change of u between two inputs
    # is M (u_a − u_b), M = Q(I − L G).
    g, ref = arm.g, arm.ref
    args = dict(kp=2.0, kd=0.05, lead=1, cutoff_hz=20.0, dt=arm.dt)
    m = v.qpd_iteration_matrix(g, **args)
    rng = np.random.default_rng(0)
    ua, ub = rng.standard_normal((N_ARM, 1)), rng.standard_normal((N_ARM, 1))
    r = ref[:, 0]
    step = [v.qpd_update(x, (r - g @ x[:, 0])[:, None], **args) for x in (ua, ub)]
    np.testing.assert_allclose(step[0] - step[1], m @ (ua - ub), rtol=0, atol=1e-9)


def test_p_type_iteration_matrix_is_triangular_with_the_hand_eigenvalues(arm):
    # No Q, kd = 0, lead 1: (L G)[k, j] = kp·G[k+1, j] (k < N−1), the last row kp·G[N−1, j]
    # (held). G is strictly lower triangular (D = 0), so I − L G is lower triangular with
    # diagonal 1 − kp·CB (CB = G[1, 0]) except the last entry, 1: u_{N−1} reaches no output.
    g = arm.g
    kp = 2.0
    m = v.qpd_iteration_matrix(g, kp=kp, kd=0.0, lead=1, cutoff_hz=0.0, dt=arm.dt)
    np.testing.assert_allclose(np.triu(m, 1), 0.0, atol=1e-15)
    expected = np.full(N_ARM, 1.0 - kp * g[1, 0])
    expected[-1] = 1.0
    np.testing.assert_allclose(np.diag(m), expected, rtol=1e-12)
    assert lifted.spectral_radius(m) == pytest.approx(1.0, rel=1e-9)


# --- gradient -------------------------------------------------------------------------------


def test_gradient_update_with_the_optimal_step_by_hand():
    # e = [0, 0, 1]: Gᵀe = row 2 of G = [0.5, 1, 1]; G Gᵀe = [0.5, 1.5, 2.25].
    # β* = ‖Gᵀe‖²/‖GGᵀe‖² = 2.25 / (0.25 + 2.25 + 5.0625) = 2.25 / 7.5625.
    e = col(0, 0, 1)
    beta = 2.25 / 7.5625
    for model in (G3, FIRST_ORDER):
        np.testing.assert_allclose(lifted.adjoint(model, e), col(0.5, 1, 1), rtol=0, atol=1e-15)
        assert v.optimal_step(model, col(0.5, 1, 1)) == pytest.approx(beta, rel=1e-14)
        out = v.gradient_update(col(1, 1, 1), e, model)
        np.testing.assert_allclose(out, col(1 + 0.5 * beta, 1 + beta, 1 + beta), rtol=1e-14)
        np.testing.assert_allclose(v.gradient_update(col(0, 0, 0), e, model, 0.1), col(0.05, 0.1, 0.1))


def test_gradient_below_the_step_bound_is_monotone_and_above_it_is_not(arm):
    system, g, ref = arm.system, arm.g, arm.ref
    bound = v.gradient_step_bound(g, N_ARM)
    assert bound == pytest.approx(2.0 / np.linalg.svd(g, compute_uv=False)[0] ** 2, rel=1e-12)
    u, e = np.zeros((N_ARM, 1)), ref.copy()
    norms = [np.linalg.norm(e)]
    for _ in range(8):  # on the exact model: e_{i+1} = e_i − G Δu
        u_next = v.gradient_update(u, e, system, 0.95 * bound)
        e, u = lifted.predicted_error(system, e, u_next - u), u_next
        norms.append(np.linalg.norm(e))
    assert all(b < a for a, b in zip(norms, norms[1:], strict=False)), norms
    # e along the top left-singular vector: e⁺ = (1 − β σ²) e grows once β > 2/σ².
    top = np.linalg.svd(g)[0][:, :1]
    u_next = v.gradient_update(np.zeros((N_ARM, 1)), top, g, 1.1 * bound)
    assert np.linalg.norm(lifted.predicted_error(g, top, u_next)) > 1.05


# --- norm-optimal -------------------------------------------------------------------------------


def test_norm_optimal_by_hand():
    # G = [[1, 0], [1, 1]], Q = 1, R = 1, S = 0, u = 0, e = [1, 1]:
    # GᵀG + I = [[3, 1], [1, 2]], inverse [[2, −1], [−1, 3]]/5; Gᵀe = [2, 1] → Δu = [0.6, 0.2].
    first_two = FIRST_ORDER  # its first two Markov parameters are G2's
    for model in (G2, first_two):
        out = v.norm_optimal_update(col(0, 0), col(1, 1), model, q=1.0, r=1.0)
        np.testing.assert_allclose(out, col(0.6, 0.2), rtol=1e-13)
    # S = 1, u = [1, 0]: H = [[4, 1], [1, 3]], inverse [[3, −1], [−1, 4]]/11;
    # Gᵀe − S u = [1, 1] → Δu = [2, 3]/11, u⁺ = [13, 3]/11.
    for model in (G2, first_two):
        out = v.norm_optimal_update(col(1, 0), col(1, 1), model, q=1.0, r=1.0, s=1.0)
        np.testing.assert_allclose(out, col(13 / 11, 3 / 11), rtol=1e-13)
    assert v.norm_optimal_cost(col(0.6, 0.2), col(0, 0), col(1, 1), G2, 1.0, 1.0) == pytest.approx(
        0.4**2 + 0.2**2 + 0.6**2 + 0.2**2
    )


def test_norm_optimal_rejects_a_singular_weight():
    with pytest.raises(ValueError, match="positive definite"):
        v.norm_optimal_update(col(0, 0), col(1, 1), G2, q=1.0, r=0.0)


# --- inversion --------------------------------------------------------------------------------


def test_inversion_by_hand():
    # G2⁻¹ [1, 1] = [1, 0]: α = 1 gives it, α = 0.5 half of it.
    np.testing.assert_allclose(v.inversion_update(col(0, 0), col(1, 1), G2, 1.0, 0.0), col(1, 0), atol=1e-14)
    np.testing.assert_allclose(
        v.inversion_update(col(2, 2), col(1, 1), G2, 0.5, 0.0), col(2.5, 2), atol=1e-14
    )
    out = v.inversion_update(col(0, 0), col(1, 1), FIRST_ORDER, 1.0, 1e-12)  # Riccati, ε → 0
    np.testing.assert_allclose(out, col(1, 0), atol=1e-10)


def test_inversion_converges_in_one_step_on_the_exact_model(arm):
    # The arm is strictly proper (D = 0: y_0 does not depend on u), so G has rank N − 1 and
    # one step removes every error sample but the first; ref[0] = 0, so that one is 0 too.
    system, g, ref = arm.system, arm.g, arm.ref
    scale = np.max(np.abs(ref))
    for model, eps in ((g, 0.0), (system, 1e-14)):
        u_next = v.inversion_update(np.zeros((N_ARM, 1)), ref, model, 1.0, eps)
        e_next = lifted.predicted_error(g, ref, u_next)
        assert np.max(np.abs(e_next)) < 1e-8 * scale, type(model).__name__


# --- constrained ---------------------------------------------------------------------------------


def test_constrained_by_hand_beats_clipping():
    # G2, Q = R = 1, u = 0, e = [1, 1]: unconstrained Δu = [0.6, 0.2] (above); u⁺(0) ≤ 0.3.
    # With Δ0 = 0.3 active, ∂J/∂Δ1 = −2(1 − 0.3 − Δ1) + 2Δ1 = 0 → Δ1 = 0.35; ∂J/∂Δ0 there
    # = −2(0.7) − 2(0.35) + 2(0.3) = −1.5 < 0 (the bound holds it): u⁺ = [0.3, 0.35],
    # J = 0.7² + 0.35² + 0.3² + 0.35² = 0.825 < J(clipped [0.3, 0.2]) = 0.7² + 0.5² + 0.3² + 0.2² = 0.87.
    u_max = col(0.3, np.inf)
    out = v.constrained_update(col(0, 0), col(1, 1), G2, iteration=1, q=1.0, r=1.0, u_max=u_max)
    np.testing.assert_allclose(out, col(0.3, 0.35), atol=1e-9)
    assert v.norm_optimal_cost(out, col(0, 0), col(1, 1), G2, 1.0, 1.0) == pytest.approx(0.825, abs=1e-9)
    assert v.norm_optimal_cost(col(0.3, 0.2), col(0, 0), col(1, 1), G2, 1.0, 1.0) == pytest.approx(0.87)


def test_constrained_on_the_arm_stays_inside_and_beats_clipping(arm):
    system, g, ref = arm.system, arm.g, arm.ref
    e = 30.0 * ref  # a 3.3 rad error: the unconstrained update asks for about 7 V
    u = np.zeros((N_ARM, 1))
    free = v.norm_optimal_update(u, e, g, q=1.0, r=1e-4)
    u_max, rate = 2.0, 0.2
    assert np.max(np.abs(free)) > 2 * u_max
    clipped = np.clip(free, -u_max, u_max)
    for label, kwargs in (("bounds", {}), ("bounds and rate", {"rate": rate})):
        qp = v.ConstrainedQP(g, N_ARM, 1.0, 1e-4, u_min=-u_max, u_max=u_max, **kwargs)
        dense = qp.solve(u, e, iteration=1)
        sparse = v.constrained_update(u, e, system, 1, 1.0, 1e-4, u_min=-u_max, u_max=u_max, **kwargs)
        np.testing.assert_allclose(sparse, dense, rtol=0, atol=1e-6 * u_max, err_msg=label)
        assert np.max(np.abs(dense)) <= u_max * (1 + 1e-9), label
        if "rate" in kwargs:
            assert np.max(np.abs(np.diff(dense, axis=0))) <= rate * (1 + 1e-9), label
        cost = v.norm_optimal_cost(dense, u, e, g, 1.0, 1e-4)
        assert cost < v.norm_optimal_cost(clipped, u, e, g, 1.0, 1e-4), label
    # without bounds the QP is the norm-optimal update
    unbounded = v.constrained_update(u, e, g, 1, 1.0, 1e-4)
    np.testing.assert_allclose(unbounded, free, rtol=0, atol=1e-7 * np.max(np.abs(free)))


def test_constrained_reports_an_unsolved_qp_with_its_iteration():
    # u(0) = 5 and u(1) = −5 exactly, yet |u(1) − u(0)| ≤ 1: primal infeasible.
    with pytest.raises(IlcError, match=r"iteration 7: .*infeasible"):
        v.constrained_update(
            col(0, 0), col(1, 1), G2, 7, 1.0, 1.0, u_min=col(5, -5), u_max=col(5, -5), rate=1.0
        )
    with pytest.raises(IlcError, match=r"iteration 3: .*maximum iterations"):
        v.constrained_update(
            col(0, 0, 0),
            col(1, 2, 3),
            G3,
            3,
            1.0,
            1e-3,
            u_max=0.5,
            settings={"max_iter": 1, "polishing": False},
        )


# --- model-free -------------------------------------------------------------------------------------


def test_model_free_estimate_by_hand():
    # e = [0, 0, 1]: T e = [1, 0, 0], G T e = [1, 1, 0.5], T(G T e) = [0.5, 1, 1] = Gᵀe.
    e = col(0, 0, 1)
    probe = v.probe_input(np.zeros((3, 1)), e, scale=2.0)
    np.testing.assert_array_equal(probe, col(2, 0, 0))
    y_free = col(0.3, -0.1, 0.2)  # whatever the initial state does
    estimate = v.adjoint_estimate(G3 @ probe + y_free, y_free, scale=2.0)
    np.testing.assert_allclose(estimate, col(0.5, 1, 1), rtol=1e-15)
    np.testing.assert_allclose(v.model_free_update(col(1, 1, 1), estimate, 0.5), col(1.25, 1.5, 1.5))


def test_model_free_estimate_from_the_simulated_arm_equals_the_adjoint(arm):
    # Two MuJoCo runs of the arm (linear in θ, θ̇, V), from a moving initial state so that
    # the free response is not zero: the measured T(y(Te) − y(0)) is Gᵀe of the linearisation.
    model, system, ref = arm.model, arm.system, arm.ref
    rows = lifted.sensor_rows(model, ["servo_angle"])
    start = {"qpos": np.array([0.2]), "qvel": np.array([-1.0])}
    e, scale = ref, 3.0
    y_free = lifted.replay(model, np.zeros((N_ARM, 1)), arm.substeps, **start).sensordata[:, rows]
    probe = v.probe_input(np.zeros((N_ARM, 1)), e, scale)
    assert np.max(np.abs(probe)) < 10.0  # inside ctrlrange: no clamping
    y_probe = lifted.replay(model, probe, arm.substeps, **start).sensordata[:, rows]
    estimate = v.adjoint_estimate(y_probe, y_free, scale)
    exact = lifted.adjoint(system, e)
    np.testing.assert_allclose(estimate, exact, rtol=0, atol=1e-6 * np.max(np.abs(exact)))
