"""The literature's ILC variants as policies (ilc_mj.control.policies.variants) on the servos.

Each policy is run on the real environment with a short horizon (N = 300, 0.6 s) and its
input after one update is checked against the pure law applied to the trial's recorded
error, on a model the test builds itself from the public lifted API (the dense G where
the law has a dense form, so Riccati and QP paths are checked against Cholesky ones).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from ilc_mj.config import load_task
from ilc_mj.control import lifted
from ilc_mj.control.laws import variants as v
from ilc_mj.control.laws.deadzone import smooth_inverse
from ilc_mj.control.policies import variants as pv
from ilc_mj.control.registry import make_policy
from ilc_mj.env import make
from ilc_mj.errors import ConfigError, IlcError
from ilc_mj.run.results import Run
from ilc_mj.run.runner import MAX_PROBES, run_controller, run_trials
from ilc_mj.testing import assert_monotone

N = 300
RIGID, FLEX = "srv02_rigid/sine", "srv02_flex/sine_fast4"
VARIANTS = ("qpd", "gradient", "norm_optimal", "constrained", "inversion", "model_free")


def make_variant(task: str, law: str, n: int = N, sets: dict | None = None, **gains):
    """Returns (spec, env, policy) of controller ``law`` with ``gains`` on ``task``."""
    over = {"horizon_steps": n, "controllers.x.law": law, **(sets or {})}
    over.update({f"controllers.x.{k}": val for k, val in gains.items()})
    spec = load_task(task, **over)
    env = make(spec)
    return spec, env, make_policy(spec.controllers["x"], env)


def first_trial(env, policy) -> dict[str, np.ndarray]:
    """Runs trial 1 (the runner does not end the last trial) and returns its record."""
    run_trials(env, policy, 1)
    return {k: np.array(val) for k, val in policy.trial_record().items()}


def arm_model(env, n: int = N) -> tuple[lifted.LinearSystem, np.ndarray]:
    """Returns the LTI model at the task's initial state and its dense G over n samples."""
    env.reset()
    physics = env.physics
    model = physics.model.ptr
    substeps = round(env.control_timestep() / model.opt.timestep)
    rows = lifted.sensor_rows(model, ["servo_angle"])
    system = lifted.linearize_state(model, substeps, rows, qpos=physics.data.qpos.copy())
    return system, lifted.lifted(system, n)


@pytest.fixture(scope="module")
def rigid_model():
    _, env, _ = make_variant(RIGID, "qpd")
    return arm_model(env)


# --- each policy learns as its law says ---------------------------------------------------


def test_norm_optimal_policy_is_the_lifted_law_on_the_recorded_error(rigid_model):
    system, g = rigid_model
    _, env, policy = make_variant(RIGID, "norm_optimal", r=1e-6)
    record = first_trial(env, policy)
    assert np.all(record["u"] == 0.0)  # u₁ = 0
    policy.end_trial()
    expected = v.norm_optimal_update(np.zeros((N, 1)), record["error"], g, 1.0, 1e-6)  # Cholesky
    scale = np.max(np.abs(expected))
    np.testing.assert_allclose(policy.u_ff, expected, rtol=0, atol=1e-7 * scale)
    np.testing.assert_array_equal(policy.planned_input(), policy.u_ff)  # no dead-zone, in range


def test_gradient_policy_takes_the_steepest_descent_step(rigid_model):
    system, g = rigid_model
    _, env, policy = make_variant(RIGID, "gradient")
    record = first_trial(env, policy)
    policy.end_trial()
    e = record["error"]
    gte = g.T @ e[:, 0]
    beta = gte @ gte / np.sum((g @ gte) ** 2)  # β* written out on the dense G
    np.testing.assert_allclose(policy.u_ff[:, 0], beta * gte, rtol=1e-9, atol=1e-12)
    assert policy.betas == [pytest.approx(beta, rel=1e-9)]


def test_inversion_policy_is_the_regularised_inverse(rigid_model):
    _, g = rigid_model
    _, env, policy = make_variant(RIGID, "inversion", eps=1e-9, alpha=0.5)
    record = first_trial(env, policy)
    policy.end_trial()
    e = record["error"][:, 0]
    du = np.linalg.solve(g.T @ g + 1e-9 * np.eye(N), g.T @ e)  # (GᵀG + εI)⁻¹Gᵀe
    np.testing.assert_allclose(policy.u_ff[:, 0], 0.5 * du, rtol=0, atol=1e-6 * np.max(np.abs(du)))


def test_qpd_policy_is_the_q_filtered_pd_update_with_the_measured_rate():
    spec, env, policy = make_variant(RIGID, "qpd", kp=0.1, kd=0.6, lead=2, cutoff=15.0)
    record = first_trial(env, policy)
    policy.end_trial()
    expected = v.qpd_update(
        np.zeros((N, 1)),
        record["error"],
        0.1,
        0.6,
        2,
        15.0,
        spec.control_timestep,
        2,
        e_dot=record["error_rate"],
    )
    np.testing.assert_array_equal(policy.u_ff, expected)


def test_constrained_policy_keeps_the_range_and_beats_clipping():
    # 2.5 Hz, 20× the thesis' speed: the unconstrained update asks for more than 10 V.
    sets = {"reference.servo_angle.frequency": 2.5}
    _, env, qp_policy = make_variant("srv02_rigid/sine_fast4", "constrained", sets=sets)
    record = first_trial(env, qp_policy)
    qp_policy.end_trial()
    system, g = arm_model(env)
    e, u0 = record["error"], np.zeros((N, 1))
    free = v.norm_optimal_update(u0, e, g, 1.0, 1e-4)
    assert np.max(np.abs(free)) > 10.0
    dense = v.constrained_update(u0, e, g, 1, 1.0, 1e-4, u_min=-10.0, u_max=10.0)
    np.testing.assert_allclose(qp_policy.u_ff, dense, rtol=0, atol=1e-4)
    assert np.max(np.abs(qp_policy.u_ff)) <= 10.0
    clipped = np.clip(free, -10.0, 10.0)
    cost = v.norm_optimal_cost(qp_policy.u_ff, u0, e, g, 1.0, 1e-4)
    assert cost < v.norm_optimal_cost(clipped, u0, e, g, 1.0, 1e-4)
    # norm_optimal sends its update clipped: the same as clipped above
    _, env2, no_policy = make_variant("srv02_rigid/sine_fast4", "norm_optimal", sets=sets)
    first_trial(env2, no_policy)
    no_policy.end_trial()
    np.testing.assert_allclose(no_policy.u_ff, clipped, rtol=0, atol=1e-7 * np.max(np.abs(free)))


def test_constrained_policy_inside_the_range_is_the_norm_optimal_policy():
    # the rigid sine asks for under 1 V: the QP's free optimum is the answer, bitwise the
    # norm-optimal law's, and OSQP is never called
    runs, policies = {}, {}
    for law in ("constrained", "norm_optimal"):
        spec, env, policies[law] = make_variant(RIGID, law)
        runs[law] = run_trials(env, policies[law], 3, horizon=N, outputs=spec.outputs, angular=spec.angular)
    np.testing.assert_array_equal(runs["constrained"].u, runs["norm_optimal"].u)
    info = policies["constrained"].solver_info
    assert [(i["iter"], i["status"]) for i in info] == [(0, "free optimum feasible")] * 2
    assert policies["constrained"]._qp[1]._solver is None


def test_model_free_policy_measures_the_adjoint_and_counts_its_probes(rigid_model):
    system, _ = rigid_model
    spec, env, policy = make_variant(RIGID, "model_free", probe_amplitude=2.0)
    run = run_trials(env, policy, 3, horizon=N, outputs=spec.outputs, angular=spec.angular)
    assert run.trial_kinds == ("learn", "probe", "learn", "probe", "learn")
    assert run.iterations == 3 and run.extra_experiments == 2 and policy.extra_trials == 2
    assert policy.iteration == 3  # learning trials only
    assert run.probes["u"].shape == (2, N, 1)
    # the probe is u₁ + γ T e₁ with u₁ = 0, |γ T e₁| peaking at the amplitude
    e1 = run.e[0]
    np.testing.assert_allclose(run.probes["u"][0], policy.gammas[0] * e1[::-1], rtol=0, atol=1e-15)
    assert np.max(np.abs(run.probes["u"][0])) == pytest.approx(2.0)
    # its measured Gᵀe₁ is the model's, so u₂ = β Gᵀe₁ with the min-error β on it
    exact = lifted.adjoint(system, e1)
    beta = 0.5 * np.sum(e1 * e1) / np.sum(exact * exact)
    np.testing.assert_allclose(run.u[1], beta * exact, rtol=0, atol=1e-6 * np.max(np.abs(beta * exact)))
    assert json.loads(json.dumps(run.summary()))["extra_experiments"] == 2


def test_a_policy_that_only_probes_is_stopped():
    _, env, policy = make_variant(RIGID, "model_free")
    policy.next_trial_kind = lambda: "probe"
    with pytest.raises(IlcError, match=f"more than {MAX_PROBES} probe trials"):
        run_trials(env, policy, 2)


def test_lti_norm_and_riccati_gains_are_kept_per_process_by_contents(rigid_model, monkeypatch):
    system, _ = rigid_model
    lifted.clear_cache()
    calls = {"norm": 0, "riccati": 0}
    norm, gains = lifted.lifted_norm, v.riccati_gains

    def counted(name, f):
        def wrapper(*args, **kwargs):
            calls[name] += 1
            return f(*args, **kwargs)

        return wrapper

    monkeypatch.setattr(lifted, "lifted_norm", counted("norm", norm))
    monkeypatch.setattr(v, "riccati_gains", counted("riccati", gains))
    twin = lifted.LinearSystem(system.a.copy(), system.b.copy(), system.c.copy(), system.d.copy())
    first = pv.power_norm(system, N)
    assert first == norm(system, N, iterations=60, rtol=1e-8, seed=0)  # bitwise
    assert pv.power_norm(twin, N) == first and calls["norm"] == 1  # the same contents: kept
    assert pv.power_norm(system, N - 1) != first and calls["norm"] == 2  # another horizon
    g1 = pv.riccati_gains(system, N, 1.0, 1e-4, 0.0)
    assert pv.riccati_gains(twin, N, 1.0, 1e-4, 0.0) is g1 and calls["riccati"] == 1
    fresh = gains(system, N, 1.0, 1e-4, 0.0)
    for key in ("q", "r", "s", "k", "huu_inv", "acl_t"):
        np.testing.assert_array_equal(getattr(g1, key), getattr(fresh, key))
        assert not getattr(g1, key).flags.writeable, key  # shared: read-only
    pv.riccati_gains(system, N, 1.0, 2e-4, 0.0)  # other weights: computed
    q = np.array([[1.0]])
    pv.riccati_gains(system, N, q, 1e-4, 0.0)
    assert q.flags.writeable and calls["riccati"] == 3  # the caller's weight is not frozen
    # gains over N samples hold 8·N·(m·n + m² + n²) bytes (k, H_uu⁻¹, A_clᵀ): kept within the
    # budget, computed every time above it
    lifted.clear_cache()
    monkeypatch.setattr(lifted, "CACHE_BYTES", 8 * N * (2 + 1 + 4))
    pv.riccati_gains(system, N, 1.0, 1e-4, 0.0), pv.riccati_gains(system, N, 1.0, 1e-4, 0.0)
    assert calls["riccati"] == 4
    monkeypatch.setattr(lifted, "CACHE_BYTES", 8 * N * (2 + 1 + 4) - 1)
    lifted.clear_cache()
    pv.riccati_gains(system, N, 1.0, 1e-4, 0.0), pv.riccati_gains(system, N, 1.0, 1e-4, 0.0)
    assert calls["riccati"] == 6
    # an LTV model changes every update: computed each time, never kept
    ltv = system.over(N)
    pv.power_norm(ltv, N), pv.power_norm(ltv, N)
    pv.riccati_gains(ltv, N, 1.0, 1e-4, 0.0), pv.riccati_gains(ltv, N, 1.0, 1e-4, 0.0)
    assert calls == {"norm": 4, "riccati": 8}
    lifted.clear_cache()


@pytest.mark.parametrize("law", ["gradient", "constrained"])
def test_a_run_with_the_kept_model_work_is_bitwise_a_fresh_one(law):
    # the second run finds ‖G‖ (gradient, step bound) or the Riccati gains (constrained) kept
    runs = []
    lifted.clear_cache()
    for _ in range(2):
        spec, env, policy = make_variant(RIGID, law, **({"step": "bound"} if law == "gradient" else {}))
        runs.append(run_trials(env, policy, 3, horizon=N, outputs=spec.outputs, angular=spec.angular))
    np.testing.assert_array_equal(runs[0].u, runs[1].u)
    assert runs[0].theory["factor"] == runs[1].theory["factor"]
    lifted.clear_cache()


# --- the dead-zone inverse on the flexible arm --------------------------------------------


def test_flexible_arm_variant_learns_on_the_model_behind_the_nominal_inverse():
    spec, env, policy = make_variant(FLEX, "norm_optimal")
    gains = spec.controllers["x"].gains
    assert gains.deadzone_parameters == (0.28, -0.10, 1.0, 0.85)  # nominal, not the task's
    assert "nominal" in spec.controllers["x"].sources["dz_b_r"]
    xi = (1.0, 0.28, 0.85, 0.85 * -0.10)
    record = first_trial(env, policy)
    np.testing.assert_allclose(record["u"], smooth_inverse(np.zeros((N, 1)), xi, gains.eps0))
    policy.end_trial()
    _, g = arm_model(env)
    expected = v.norm_optimal_update(np.zeros((N, 1)), record["error"], g, 1.0, 1e-4)
    np.testing.assert_allclose(policy.u_ff, expected, rtol=0, atol=1e-7 * np.max(np.abs(expected)))
    np.testing.assert_allclose(policy.planned_input(), smooth_inverse(policy.u_ff, xi, gains.eps0))
    # what the actuator delivers through the nominal dead-zone: DZ(±10 V)
    np.testing.assert_allclose(policy.u_upper, [10.0 - 0.28])
    np.testing.assert_allclose(policy.u_lower, [0.85 * (-10.0 + 0.10)])


def test_without_a_deadzone_or_with_inverse_none_the_command_is_u():
    spec, _, _ = make_variant(RIGID, "norm_optimal")
    assert spec.controllers["x"].gains.deadzone_parameters is None
    spec, _, _ = make_variant(FLEX, "norm_optimal", inverse="none")
    assert spec.controllers["x"].gains.deadzone_parameters is None


# --- the model: LTI / LTV, a copy -----------------------------------------------------------


def test_lti_and_ltv_models_are_mujocos_linearisations(rigid_model):
    system, _ = rigid_model
    _, env, lti = make_variant(RIGID, "norm_optimal")
    _, _, ltv = make_variant(RIGID, "norm_optimal", model="ltv")
    u = 0.3 * np.sin(np.linspace(0.0, 6.0, N))[:, None]
    a = lti.linear_model(u)
    assert not a.time_varying
    np.testing.assert_allclose(a.b, system.b, rtol=1e-9)
    np.testing.assert_allclose(a.a, system.a, rtol=1e-9, atol=1e-12)
    b = ltv.linear_model(u)
    p = ltv.plant
    ref = lifted.linearize_along(p.model, u, p.substeps, p.rows, p.qpos, p.qvel, p.act, every_substep=False)
    assert b.time_varying and len(b) == N
    np.testing.assert_array_equal(b.a, ref.a)
    np.testing.assert_array_equal(b.b, ref.b)
    # the rigid arm is linear in its state: about any trajectory the LTV model is the LTI one
    np.testing.assert_allclose(b.b, np.broadcast_to(system.b, b.b.shape), rtol=1e-6)
    # one LTV update, linearised about trial 1 (u = 0), gives the LTI update
    record = first_trial(env, ltv)
    ltv.end_trial()
    expected = v.norm_optimal_update(np.zeros((N, 1)), record["error"], system, 1.0, 1e-4)
    np.testing.assert_allclose(ltv.u_ff, expected, rtol=0, atol=1e-6 * np.max(np.abs(expected)))


def test_the_model_copy_is_not_the_plant():
    spec, env, policy = make_variant(RIGID, "norm_optimal", model_error_mass=0.5, model_error_gain=-0.2)
    plant = env.physics.model.ptr
    mass, gain = plant.body_mass.copy(), plant.actuator_gainprm[:, 0].copy()
    assert policy.plant.model is not plant and policy.model is not plant
    np.testing.assert_allclose(policy.model.body_mass, 1.5 * mass)
    np.testing.assert_allclose(policy.model.actuator_gainprm[:, 0], 0.8 * gain)
    np.testing.assert_array_equal(plant.body_mass, mass)  # the plant is untouched
    np.testing.assert_array_equal(plant.actuator_gainprm[:, 0], gain)
    policy.plant.model.body_mass[:] *= 3.0  # nor does the unperturbed copy reach it
    np.testing.assert_array_equal(plant.body_mass, mass)
    # the run's trial 1 is the plant's own response (u = 0), whatever the model
    first_trial(env, policy)
    assert np.all(policy.trial_record()["u"] == 0.0)


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("model", "exact", "model must be one of lti, ltv"),
        ("model_error_mass", -1.0, "must be > -1"),
        ("inverse", "exact", "inverse must be one of smooth, none"),
        ("dz_b_r", 0.3, "give all four or none"),
        ("step", "newton", "step must be one of"),
    ],
)
def test_bad_gains_are_one_line_errors_naming_the_key(key, value, message):
    law = "gradient" if key == "step" else "norm_optimal"
    with pytest.raises(ConfigError, match=message) as err:
        load_task(RIGID, **{"controllers.x.law": law, f"controllers.x.{key}": value})
    assert "\n" not in str(err.value) and "controllers.x" in str(err.value)


# --- theory beside practice ---------------------------------------------------------------


def test_the_model_predicts_the_first_update_and_its_factor(rigid_model, tmp_path):
    system, g = rigid_model
    spec, env, policy = make_variant(RIGID, "norm_optimal", r=1e-9)
    run = run_trials(env, policy, 2, horizon=N, outputs=spec.outputs, angular=spec.angular)
    first = run.theory_summary()["first_update"]
    assert abs(first["relative_difference"][0]) < 0.01
    # ‖I − G̃L‖₂ on the dense G without its unreachable first row and last column
    gt = g[1:, :-1]
    m = np.eye(N - 1) - gt @ np.linalg.solve(gt.T @ gt + 1e-9 * np.eye(N - 1), gt.T)
    factor = lifted.induced_norm(m)
    assert 0.3 < factor < 0.9  # a factor that says something
    assert run.theory["factor"] == pytest.approx(factor, rel=1e-3)
    # saved and loaded with the run
    back = Run.load(run.save(tmp_path))
    np.testing.assert_array_equal(back.theory["predicted_error"], run.theory["predicted_error"])
    assert back.theory_summary()["first_update"] == first


def test_a_model_error_shows_in_the_plant_factor():
    # gain × 0.45: the model asks for 1/0.45 of the input, e⁺ ≈ (1 − 1/0.45) e: diverges
    _, env, policy = make_variant(RIGID, "norm_optimal", model_error_gain=-0.55)
    first_trial(env, policy)
    policy.end_trial()
    theory = policy.theory()
    assert theory["factor"] < 1.0 < theory["factor_on_plant"]


def test_every_servo_task_runs_the_variants():
    from ilc_mj.config import task_names

    for task in task_names():
        spec = load_task(task)
        if spec.plant not in ("srv02_rigid", "srv02_flex"):
            continue
        wanted = set(VARIANTS) - ({"constrained"} if spec.plant == "srv02_flex" else set())
        variants = {n for n, c in spec.controllers.items() if c.table == "Variants"}
        assert variants == wanted, task
        assert all(6 <= spec.controllers[n].iterations <= 8 for n in variants), task


def test_probe_scale_keeps_the_probe_inside_the_range():
    u = np.array([[9.5], [0.0], [-9.0]])
    e = np.array([[1.0], [0.0], [2.0]])  # T e = [2, 0, 1]
    gamma = pv.probe_scale(u, e, 5.0, -10.0, 10.0)
    probe = u + gamma * e[::-1]
    assert np.all(np.abs(probe) <= 10.0 + 1e-12) and abs(gamma) > 0
    # up: sample 0 can rise 0.5/2, sample 2 by 19/1 → 0.25; down: 19.5/2, 1/1 → 1: down wins
    assert gamma == pytest.approx(-1.0)


# --- the thesis' rigid sine, whole (slow) --------------------------------------------------


@pytest.mark.slow
def test_rigid_sine_gradient_and_norm_optimal_are_monotone_and_predicted():
    spec = load_task(RIGID)
    for name in ("gradient", "norm_optimal", "inversion"):
        run = run_controller(spec, name, 6)
        first = run.theory_summary()["first_update"]
        assert abs(first["relative_difference"][0]) < 0.01, (name, first)
        if name != "inversion":
            assert_monotone(run, 4)  # trials 1–5
        if name != "gradient":
            assert np.degrees(run.max_error[1, 0]) <= 0.6, name
