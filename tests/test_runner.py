import numpy as np
import pytest
from dm_control import suite

import ilc_mj
from ilc_mj.control.registry import make_policy
from ilc_mj.run.results import Run
from ilc_mj.run.runner import run_controller, run_trials


def test_runner_works_with_any_dm_control_environment_and_policy():
    env = suite.load("cartpole", "balance", task_kwargs={"random": 0})
    run = run_trials(env, lambda ts: np.zeros(1), 2, horizon=50)
    assert run.u.shape == (2, 50, 1) and run.status == "complete"
    assert run.y.shape == (2, 50, 0)  # no reference/output keys: only u recorded


def test_run_arrays_are_trial_time_channel_and_round_trip(tmp_path):
    spec = ilc_mj.load_task("srv02_rigid/sine", horizon_steps=300)
    run = run_controller(spec, "adaptive", iterations=3)
    assert run.y.shape == (3, 300, 1) and run.u.shape == (3, 300, 1)
    assert run.signals["s"].shape == (3, 300, 1)
    np.testing.assert_allclose(run.t, np.arange(300) * 0.002)
    np.testing.assert_array_equal(run.e, run.y_d - run.y)
    path = run.save(tmp_path)
    back = Run.load(path)
    for key in ("t", "y_d", "y", "e", "u"):
        np.testing.assert_array_equal(getattr(back, key), getattr(run, key))
    np.testing.assert_array_equal(back.signals["s"], run.signals["s"])
    assert back.summary() == run.summary()


def test_identical_trials_for_identical_inputs():
    spec = ilc_mj.load_task("srv02_rigid/sine", horizon_steps=200)
    run = run_controller(spec, "adaptive_off", iterations=3)
    assert np.array_equal(run.y[0], run.y[1]) and np.array_equal(run.y[0], run.y[2])


def test_divergence_is_reported_and_finished_trials_kept():
    spec = ilc_mj.load_task("srv02_rigid/sine", horizon_steps=200)
    env = ilc_mj.make(spec)
    policy = make_policy(spec.controllers["pd"], env)
    run = run_trials(env, policy, 4, outputs=spec.outputs, divergence_limit=1e-3)
    # trial 1 has no response (u = 0); trial 2 moves the arm past a 1 mrad limit
    assert run.status == "diverged" and "trial 2" in run.message
    assert run.iterations == 1 and np.all(np.isfinite(run.y))
    assert run.converged_at is None


def test_interrupt_keeps_finished_trials():
    spec = ilc_mj.load_task("srv02_rigid/sine", horizon_steps=100)
    env = ilc_mj.make(spec)
    policy = make_policy(spec.controllers["pd"], env)
    calls = {"n": 0}

    def interrupting(ts):
        calls["n"] += 1
        if calls["n"] == 250:
            raise KeyboardInterrupt
        return policy(ts)

    interrupting.horizon = 100
    run = run_trials(env, interrupting, 5, outputs=spec.outputs)
    assert run.status == "interrupted" and run.iterations == 2


def test_policy_learns_between_episodes_without_the_runner():
    # as under dm_control.viewer: only policy(time_step) calls, episodes back to back
    spec = ilc_mj.load_task("srv02_rigid/sine", horizon_steps=100)
    env = ilc_mj.make(spec)
    policy = make_policy(spec.controllers["pd"], env)
    for _ in range(2):
        ts = env.reset()
        while not ts.last():
            ts = env.step(policy(ts))
    assert policy.iteration == 2 and np.any(policy.u_ff != 0)


def test_short_trial_cannot_learn():
    spec = ilc_mj.load_task("srv02_rigid/sine", horizon_steps=100)
    env = ilc_mj.make(spec)
    policy = make_policy(spec.controllers["pd"], env)
    policy(env.reset())
    with pytest.raises(RuntimeError, match="after 1 of 100 steps"):
        policy.end_trial()
