"""The runner's fast trial path (ilc_mj.run.fast) against the dm_control path it replaces."""

import itertools
import json
import struct

import numpy as np
import pytest

import ilc_mj
from ilc_mj.bench.rrlog import SceneRecorder
from ilc_mj.cli import main
from ilc_mj.config import load_task, task_names
from ilc_mj.control.laws import classic as laws
from ilc_mj.control.policies.classic import AdaptivePolicy, adaptive_control_sample, desired_regressor
from ilc_mj.control.registry import make_policy
from ilc_mj.errors import IlcError
from ilc_mj.run.runner import run_controller, run_trials

HORIZON = 200  # control steps per trial: short, and long enough for the laws' leads and filters
CATALOGUE_TRIALS = 2  # the second trial runs on what the policy learned (the catalogue grows)
TRIALS = 3  # elsewhere: the third trial runs on what the policy learned from two

CASES = [(task, c) for task in task_names() for c in load_task(task).controllers]
#: largest relative difference allowed between the paths, per case; 0: bitwise. Every case is
#: bitwise: both paths call the policy's step_arrays with the same floats, write the same
#: ctrl and xfrc_applied, and step the physics with the same mj_step2 / mj_step / mj_step1
#: (the lean loop) or the same mj_step sequence (rollout: bitwise mj_step(n) ≡ legacy step).
TOLERANCE: dict[tuple[str, str], float] = {}


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float).view(np.int64)


def _same(a: np.ndarray, b: np.ndarray, rtol: float) -> bool:
    if a.shape != b.shape:
        return False
    if rtol == 0.0:
        return bool(np.array_equal(_bits(a), _bits(b)))
    return bool(np.all(np.abs(a - b) <= rtol * np.maximum(np.abs(a), np.abs(b))))


@pytest.mark.parametrize("task, controller", CASES, ids=[f"{t}:{c}" for t, c in CASES])
def test_fast_path_run_equals_the_dm_control_run(task, controller):
    spec = load_task(task, horizon_steps=HORIZON)
    ref = run_controller(spec, controller, CATALOGUE_TRIALS, path="dm_control")
    fast = run_controller(spec, controller, CATALOGUE_TRIALS, path="fast")
    rtol = TOLERANCE.get((task, controller), 0.0)
    name = f"{task} · {controller}"
    planned = make_policy(spec.controllers[controller], ilc_mj.make(spec)).planned_input() is not None
    assert ref.trial_path == "dm_control"
    assert fast.trial_path == ("fast:rollout" if planned else "fast:lean"), name
    assert (fast.status, fast.message, fast.iterations) == (ref.status, ref.message, ref.iterations), name
    for key in ("t", "y_d", "y", "e", "u"):
        assert _same(getattr(ref, key), getattr(fast, key), rtol), f"{name}: {key} differs"
    assert set(fast.signals) == set(ref.signals), name
    for key, value in ref.signals.items():
        assert _same(value, fast.signals[key], rtol), f"{name}: signal {key} differs"


def test_adaptive_sample_law_is_the_law_bitwise():
    # the per-sample form the policy runs each step must stay the pure law's arithmetic
    rng = np.random.default_rng(7)
    specials = [np.array(v) for v in itertools.product([0.0, -0.0, 1.5, -1.0], repeat=6)]
    for n, cases in ((1, specials), (1, None), (2, None)):
        if cases is None:
            cases = [rng.standard_normal(6 * n) * 10.0 ** rng.integers(-4, 5, 6 * n) for _ in range(3000)]
        for v in cases:
            s, h, acc, rate, th = v[:n], v[n : 2 * n], v[2 * n : 3 * n], v[3 * n : 4 * n], v[4 * n :]
            law = laws.adaptive_control(s, h, th, desired_regressor(acc, rate), 0.7, 2.0)
            sample = adaptive_control_sample(
                s.tolist(), h.tolist(), th.tolist(), acc.tolist(), rate.tolist(), 0.7, 2.0
            )
            assert [struct.pack("d", x) for x in law] == [struct.pack("d", x) for x in sample], v


def test_quantised_sample_is_the_measured_output():
    task = ilc_mj.make(load_task("srv02_rigid/sine_realistic")).task
    q = 2.0 * np.pi / load_task("srv02_rigid/sine_realistic").sensing.encoder_counts
    values = [0.0, -0.0, 0.3 * q, -0.3 * q, 0.5 * q, -0.5 * q, 1.5 * q, 2.5 * q, -2.5 * q, 1.234, -0.777]
    for v in values + [float("nan"), float("inf")]:
        vector = task.quantise(np.array([v]))
        (sample,) = task.quantise_sample([v])
        assert struct.pack("d", vector[0]) == struct.pack("d", sample), v


@pytest.mark.parametrize("controller", ["pd", "adaptive"])
def test_a_mujoco_warning_diverges_the_same_trial_on_both_paths(controller):
    results = []
    for path in ("dm_control", "fast"):
        spec = load_task("srv02_rigid/sine", horizon_steps=100)
        env = ilc_mj.make(spec)
        policy = make_policy(spec.controllers[controller], env)

        def poison(run, policy=policy):  # a NaN input from sample 50 of trial 2: mjWARN_BADCTRL
            if run.iterations == 1:
                (policy.u_ff if controller == "pd" else policy.h)[50:] = np.nan

        run = run_trials(env, policy, 3, outputs=spec.outputs, on_trial=poison, path=path)
        results.append((run.status, run.message, run.iterations))
    assert results[0] == results[1]
    # the policy's NaN control is caught before MuJoCo flags it (mjWARN_BADCTRL)
    assert results[1][0] == "diverged" and results[1][2] == 1
    assert results[1][1] == "diverged at trial 2, t = 0.1 s (step 50): control [nan] non-finite"


@pytest.mark.parametrize("controller", ["pd", "adaptive"])
def test_runaway_output_diverges_the_same_step_on_both_paths(controller):
    spec = load_task("srv02_rigid/sine", horizon_steps=200)
    runs = []
    for path in ("dm_control", "fast"):
        env = ilc_mj.make(spec)
        policy = make_policy(spec.controllers[controller], env)
        runs.append(run_trials(env, policy, 4, outputs=spec.outputs, divergence_limit=1e-3, path=path))
    ref, fast = runs
    assert fast.status == "diverged" and "at step" in fast.message
    assert (fast.message, fast.iterations) == (ref.message, ref.iterations)
    assert np.array_equal(fast.y, ref.y)


class _Interrupted(AdaptivePolicy):
    def act_arrays(self, k, t, e, e_dot, ref_rate, ref_accel, extra):
        if self.iteration == 3 and k == 50:
            raise KeyboardInterrupt
        return super().act_arrays(k, t, e, e_dot, ref_rate, ref_accel, extra)


def test_ctrl_c_in_the_lean_loop_keeps_the_finished_trials():
    spec = load_task("srv02_rigid/sine", horizon_steps=100)
    env = ilc_mj.make(spec)
    ctrl = spec.controllers["adaptive"]
    policy = _Interrupted(ctrl.gains, 100, env.action_spec())
    seen = []
    run = run_trials(env, policy, 5, outputs=spec.outputs, on_trial=lambda r: seen.append(r.iterations))
    assert run.status == "interrupted" and "trial 3" in run.message
    assert run.iterations == 2 and seen == [1, 2] and run.trial_path == "fast:lean"
    ref = run_controller(spec, "adaptive", 2, path="dm_control")
    assert np.array_equal(run.y, ref.y) and np.array_equal(run.signals["s"], ref.signals["s"])


def test_forced_path_is_recorded_in_the_run_json(tmp_path, capsys):
    for path, expected in (("dm_control", "dm_control"), ("auto", "fast:rollout")):
        out = tmp_path / path
        argv = ["run", "srv02_rigid/sine", "-c", "pd", "-k", "2", "--set", "horizon_steps=100"]
        assert main([*argv, "--path", path, "--out", str(out), "-q"]) == 0
        (saved,) = out.glob("*.json")
        assert json.loads(saved.read_text())["trial_path"] == expected
    capsys.readouterr()


def test_fast_path_refused_names_the_reason():
    spec = load_task("srv02_rigid/sine", horizon_steps=50)
    env = ilc_mj.make(spec)

    def hold(time_step):
        return np.zeros(1)

    hold.horizon = 50
    with pytest.raises(IlcError, match="is not an ILCPolicy"):
        run_trials(env, hold, 1, path="fast")
    assert run_trials(env, hold, 1).trial_path == "dm_control"  # auto falls back


@pytest.mark.parametrize("controller, kept", [("pd", (2,)), ("adaptive", (1, 2, 3))])
def test_scene_recorder_gets_the_same_poses_on_both_paths(controller, kept):
    spec = load_task("srv02_flex/sine", horizon_steps=200)
    scenes, paths = [], []
    for path in ("dm_control", "fast"):
        env = SceneRecorder(ilc_mj.make(spec), trials=kept)
        run = run_controller(spec, controller, 3, env=env, path=path)
        scenes.append(env.scene())
        paths.append(run.trial_path)
    ref, fast = scenes
    # a watched feed-forward trial stays in the rollout (SceneRecorder.after_rollout)
    assert paths[1] == ("fast:rollout" if controller == "pd" else "fast:lean")
    assert sorted(fast.trials) == sorted(ref.trials) == list(kept)
    for i in kept:
        for key in ("t", "xpos", "xquat"):
            assert np.array_equal(getattr(fast.trials[i], key), getattr(ref.trials[i], key)), (
                controller,
                i,
                key,
            )


_WIND_TASK = """
plant = "srv02_rigid"
title = "test: a force on the bar and two input disturbances on one actuator"
horizon_steps = 200
tolerance_deg = 0.6
[reference.servo_angle]
type = "sine"
amplitude = 1.0
frequency = 0.125
phase_deg = 90.0
offset = -1.0
[[disturbances]]
type = "input"
actuator = "servo_voltage"
signal = { type = "sine", amplitude = 0.1, omega = 1.5 }
[[disturbances]]
type = "input"
actuator = "servo_voltage"
signal = { type = "sine", amplitude = 0.03, omega = 7.0 }
[controllers.pd]
[controllers.adaptive]
"""
_FORCE = """
[[disturbances]]
type = "force"
body = "bar"
y = { type = "sine", amplitude = 0.5, frequency = 1.0 }
"""


@pytest.mark.parametrize("controller, loop", [("pd", "fast:rollout"), ("adaptive", "fast:lean")])
def test_force_and_stacked_input_disturbances_on_both_paths(tmp_path, controller, loop):
    # the catalogue's feed-forward laws meet no force disturbance: this case puts the
    # rollout's per-step xfrc_applied controls (and two inputs on one actuator) to the test
    windy, calm = tmp_path / "windy.toml", tmp_path / "calm.toml"
    windy.write_text(_WIND_TASK + _FORCE)
    calm.write_text(_WIND_TASK)
    spec = load_task(str(windy))
    ref = run_controller(spec, controller, TRIALS, path="dm_control")
    fast = run_controller(spec, controller, TRIALS, path="fast")
    assert fast.trial_path == loop
    for key in ("t", "y", "e", "u"):
        assert _same(getattr(ref, key), getattr(fast, key), 0.0), key
    no_wind = run_controller(load_task(str(calm)), controller, TRIALS, path="fast")
    assert not np.array_equal(no_wind.y, fast.y)  # the force acts
