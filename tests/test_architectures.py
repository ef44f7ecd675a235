"""The serial and parallel ILC architectures on the rotorcraft's stabilising feedback
(ilc_mj.control.closed_loop, ilc_mj.control.policies.architectures), on short horizons.

The closed-loop model is checked against the simulated closed loop itself: with the plant's
own model (no disturbances) it replays the plant's trial bitwise, and its linearisation
predicts what a small ILC input does, with an error that is second order in the input
(halving v quarters it). Convergence on the full tasks is pinned by their ``[expect]``
tables (tests/test_convergence.py).
"""

from __future__ import annotations

import copy
import dataclasses

import mujoco
import numpy as np
import pytest
from dm_control.mujoco import wrapper

import ilc_mj
from ilc_mj.config import load_task
from ilc_mj.control import lifted
from ilc_mj.control.closed_loop import PARALLEL, SERIAL, ClosedLoop
from ilc_mj.control.laws.classic import zero_phase_lowpass
from ilc_mj.control.policies import architectures as arch
from ilc_mj.control.policies.quadrotor import DroneILCGains, GimbalILCGains, nominal_airframe
from ilc_mj.control.registry import LAWS, make_policy
from ilc_mj.errors import ConfigError
from ilc_mj.plants import plant_module
from ilc_mj.run.runner import run_controller, run_trials

N = 120  # samples (1.2 s): enough for the feedback to move, short enough to be fast
TASKS = ("qdrone/x", "gimbal/roll")


def _state(env) -> np.ndarray:
    m, d = env.physics.model.ptr, env.physics.data.ptr
    out = np.empty(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(m, d, out, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    return out


def _loop_on_a_copy(task: str, architecture: str, frictionless: bool = False) -> tuple[ClosedLoop, object]:
    """Returns (the closed loop on a copy of the task's model, the task's spec), the task
    without disturbances, from its initial state, feedback = its ``feedback`` controller."""
    spec = load_task(task, horizon_steps=N, disturbances=False)
    env = ilc_mj.make(spec)
    env.reset()
    model = copy.copy(env.physics.model.ptr)
    if frictionless:
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
    physics = plant_module(spec.plant).Physics.from_model(wrapper.MjModel(model))
    feedback = make_policy(spec.controllers["feedback"], env)
    dt = env.control_timestep()
    data = env.physics.data
    initial = (data.qpos.copy(), data.qvel.copy(), data.act.copy())
    reference = env.task.sample_grid(env.physics).reference[:N]
    substeps = round(dt / model.opt.timestep)
    return ClosedLoop(physics, feedback, architecture, substeps, dt, reference, initial), spec


@pytest.mark.parametrize("architecture", [SERIAL, PARALLEL])
@pytest.mark.parametrize("task", TASKS)
def test_the_closed_loop_replays_the_plants_feedback_trial_bitwise(task, architecture):
    loop, spec = _loop_on_a_copy(task, architecture)
    run = loop.simulate()  # v = 0
    plant = run_controller(spec, "feedback", 1)
    assert np.array_equal(run.y, plant.y[0]), f"{task} {architecture}: outputs differ"
    assert np.array_equal(run.u, plant.u[0]), f"{task} {architecture}: inputs differ"


@pytest.mark.parametrize("architecture", [SERIAL, PARALLEL])
@pytest.mark.parametrize("task", TASKS)
def test_the_linearisation_predicts_a_small_ilc_input_to_second_order(task, architecture):
    # A smooth v (2 Hz, peak 1e-2 m, rad or N) and its halves: the model's G v must match the
    # simulated change of y up to the nonlinear remainder, O(|v|²) — measured 1e-3 relative
    # at the full size and 4.00× smaller at each halving (0.25 % from 4 on every case here;
    # the finite differences' own error, ~eps², is far below).
    loop, _ = _loop_on_a_copy(task, architecture, frictionless=True)
    nominal = loop.simulate()
    model = loop.linearize(nominal)
    v = zero_phase_lowpass(np.random.default_rng(1).standard_normal((N, loop.n_inputs)), 2.0, 0.01)
    v *= 1e-2 / np.max(np.abs(v))
    errors, sizes = [], []
    for scale in (1.0, 0.5, 0.25):
        dy = loop.simulate(scale * v).y - nominal.y
        errors.append(np.max(np.abs(dy - lifted.forward(model, scale * v))))
        sizes.append(np.max(np.abs(dy)))
    label = f"{task} {architecture}: errors {errors}, |Δy| {sizes}"
    assert sizes[0] > 1e-4, f"{label}: v hardly moves the outputs"
    assert errors[0] < 2e-3 * sizes[0], label
    for big, small in zip(errors, errors[1:], strict=False):
        assert 3.5 < big / small < 4.5, f"{label}: not second order"


def test_the_rest_model_is_the_trajectory_model_at_hover():
    # a held reference from hover: the LTV model is the same at every sample, the LTI one
    loop, _ = _loop_on_a_copy("qdrone/x", SERIAL)
    held = np.zeros_like(loop.reference[:20])
    held[:, 0] = loop.reference[0, 0]
    hover = ClosedLoop(loop.physics, loop.feedback, SERIAL, loop.substeps, loop.dt, held, loop.initial)
    ltv, lti = hover.linearize(hover.simulate()), hover.linearize_rest()
    for name in "abcd":
        every, once = getattr(ltv, name), getattr(lti, name)
        np.testing.assert_allclose(every, np.broadcast_to(once, every.shape), rtol=0, atol=1e-8, err_msg=name)


@pytest.mark.parametrize(
    "task, controller", [(t, c) for t in TASKS for c in ("norm_optimal", "qpd", "norm_optimal_parallel")]
)
def test_trial_1_of_a_variant_is_the_feedback_baseline_bitwise(task, controller):
    # v = 0 in trial 1: the serial e + 0 and the parallel u + 0 leave the feedback as it is
    spec = load_task(task, horizon_steps=N)
    variant = run_controller(spec, controller, 1)
    baseline = run_controller(spec, "feedback", 1)
    assert np.array_equal(variant.y, baseline.y), f"{task} · {controller}"
    assert np.array_equal(variant.u, baseline.u), f"{task} · {controller}"


def _policy(task: str, controller: str, **overrides):
    spec = load_task(task, horizon_steps=N, **overrides)
    env = ilc_mj.make(spec)
    return spec, env, make_policy(spec.controllers[controller], env)


def _arguments(plant: str):
    """Returns act_arrays arguments of one sample away from equilibrium (e, ė, ẏ_d, ÿ_d,
    the plant entries): the drone's with euler, euler_rates and position, the gimbal's
    with its angles."""
    if plant == "qdrone":
        extra = ((0.01, -0.02, 0.003), (0.1, 0.05, 0.0), (0.2, -0.1, 1.1))
        return (
            [0.05, -0.03, 0.02, 0.004],
            [0.01, 0.0, -0.02, 0.0],
            [0.1, 0.0, 0.0, 0.0],
            [0.0, 0.02, 0.0, 0.0],
            extra,
        )
    return [0.02, -0.01], [0.05, 0.0], [0.03, 0.0], [0.0, 0.0], ((0.1, 0.05),)  # fmt: skip


@pytest.mark.parametrize("task", TASKS)
def test_serial_adds_v_to_the_error_and_parallel_to_the_input(task):
    _, _, serial = _policy(task, "norm_optimal")
    _, _, parallel = _policy(task, "norm_optimal_parallel")
    e, e_dot, rate, accel, extra = _arguments(serial.plant_loop.plant)
    n_fb = len(serial.feedback.observes)
    rng = np.random.default_rng(0)
    serial.v = rng.uniform(-0.05, 0.05, serial.v.shape)
    parallel.v = rng.uniform(-0.3, 0.3, parallel.v.shape)
    for k in (0, 7):  # a trial reads v at its first sample
        u_serial, (v_serial,) = serial.act_arrays(k, k * 0.01, e, e_dot, rate, accel, extra)
        u_parallel, (v_parallel,) = parallel.act_arrays(k, k * 0.01, e, e_dot, rate, accel, extra)
    shifted = [a + b for a, b in zip(e, serial.v[k], strict=True)]
    expected, _ = serial.feedback.act_arrays(k, k * 0.01, shifted, e_dot, rate, accel, extra[:n_fb])
    assert list(u_serial) == list(expected), task
    u_fb, _ = parallel.feedback.act_arrays(k, k * 0.01, e, e_dot, rate, accel, extra[:n_fb])
    assert list(u_parallel) == [a + b for a, b in zip(u_fb, parallel.v[k], strict=True)], task
    assert list(v_serial) == serial.v[k].tolist() and list(v_parallel) == parallel.v[k].tolist()
    assert serial.v.shape == (N, len(e)) and parallel.v.shape == (N, serial.n_actions)


@pytest.mark.parametrize("task", TASKS)
def test_the_feedback_with_learning_off_is_static(task):
    # the closed loop is x_{k+1} = f(x_k, v_k) only if the feedback has no memory: the same
    # arguments give the same input at any sample, any number of times
    _, _, policy = _policy(task, "norm_optimal")
    e, e_dot, rate, accel, extra = _arguments(policy.plant_loop.plant)
    extra = extra[: len(policy.feedback.observes)]
    first, _ = policy.feedback.act_arrays(3, 0.03, e, e_dot, rate, accel, extra)
    for k in (3, 50, N - 1, 3):
        again, _ = policy.feedback.act_arrays(k, k * 0.01, e, e_dot, rate, accel, extra)
        assert list(again) == list(first), f"{task}: sample {k}"


@pytest.mark.parametrize("task", TASKS)
def test_the_controllers_model_is_its_own_copy_of_the_nominal_model(task):
    spec, env, policy = _policy(task, "norm_optimal", **{"controllers.norm_optimal.model_error_mass": 0.2})
    policy.feedback.dt = env.control_timestep()  # what trial 1 measures
    policy.reference = env.task.sample_grid(env.physics).reference[:N]
    env.reset()
    before = _state(env)
    mass_before = env.physics.model.body_mass.copy()
    loop = policy.closed_loop()
    loop.linearize(loop.simulate())
    assert loop.physics is not env.physics and loop.model is not env.physics.model.ptr
    assert loop.data is not env.physics.data.ptr
    assert np.array_equal(_state(env), before), f"{task}: the plant's state changed"
    assert np.array_equal(env.physics.model.body_mass, mass_before), f"{task}: the plant's model changed"
    body = mujoco.mj_name2id(loop.model, mujoco.mjtObj.mjOBJ_BODY, "qdrone")
    nominal = plant_module(spec.plant).build_model().body_mass[body]
    assert loop.model.body_mass[body] == pytest.approx(1.2 * nominal, rel=1e-12), "model_error_mass = 0.2"
    payload = sum(d.value for d in spec.disturbances if d.type == "payload")
    assert env.physics.model.body_mass[body] == pytest.approx(nominal + payload, rel=1e-12)
    assert loop.model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS


def test_a_model_based_variant_builds_its_model_once_after_trial_1():
    spec, env, policy = _policy("gimbal/roll", "norm_optimal")
    run_trials(env, policy, 3, horizon=N)  # it learns after trials 1 and 2
    y_d = env.task.sample_grid(env.physics).reference[:N]
    np.testing.assert_allclose(policy.reference, y_d, rtol=0, atol=1e-15)  # r = e + y of trial 1
    theory = policy.theory()
    assert len(theory["setup_s"]) == 2, theory  # one linearisation, one set of Riccati gains
    assert len(theory["update_s"]) == 2 and theory["predicted_error"].shape == (N, 2)
    assert not policy.system.time_varying  # model = "lti"


@pytest.mark.parametrize(
    "name, value, message",
    [
        ("architecture", "cascade", "architecture must be one of serial, parallel, got 'cascade'"),
        ("model", "nonlinear", "model must be one of lti, ltv, got 'nonlinear'"),
    ],
)
def test_a_bad_architecture_or_model_is_a_one_line_error(name, value, message):
    with pytest.raises(ConfigError) as err:
        load_task("qdrone/x", **{f"controllers.norm_optimal.{name}": value})
    text = str(err.value)
    assert "\n" not in text and "controllers.norm_optimal" in text and message in text, text


def test_qpd_is_serial_only():
    with pytest.raises(ConfigError, match="qpd learns channel by channel"):
        load_task("gimbal/roll", **{"controllers.qpd.architecture": "parallel"})


@pytest.mark.parametrize("law", [n for n, law in LAWS.items() if issubclass(law.policy, arch.ClosedLoopILC)])
def test_a_variant_takes_the_feedbacks_gains_as_declared_there(law):
    # defaults, bounds and docs live once, in DroneILCGains / GimbalILCGains; no field of the
    # law shadows one of the feedback
    gains = LAWS[law].gains
    loop = gains.loop
    source = {f.name: f for f in dataclasses.fields(loop.feedback_gains)}
    fields = {f.name: f for f in dataclasses.fields(gains)}
    assert len(fields) == len(dataclasses.fields(gains))
    for name in loop.gains_used:
        assert fields[name].default == source[name].default, (law, name)
        assert fields[name].metadata == source[name].metadata, (law, name)
    law_fields = next(c for c in gains.__mro__ if c.__name__.endswith("Fields"))
    assert len(fields) == len(dataclasses.fields(law_fields)) + len(loop.gains_used), (
        f"{law}: a name is shared"
    )
    assert loop.feedback_gains in (DroneILCGains, GimbalILCGains)
    fb = arch.feedback_gains(gains())
    assert fb.learning is False and fb == dataclasses.replace(loop.feedback_gains(), learning=False)


def test_the_feedback_reads_the_nominal_mass_from_the_model():
    spec = load_task("qdrone/x")
    gains = spec.controllers["norm_optimal"].gains
    assert gains.mass == nominal_airframe("qdrone").mass
    assert spec.controllers["norm_optimal"].sources["mass"] == "models/qdrone.xml"


@pytest.mark.parametrize("task, controller", [("qdrone/x", "norm_optimal"), ("gimbal/roll", "qpd")])
def test_a_variant_runs_the_same_on_the_fast_and_the_dm_control_path(task, controller):
    # the entries that measure y (position, angles) reach the policy on both paths alike
    spec = load_task(task, horizon_steps=N)
    fast = run_controller(spec, controller, 3, path="fast")
    reference = run_controller(spec, controller, 3, path="dm_control")
    assert (fast.trial_path, reference.trial_path) == ("fast:lean", "dm_control")
    for name in ("y", "u"):
        assert np.array_equal(getattr(fast, name), getattr(reference, name)), f"{task} · {controller}: {name}"
    assert np.array_equal(fast.signals["v"], reference.signals["v"])
