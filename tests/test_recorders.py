"""Extra recorded signals: named sensors a plant declares, sampled where the policy acts."""

import numpy as np
import pytest

import ilc_mj
from ilc_mj.control.registry import make_policy
from ilc_mj.env.recorders import SensorRecorder, make_recorder
from ilc_mj.run.runner import run_controller, run_trials

RIGID = "srv02_rigid/sine"


def _rigid(horizon: int = 100):
    spec = ilc_mj.load_task(RIGID, horizon_steps=horizon)
    env = ilc_mj.make(spec)
    return spec, env, make_policy(spec.controllers["adaptive"], env)


def test_recorded_sensor_is_sampled_at_the_observation_the_policy_sees():
    spec, env, policy = _rigid()
    recorder = SensorRecorder(env.physics, {"theta": ("servo_angle", None), "omega": ("servo_velocity", 0)})
    run = run_trials(env, policy, 2, outputs=spec.outputs, recorder=recorder)
    # the task has no encoder quantisation: the observed output is the sensor itself
    assert run.signals["theta"].shape == run.y.shape == (2, 100, 1)
    assert np.array_equal(run.signals["theta"], run.y)
    assert run.signals["omega"].shape == (2, 100, 1) and np.any(run.signals["omega"] != 0)
    assert set(run.signals) == {*policy.signal_names(), "theta", "omega"}


def test_plants_without_declared_sensors_record_only_the_policy_signals():
    spec, env, policy = _rigid()
    assert make_recorder(spec, env.physics) is None
    assert set(run_controller(spec, "adaptive", 1).signals) == set(policy.signal_names())


def test_a_recorded_name_may_not_shadow_a_policy_signal():
    spec, env, policy = _rigid()
    name = policy.signal_names()[0]
    recorder = SensorRecorder(env.physics, {name: ("servo_angle", 0)})
    with pytest.raises(ValueError, match=f"both record {name}"):
        run_trials(env, policy, 1, outputs=spec.outputs, recorder=recorder)


@pytest.mark.parametrize(
    "sensors, match",
    [
        ({"x": ("no_such_sensor", None)}, "no sensor 'no_such_sensor'"),
        ({"x": ("servo_angle", 1)}, "component 1"),
    ],
)
def test_unknown_sensor_or_component_is_named(sensors, match):
    _, env, _ = _rigid()
    with pytest.raises(KeyError, match=match):
        SensorRecorder(env.physics, sensors)
