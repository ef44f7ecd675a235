"""Invariants of every task's environment (dm_control suite_test style)."""

import mujoco
import numpy as np
import pytest
from dm_control.rl import control

import ilc_mj
from ilc_mj.config import load_task, task_names

TASKS = task_names()
STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS | mujoco.mjtState.mjSTATE_WARMSTART
SHORT = 60  # control steps: enough to move every plant, quick


def full_state(env) -> np.ndarray:
    m, d = env.physics.model.ptr, env.physics.data.ptr
    out = np.empty(mujoco.mj_stateSize(m, STATE))
    mujoco.mj_getState(m, d, out, STATE)
    return out


def actions(env, n, seed=0):
    spec = env.action_spec()
    rng = np.random.default_rng(seed)
    return rng.uniform(spec.minimum, spec.maximum, size=(n, *spec.shape))


def rollout(env, acts):
    ts = env.reset()
    obs = [ts.observation]
    for a in acts:
        ts = env.step(a)
        obs.append(ts.observation)
    return obs


def test_catalogue_is_complete():
    expected = {"srv02_rigid/sine", "srv02_flex/sine", "gimbal/roll", "gimbal/yaw"} | {
        f"qdrone/{c}" for c in ("sim_z", "sim_x", "sim_y", "sim_yaw", "x", "y", "z1", "z2", "z3", "xy", "xyz")
    }
    assert expected <= set(TASKS)


@pytest.mark.parametrize("task", TASKS)
def test_load_returns_a_dm_control_environment(task):
    env = ilc_mj.load(task)
    base = getattr(env, "_env", env)
    assert isinstance(base, control.Environment), task
    spec = load_task(task)
    obs = env.reset().observation
    for key in ("time", "reference", "output", "error"):
        assert key in obs, f"{task}: observation lacks {key}"
    assert obs["reference"].shape == (len(spec.outputs),)


@pytest.mark.parametrize("task", TASKS)
def test_episode_is_exactly_horizon_steps(task):
    env = ilc_mj.load(task, horizon_steps=SHORT)
    ts, n = env.reset(), 0
    zero = np.zeros(env.action_spec().shape)
    while not ts.last():
        ts = env.step(zero)
        n += 1
    assert n == SHORT, f"{task}: {n} steps"
    assert ts.observation["time"][0] == pytest.approx(SHORT * load_task(task).control_timestep)


@pytest.mark.parametrize("task", TASKS)
def test_three_resets_give_bitwise_identical_full_state(task):
    env = ilc_mj.load(task, horizon_steps=SHORT)
    states = []
    for seed in range(3):
        rollout(env, actions(env, SHORT // 2, seed))  # disturb the state, then reset
        env.reset()
        states.append(full_state(env))
    assert np.array_equal(states[0], states[1]) and np.array_equal(states[0], states[2]), task


@pytest.mark.parametrize("task", TASKS)
def test_same_actions_give_bitwise_identical_observations(task):
    env = ilc_mj.load(task, horizon_steps=SHORT)
    acts = actions(env, SHORT - 1, seed=7)
    first, second = rollout(env, acts), rollout(env, acts)
    for k, (a, b) in enumerate(zip(first, second, strict=True)):
        for key in a:
            assert np.array_equal(a[key], b[key]), f"{task}: {key} differs at step {k}"


@pytest.mark.parametrize("task", TASKS)
def test_observations_finite_and_reward_in_unit_interval(task):
    env = ilc_mj.load(task, horizon_steps=SHORT)
    ts = env.reset()
    for a in actions(env, SHORT - 1, seed=3):
        ts = env.step(a)
        assert 0.0 <= ts.reward <= 1.0, f"{task}: reward {ts.reward}"
        for key, value in ts.observation.items():
            assert np.all(np.isfinite(value)), f"{task}: {key} not finite"


@pytest.mark.parametrize("task", TASKS)
def test_error_is_reference_minus_output(task):
    env = ilc_mj.load(task, horizon_steps=SHORT)
    ts = env.reset()
    for a in actions(env, 10, seed=1):
        ts = env.step(a)
    obs = ts.observation
    np.testing.assert_array_equal(obs["error"], obs["reference"] - obs["output"])
    np.testing.assert_array_equal(obs["error_rate"], obs["reference_rate"] - obs["output_rate"])


def test_two_environments_share_no_state():
    a, b = ilc_mj.load("srv02_rigid/sine"), ilc_mj.load("srv02_rigid/sine")
    a.reset()
    b.reset()
    a.step(np.array([5.0]))
    assert b.physics.data.qvel[0] == 0.0
    assert a.physics.data.ptr is not b.physics.data.ptr


def test_initial_state_is_the_reference_start():
    env = ilc_mj.load("qdrone/sim_yaw")
    obs = env.reset().observation
    np.testing.assert_allclose(obs["output"], [0.0, 0.0, 1.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(obs["rotor_thrusts"], 1.121 * 9.81 / 4)


def test_input_disturbance_adds_to_the_actuated_channel():
    spec = load_task("srv02_rigid/sine_realistic")
    env = ilc_mj.make(spec)
    env.reset()
    for _ in range(100):
        env.step(np.array([0.0]))
    t = env.physics.data.time - spec.control_timestep  # ctrl was set at the last step's start
    assert env.physics.data.ctrl[0] == pytest.approx(0.1 * np.sin(1.5 * t))
    off = ilc_mj.load("srv02_rigid/sine_realistic", disturbances=False)
    off.reset()
    off.step(np.array([0.0]))
    assert off.physics.data.ctrl[0] == 0.0


def test_force_and_payload_disturbances():
    spec = load_task("qdrone/x")
    force = next(d for d in spec.disturbances if d.type == "force")
    payload = next(d for d in spec.disturbances if d.type == "payload")
    env = ilc_mj.make(spec)
    env.reset()
    for _ in range(50):
        env.step(np.full(4, 2.0))
    t = env.physics.data.time - spec.control_timestep  # set at the last step's start
    applied = env.physics.named.data.xfrc_applied["qdrone"][:3]
    for k, axis in enumerate("xyz"):
        if axis in force.signals:
            assert applied[k] == pytest.approx(float(force.signals[axis].evaluate(t)))
    assert np.any(applied != 0)
    assert env.physics.model.body_mass.sum() == pytest.approx(1.121 + payload.value)
    off = ilc_mj.load("qdrone/x", disturbances=False)
    assert off.physics.model.body_mass.sum() == pytest.approx(1.121)


def test_encoder_quantises_the_measured_angle():
    env = ilc_mj.load("srv02_rigid/sine_realistic")
    env.reset()
    for _ in range(50):
        ts = env.step(np.array([2.0]))
    q = 2 * np.pi / 4096
    y = ts.observation["output"][0]
    assert y == pytest.approx(round(y / q) * q, abs=1e-12)
    assert abs(y - env.physics.data.qpos[0]) <= q / 2 + 1e-12


def test_control_timestep_must_be_a_multiple_of_the_model_timestep():
    with pytest.raises(ilc_mj.ConfigError, match="not a multiple"):
        ilc_mj.load("srv02_rigid/sine", control_timestep=0.0015)


def test_euler_angles_match_scipy_zyx():
    from scipy.spatial.transform import Rotation

    from ilc_mj.plants.qdrone import euler_zyx

    rng = np.random.default_rng(0)
    for _ in range(20):
        roll, pitch, yaw = rng.uniform([-1.5, -1.4, -3.1], [1.5, 1.4, 3.1])
        x, y, z, w = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()
        np.testing.assert_allclose(euler_zyx([w, x, y, z]), [roll, pitch, yaw], atol=1e-12)
