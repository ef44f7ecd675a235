"""Lifted models (ilc_mj.control.lifted): P-type ILC on the rigid servo against the lifted
linear model (no thesis involved), then G u / Gᵀ e without G, the Riccati norm-optimal update
against the lifted one, the trajectory linearisation, the replay and the model error.

The SRV02 model is linear in (θ, θ̇, V): viscous damping, affine back-EMF and a voltage
gain, no friction (this task) and no contact. MuJoCo's linearisation about rest is then
exact up to finite-difference error, so the error after one P-type update predicted by
the lifted model must match the simulated trial to round-off: centred differences with
ε = 1e-6 are exact for a linear map up to ~1e-10 relative, and float accumulation over
1000 samples adds ~1e-12; we allow 1e-7 of max|e| (and the controls stay well inside
±10 V, so no clamping makes it nonlinear).
"""

from dataclasses import dataclass

import mujoco
import numpy as np
import pytest

import ilc_mj
from ilc_mj.control import lifted as lifted_module
from ilc_mj.control.laws import classic as laws
from ilc_mj.control.laws import variants
from ilc_mj.control.lifted import (
    LinearSystem,
    adjoint,
    forward,
    induced_norm,
    lifted,
    lifted_matrix,
    lifted_norm,
    linearize,
    linearize_along,
    linearize_state,
    linearize_trajectory,
    markov_parameters,
    perturb_model,
    predicted_error,
    replay,
    sensor_rows,
    spectral_radius,
)
from ilc_mj.control.registry import make_policy
from ilc_mj.run.runner import run_trials

N = 1000  # samples: a 2 s trial keeps G small
P_GAIN = 0.5
LEAD = 1


def test_one_p_type_update_matches_the_lifted_model():
    spec = ilc_mj.load_task(
        "srv02_rigid/sine", horizon_steps=N, **{"controllers.p.p": P_GAIN, "controllers.p.lead": LEAD}
    )
    env = ilc_mj.make(spec)
    policy = make_policy(spec.controllers["p"], env)
    run = run_trials(env, policy, 2, outputs=spec.outputs)
    e1, e2 = run.e[0, :, 0], run.e[1, :, 0]

    env.reset()
    physics = env.physics
    model, data = physics.model.ptr, mujoco.MjData(physics.model.ptr)
    mujoco.mj_forward(model, data)  # rest at θ = 0, u = 0
    n_sub = round(spec.control_timestep / model.opt.timestep)
    a, b, c, d = linearize(model, data, n_sub)
    angle_row = model.sensor_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, "servo_angle")]
    g = lifted_matrix(markov_parameters(a, b, c[[angle_row]], d[[angle_row]], N))

    # Trial 1 plays u = 0 from rest, so y_1 = 0 and e_1 = y_d.
    np.testing.assert_array_equal(run.u[0], 0.0)
    u2 = laws.p_type_update(np.zeros((N, 1)), e1[:, None], P_GAIN, LEAD)[:, 0]
    np.testing.assert_allclose(run.u[1, :, 0], u2, rtol=0, atol=1e-15)
    assert np.max(np.abs(u2)) < 10.0
    predicted = e1 - g @ u2
    tol = 1e-7 * np.max(np.abs(e1))
    worst = np.max(np.abs(predicted - e2))
    assert worst <= tol, f"lifted-model prediction off by {worst:.3e} (tolerance {tol:.3e})"
    # and the update did something measurable
    assert np.max(np.abs(e2 - e1)) > 1e3 * tol


def test_first_markov_parameter_is_the_one_step_response():
    env = ilc_mj.load("srv02_rigid/sine")
    env.reset()
    model = env.physics.model.ptr
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    a, b, c, d = linearize(model, data, 2)
    h1 = (c @ b)[0, 0]
    # one 2 ms step of 1 V from rest, simulated
    data.ctrl[:] = 1.0
    mujoco.mj_step(model, data, 2)
    mujoco.mj_forward(model, data)
    assert h1 > 0 and abs(h1 - data.sensordata[0]) < 1e-9 * max(1.0, abs(h1)) + 1e-12


# --- operators, linearisation and the model error (ilc_mj.control.lifted) -------------------

N_SMALL = 300  # samples of the rigid-arm checks below (0.6 s at 2 ms)


def random_ltv(n_samples: int = 30, n: int = 4, m: int = 2, p: int = 2, seed: int = 0) -> LinearSystem:
    """Returns a random MIMO LTV system with a direct feed-through (D ≠ 0)."""
    rng = np.random.default_rng(seed)
    return LinearSystem(
        np.eye(n) + 0.2 * rng.standard_normal((n_samples, n, n)),
        rng.standard_normal((n_samples, n, m)),
        rng.standard_normal((n_samples, p, n)),
        0.3 * rng.standard_normal((n_samples, p, m)),
    )


@dataclass(frozen=True)
class Arm:
    """The rigid arm's model, its output rows, initial qpos, physics steps per control step,
    control period Δ (s) and LTI model about rest."""

    model: mujoco.MjModel
    rows: np.ndarray
    qpos: np.ndarray
    substeps: int
    dt: float
    lti: LinearSystem


@pytest.fixture(scope="module")
def rigid() -> Arm:
    env = ilc_mj.load("srv02_rigid/sine", horizon_steps=N_SMALL)
    env.reset()
    model = env.physics.model.ptr
    rows = sensor_rows(model, ["servo_angle"])
    qpos = env.physics.data.qpos.copy()
    dt = env.control_timestep()
    n_sub = round(dt / model.opt.timestep)
    return Arm(model, rows, qpos, n_sub, dt, linearize_state(model, n_sub, rows, qpos=qpos))


def test_lifted_ltv_g_is_the_hand_composition():
    # G[k, j] = C_k A_{k−1}···A_{j+1} B_j (k > j), D_k (k = j), written out for (k, j) = (3, 0).
    s = random_ltv(5)
    g = lifted(s, 5).reshape(5, 2, 5, 2)
    np.testing.assert_allclose(g[3, :, 0, :], s.c[3] @ s.a[2] @ s.a[1] @ s.b[0], rtol=1e-13)
    np.testing.assert_allclose(g[2, :, 2, :], s.d[2], rtol=0, atol=0)
    np.testing.assert_array_equal(g[1, :, 2, :], 0.0)


def test_forward_and_adjoint_match_the_dense_g_on_a_random_ltv():
    s = random_ltv()
    g = lifted(s, 30)
    rng = np.random.default_rng(1)
    u, e = rng.standard_normal((30, 2)), rng.standard_normal((30, 2))
    scale_y, scale_u = np.max(np.abs(g @ u.ravel())), np.max(np.abs(g.T @ e.ravel()))
    np.testing.assert_allclose(forward(s, u).ravel(), g @ u.ravel(), rtol=0, atol=1e-12 * scale_y)
    np.testing.assert_allclose(adjoint(s, e).ravel(), g.T @ e.ravel(), rtol=0, atol=1e-12 * scale_u)


def test_forward_and_adjoint_match_the_dense_g_on_the_rigid_arm(rigid):
    lti = rigid.lti
    g = lifted(lti, N_SMALL)
    rng = np.random.default_rng(2)
    u, e = rng.standard_normal((N_SMALL, 1)), rng.standard_normal((N_SMALL, 1))
    np.testing.assert_allclose(forward(lti, u)[:, 0], g @ u[:, 0], rtol=0, atol=1e-12 * np.max(np.abs(g @ u)))
    gte = g.T @ e[:, 0]
    np.testing.assert_allclose(adjoint(lti, e)[:, 0], gte, rtol=0, atol=1e-12 * np.max(np.abs(gte)))
    # the duality itself: ⟨G u, e⟩ = ⟨u, Gᵀ e⟩
    assert np.vdot(forward(lti, u), e) == pytest.approx(np.vdot(u, adjoint(lti, e)), rel=1e-12)


def _forward_per_step(s: LinearSystem, u: np.ndarray) -> np.ndarray:
    """G u of an LTI system written one sample at a time (the arithmetic forward keeps)."""
    y, x = np.empty((u.shape[0], s.shape[2])), np.zeros(s.shape[0])
    for k in range(u.shape[0]):
        y[k] = s.c @ x + s.d @ u[k]
        x = s.a @ x + s.b @ u[k]
    return y


def _adjoint_per_step(s: LinearSystem, e: np.ndarray) -> np.ndarray:
    """Gᵀe of an LTI system written one sample at a time (the arithmetic adjoint keeps)."""
    out, lam = np.empty((e.shape[0], s.shape[1])), np.zeros(s.shape[0])
    for k in range(e.shape[0] - 1, -1, -1):
        out[k] = s.d.T @ e[k] + s.b.T @ lam
        lam = s.c.T @ e[k] + s.a.T @ lam
    return out


@pytest.mark.parametrize(
    ("n_x", "m", "p"), [(1, 1, 1), (2, 1, 1), (22, 1, 1), (7, 1, 3), (7, 3, 1), (5, 2, 2)]
)
def test_lti_forward_and_adjoint_are_the_per_step_arithmetic_bitwise(n_x, m, p):
    # one input (or output): B u_k and D u_k (Cᵀe_k, Dᵀe_k) are taken for every sample at once;
    # each is a single product, so the result is the per-step one to the bit, zeros' signs too
    rng = np.random.default_rng(n_x + 10 * m + 100 * p)
    s = LinearSystem(
        rng.standard_normal((n_x, n_x)) / np.sqrt(n_x),
        rng.standard_normal((n_x, m)),
        rng.standard_normal((p, n_x)),
        rng.standard_normal((p, m)),
    )
    u, e = rng.standard_normal((400, m)), rng.standard_normal((400, p))
    u[::7], e[::5] = 0.0, -0.0
    y, gte = forward(s, u), adjoint(s, e)
    assert y.shape == (400, p) and gte.shape == (400, m)
    np.testing.assert_array_equal(y, _forward_per_step(s, u))
    np.testing.assert_array_equal(np.signbit(y), np.signbit(_forward_per_step(s, u)))
    np.testing.assert_array_equal(gte, _adjoint_per_step(s, e))
    np.testing.assert_array_equal(np.signbit(gte), np.signbit(_adjoint_per_step(s, e)))
    # and it is G u, Gᵀe
    g = lifted(s, 400)
    np.testing.assert_allclose(y.ravel(), g @ u.ravel(), rtol=0, atol=1e-12 * np.max(np.abs(y)))
    np.testing.assert_allclose(gte.ravel(), g.T @ e.ravel(), rtol=0, atol=1e-12 * np.max(np.abs(gte)))
    # from a non-zero initial state: the free response added
    x0 = rng.standard_normal(n_x)
    free = forward(s, np.zeros_like(u), x0=x0)
    np.testing.assert_allclose(
        forward(s, u, x0=x0), y + free, rtol=0, atol=1e-12 * np.max(np.abs(y) + np.abs(free))
    )


def test_norm_optimal_riccati_equals_lifted_on_a_random_ltv():
    s = random_ltv()
    rng = np.random.default_rng(3)
    u, e = rng.standard_normal((30, 2)), rng.standard_normal((30, 2))
    q, r, w = np.array([[2.0, 0.3], [0.3, 1.0]]), np.array([[0.1, 0.02], [0.02, 0.2]]), 0.05
    dense = variants.norm_optimal_update(u, e, lifted(s, 30), q, r, w)
    riccati = variants.norm_optimal_update(u, e, s, q, r, w)
    assert np.max(np.abs(riccati - dense)) <= 1e-9 * np.max(np.abs(dense - u))


def test_norm_optimal_riccati_equals_lifted_on_the_rigid_arm(rigid):
    model, rows, qpos = rigid.model, rigid.rows, rigid.qpos
    t = np.arange(N_SMALL) * rigid.dt
    u = (2.0 + 3.0 * np.sin(2 * np.pi * 2 * t))[:, None]
    ltv = linearize_along(model, u, rigid.substeps, rows, qpos=qpos)
    e = np.sin(2 * np.pi * t)[:, None] * 0.1
    u = np.full((N_SMALL, 1), 0.5)
    dense = variants.norm_optimal_update(u, e, lifted(ltv, N_SMALL), 1.0, 1e-4, 1e-5)
    riccati = variants.norm_optimal_update(u, e, ltv, 1.0, 1e-4, 1e-5)
    assert np.max(np.abs(riccati - dense)) <= 1e-9 * np.max(np.abs(dense - u))


def test_ltv_linearisation_of_the_rigid_arm_equals_its_lti(rigid):
    # The arm is linear in (θ, θ̇, V) (viscous damping, affine back-EMF, no friction), so its
    # linearisation about any trajectory is the one about rest, up to the FD round-off
    # (~1e-16·|x|/ε with ε = 1e-6: ~1e-9 relative per matrix, 1e-7 over 300 composed samples).
    model, rows, qpos, lti = rigid.model, rigid.rows, rigid.qpos, rigid.lti
    t = np.arange(N_SMALL) * rigid.dt
    u = (2.0 + 3.0 * np.sin(2 * np.pi * 2 * t))[:, None]  # 5 V peak: inside ±10 V, no clamping
    run = replay(model, u, rigid.substeps, qpos=qpos + 0.3, qvel=np.array([1.5]))
    assert np.ptp(run.sensordata[:, rows[0]]) > 0.5  # it really moved: a non-trivial trajectory
    for every in (True, False):
        ltv = linearize_trajectory(model, run.states, rows, every_substep=every)
        assert ltv.time_varying and len(ltv) == N_SMALL
        for name in "abcd":
            got, want = getattr(ltv, name), getattr(lti, name)
            np.testing.assert_allclose(
                got,
                np.broadcast_to(want, got.shape),
                rtol=0,
                atol=1e-7 * np.max(np.abs(want)) + 1e-12,
                err_msg=f"{name}, every_substep={every}",
            )
        g_ltv, g_lti = lifted(ltv, N_SMALL), lifted(lti, N_SMALL)
        assert np.max(np.abs(g_ltv - g_lti)) <= 1e-6 * np.max(np.abs(g_lti))


def test_replay_outputs_are_the_environments_own(rigid):
    # The timing convention: the environment's observation at t_k is the sensor at x_k.
    model, rows, qpos = rigid.model, rigid.rows, rigid.qpos
    env = ilc_mj.load("srv02_rigid/sine", horizon_steps=N_SMALL)
    u = np.linspace(-2.0, 4.0, 50)[:, None]
    step = env.reset()
    seen = []
    for k in range(50):
        seen.append(step.observation["output"][0])
        step = env.step(u[k])
    run = replay(model, u, rigid.substeps, qpos=qpos)
    np.testing.assert_allclose(run.sensordata[:, rows[0]], seen, rtol=0, atol=1e-12)


def test_lifted_norm_by_power_iteration_matches_the_svd(rigid):
    lti = rigid.lti
    exact = np.linalg.svd(lifted(lti, N_SMALL), compute_uv=False)[0]
    assert lifted_norm(lti, N_SMALL) == pytest.approx(exact, rel=1e-6)


def test_convergence_factors_by_hand():
    # M = [[0.5, 1], [0, 0.5]]: eigenvalues 0.5 (ρ < 1: converges), but MᵀM = [[0.25, 0.5],
    # [0.5, 1.25]] has λ_max = (1.5 + √2)/2, so ‖M‖₂ = (1 + √2)/2 > 1: not monotone.
    m = np.array([[0.5, 1.0], [0.0, 0.5]])
    assert spectral_radius(m) == pytest.approx(0.5)
    assert induced_norm(m) == pytest.approx((1 + np.sqrt(2)) / 2)
    # e⁺ = e − G Δu
    g = np.array([[1.0, 0.0], [1.0, 1.0]])
    np.testing.assert_allclose(
        predicted_error(g, np.array([[1.0], [1.0]]), np.array([[0.5], [0.25]])), [[0.5], [0.25]]
    )


def test_perturb_model_scales_a_copy(rigid):
    model, rows, qpos, lti = rigid.model, rigid.rows, rigid.qpos, rigid.lti
    before = (model.body_mass.copy(), model.dof_armature.copy(), model.actuator_gainprm.copy())
    wrong = perturb_model(model, 0.1, -0.2)
    np.testing.assert_array_equal(model.body_mass, before[0])  # the original is untouched
    np.testing.assert_array_equal(model.actuator_gainprm, before[2])
    np.testing.assert_allclose(wrong.body_mass, 1.1 * before[0])
    np.testing.assert_allclose(wrong.dof_armature, 1.1 * before[1])
    np.testing.assert_allclose(wrong.actuator_gainprm[:, 0], 0.8 * before[2][:, 0])
    np.testing.assert_array_equal(wrong.actuator_biasprm, model.actuator_biasprm)  # back-EMF kept
    # The arm's force is gain·V: a gain error alone scales B, hence G, by exactly (1 + x).
    g = lifted(lti, 50)
    g_gain = lifted(linearize_state(perturb_model(model, 0.0, 0.25), rigid.substeps, rows, qpos=qpos), 50)
    np.testing.assert_allclose(g_gain, 1.25 * g, rtol=0, atol=1e-7 * np.max(np.abs(g)))
    # More inertia: less acceleration per volt, the first Markov parameter drops (≈ 1/1.1).
    g_mass = lifted(linearize_state(perturb_model(model, 0.1, 0.0), rigid.substeps, rows, qpos=qpos), 50)
    assert g_mass[1, 0] == pytest.approx(g[1, 0] / 1.1, rel=0.01)
    with pytest.raises(ValueError, match="inertia_error"):
        perturb_model(model, -1.0)


def test_sensor_rows_pick_named_rows(rigid):
    model = rigid.model
    angle = model.sensor_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, "servo_angle")]
    speed = model.sensor_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, "servo_velocity")]
    np.testing.assert_array_equal(sensor_rows(model, ["servo_velocity", ("servo_angle", 0)]), [speed, angle])
    with pytest.raises(ValueError, match="no sensor 'tip'"):
        sensor_rows(model, ["tip"])
    with pytest.raises(ValueError, match="1 components"):
        sensor_rows(model, [("servo_angle", 1)])


def test_linear_system_is_the_list_of_its_matrices():
    s = random_ltv(3)
    for k, matrices in enumerate(s):
        for got, want in zip(matrices, (s.a[k], s.b[k], s.c[k], s.d[k]), strict=True):
            np.testing.assert_array_equal(got, want)
    assert len(list(s)) == 3
    with pytest.raises(TypeError):
        list(LinearSystem(*s[0]))


def test_linear_system_checks_its_shapes():
    with pytest.raises(ValueError, match="b has shape"):
        LinearSystem(np.eye(2), np.ones((3, 1)), np.ones((1, 2)), np.zeros((1, 1)))
    with pytest.raises(ValueError, match="horizon 30 is shorter"):
        forward(random_ltv(), np.zeros((40, 2)))


# --- the per-process cache -----------------------------------------------------------------


def test_content_key_is_the_contents_not_the_object():
    a = np.arange(6.0).reshape(2, 3)
    key = lifted_module.content_key("x", a, 1e-4, 3)
    assert key == lifted_module.content_key("x", a.copy(), 1e-4, 3)
    assert key == lifted_module.content_key("x", np.asfortranarray(a), 1e-4, 3)  # memory order
    for other in (
        ("y", a, 1e-4, 3),
        ("x", a.reshape(3, 2), 1e-4, 3),  # shape
        ("x", a.astype(np.float32), 1e-4, 3),  # dtype
        ("x", np.where(a == 5.0, np.nextafter(5.0, 6.0), a), 1e-4, 3),  # one value one ulp off
        ("x", a, np.nextafter(1e-4, 1.0), 3),  # a float by its exact repr
        ("x", a, 1e-4, 4),
        ("x", a, 1e-4),  # fewer parts
        ("x", a, (1e-4, 3)),  # grouped differently
    ):
        assert lifted_module.content_key(*other) != key, other
    assert lifted_module.content_key("ab") != lifted_module.content_key("a", "b")  # parts apart
    s1 = LinearSystem(np.eye(2), np.ones((2, 1)), np.ones((1, 2)), np.zeros((1, 1)))
    s2 = LinearSystem(np.eye(2), np.ones((2, 1)), np.ones((1, 2)), np.zeros((1, 1)))
    assert lifted_module.content_key(s1) == lifted_module.content_key(s2)
    s3 = LinearSystem(np.eye(2), np.ones((2, 1)), np.ones((1, 2)), np.full((1, 1), 1e-300))
    assert lifted_module.content_key(s1) != lifted_module.content_key(s3)


def test_per_process_keeps_results_by_contents_within_its_bounds(monkeypatch):
    lifted_module.clear_cache()
    calls = []

    def compute(value):
        calls.append(value)
        return value

    assert lifted_module.per_process("k", (np.ones(3),), lambda: compute(1.0)) == 1.0
    assert lifted_module.per_process("k", (np.ones(3),), lambda: compute(2.0)) == 1.0  # a hit
    assert lifted_module.per_process("j", (np.ones(3),), lambda: compute(3.0)) == 3.0  # another kind
    assert calls == [1.0, 3.0]
    # at most CACHE_ENTRIES results: the least recently used goes first
    monkeypatch.setattr(lifted_module, "CACHE_ENTRIES", 2)
    lifted_module.per_process("k", (np.ones(3),), lambda: compute(9.0))  # "k" used last
    lifted_module.per_process("m", (), lambda: compute(4.0))  # evicts "j"
    assert lifted_module.per_process("k", (np.ones(3),), lambda: compute(9.0)) == 1.0
    assert lifted_module.per_process("j", (np.ones(3),), lambda: compute(5.0)) == 5.0
    assert calls == [1.0, 3.0, 4.0, 5.0]
    # at most CACHE_BYTES together; a result bigger than that is computed and not kept
    lifted_module.clear_cache()
    monkeypatch.setattr(lifted_module, "CACHE_ENTRIES", 16)
    monkeypatch.setattr(lifted_module, "CACHE_BYTES", 100)
    lifted_module.per_process("a", (), lambda: compute("a"), nbytes=60)
    lifted_module.per_process("b", (), lambda: compute("b"), nbytes=40)  # 100: both kept
    assert lifted_module.per_process("a", (), lambda: compute("a2"), nbytes=60) == "a"
    lifted_module.per_process("c", (), lambda: compute("c"), nbytes=1)  # 101: "b" goes
    assert lifted_module.per_process("b", (), lambda: compute("b2"), nbytes=40) == "b2"
    lifted_module.per_process("all", (), lambda: compute("all"), nbytes=100)  # the budget itself
    assert lifted_module.per_process("all", (), lambda: compute("all2"), nbytes=100) == "all"
    assert lifted_module.per_process("big", (), lambda: compute("big"), nbytes=101) == "big"
    assert lifted_module.per_process("big", (), lambda: compute("big2"), nbytes=101) == "big2"
    assert calls[-5:] == ["c", "b2", "all", "big", "big2"]
    lifted_module.clear_cache()
    assert lifted_module.per_process("a", (), lambda: compute("a3")) == "a3"
    lifted_module.clear_cache()
