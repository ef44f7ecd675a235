"""Quanser SRV02 rotary servo (high gear) with the rigid bar load, driven in volts.

Model: ``models/srv02_rigid.xml`` (parameters and sources in ``models/README.md``).
The tracked output is the load-shaft angle θ (rad), the input the motor voltage (V).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from ilc_mj.plants.base import TrackingPhysics, load_spec
from ilc_mj.schema import bounds

OUTPUTS = ("servo_angle",)  # rad, load shaft
ANGULAR_OUTPUTS = frozenset(OUTPUTS)
ACTUATORS = ("servo_voltage",)  # V, ±10 V
BODIES = ("hub", "bar")


@dataclass(frozen=True)
class ModelOptions:
    """Plant options a task may set.

    ``coulomb_friction``: dry friction at the load shaft (N·m), MuJoCo ``frictionloss``
    on joint ``servo``; the thesis model has none (0).
    """

    coulomb_friction: float = field(default=0.0, metadata=bounds(lo=0.0, hi=1.0))


def build_model(options: ModelOptions = ModelOptions()) -> mujoco.MjModel:
    """Returns the compiled MjModel with the options applied."""
    spec = load_spec("srv02_rigid")
    spec.joint("servo").frictionloss = options.coulomb_friction
    return spec.compile()


class Physics(TrackingPhysics):
    """SRV02 physics with named accessors."""

    OUTPUT_SENSORS = ("servo_angle",)
    RATE_SENSORS = ("servo_velocity",)

    def servo_angle(self) -> float:
        """Returns the load-shaft angle θ (rad)."""
        return float(self.named.data.sensordata["servo_angle"][0])

    def servo_velocity(self) -> float:
        """Returns the load-shaft speed θ̇ (rad/s)."""
        return float(self.named.data.sensordata["servo_velocity"][0])

    def voltage(self) -> float:
        """Returns the commanded voltage in the actuator (V)."""
        return float(self.named.data.ctrl["servo_voltage"])

    def state_observation(self) -> dict[str, np.ndarray]:
        y = self.outputs()
        return {"servo_angle": y.copy(), "servo_velocity": self.output_rates()}


def initial_state(physics: Physics, spec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns (qpos, qvel, act): at rest at the reference's initial angle."""
    theta0 = float(spec.reference["servo_angle"].evaluate(0.0))
    return np.array([theta0]), np.zeros(1), np.zeros(physics.model.na)
