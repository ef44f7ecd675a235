"""The environment layer: the tracking task every plant shares (``tracking``), the validated
task types (``spec``), trajectories (``references``) and the dead-zone wrapper
(``deadzone``)."""

from __future__ import annotations

from dm_control.rl import control

from ilc_mj.env.deadzone import DeadZoneWrapper
from ilc_mj.env.spec import TaskSpec
from ilc_mj.env.tracking import make_environment


def make(spec: TaskSpec) -> control.Environment | DeadZoneWrapper:
    """Returns the environment of a validated task: the plant's dm_control Environment,
    wrapped in the dead-zone when the task declares one."""
    env = make_environment(spec)
    if spec.deadzone is not None:
        env = DeadZoneWrapper(env, spec.deadzone)
    return env
