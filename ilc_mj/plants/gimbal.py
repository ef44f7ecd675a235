"""The QDrone on a passive 2-DOF roll + yaw gimbal (thesis §4.4.1).

Model: ``models/gimbal.xml`` (the drone's body and rotors are the same included files as
``qdrone.xml``). Tracked outputs: roll φ and yaw ψ (rad), the gimbal's joint angles.
Inputs: the four rotor thrusts (N).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ilc_mj.plants.base import TrackingPhysics, load_spec
from ilc_mj.plants.qdrone import hover_thrust

OUTPUTS = ("roll", "yaw")
ANGULAR_OUTPUTS = frozenset(OUTPUTS)
ACTUATORS = ("rotor_1", "rotor_2", "rotor_3", "rotor_4")
BODIES = ("qdrone", "yaw_ring")


@dataclass(frozen=True)
class ModelOptions:
    """The gimbal has no model options."""


def build_model(options: ModelOptions = ModelOptions()) -> mujoco.MjModel:
    """Returns the compiled MjModel."""
    return load_spec("gimbal").compile()


class Physics(TrackingPhysics):
    """Gimbal physics with named accessors."""

    OUTPUT_SENSORS = ("roll_angle", "yaw_angle")
    RATE_SENSORS = ("roll_velocity", "yaw_velocity")

    def roll(self) -> float:
        """Returns the roll angle φ (rad)."""
        return float(self.outputs()[0])

    def yaw(self) -> float:
        """Returns the yaw angle ψ (rad)."""
        return float(self.outputs()[1])

    def body_rates(self) -> np.ndarray:
        """Returns the drone's body angular velocity (p, q, r) from the gyro (rad/s)."""
        start = self.sensor_index(("imu_gyro",))[0]
        return self.data.sensordata[start : start + 3].copy()

    def rotor_thrusts(self) -> np.ndarray:
        """Returns the delivered rotor thrusts (N), (4,)."""
        return self.data.act.copy()

    def state_observation(self) -> dict[str, np.ndarray]:
        return {
            "angles": self.outputs().copy(),
            "rates": self.output_rates(),
            "body_rates": self.body_rates(),
            "rotor_thrusts": self.rotor_thrusts(),
        }


def initial_state(physics: Physics, spec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns (qpos, qvel, act): at the reference's initial angles, at rest, rotors at
    the nominal hover thrust. The joint order is the model's (yaw ring, then roll)."""
    qpos = np.zeros(physics.model.nq)
    m = physics.model.ptr
    for ch, joint in (("roll", "roll"), ("yaw", "yaw")):
        qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint)]] = float(
            spec.reference[ch].evaluate(0.0)
        )
    act = np.full(physics.model.na, hover_thrust(physics))
    return qpos, np.zeros(physics.model.nv), act
