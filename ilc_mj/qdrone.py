"""Quanser QDrone (first generation) in free flight (thesis §4.1).

Model: ``models/qdrone.xml``. Tracked outputs: world position x, y, z (m) and yaw ψ (rad,
ZYX Euler angles: ψ about world z, then θ pitch about y, φ roll about x). Inputs: the
four rotor thrusts (N, 0 … 5.5, each through a 40 ms first-order lag).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from ilc_mj.plant import TrackingPhysics, load_spec

OUTPUTS = ("x", "y", "z", "yaw")
ANGULAR_OUTPUTS = frozenset({"yaw"})
ACTUATORS = ("rotor_1", "rotor_2", "rotor_3", "rotor_4")
BODIES = ("qdrone",)


@dataclass(frozen=True)
class ModelOptions:
    """The QDrone has no model options (disturbances change mass or rotors)."""


def build_model(options: ModelOptions = ModelOptions()) -> mujoco.MjModel:
    """Returns the compiled MjModel."""
    return load_spec("qdrone").compile()


def euler_zyx(quat) -> np.ndarray:
    """Returns (roll φ, pitch θ, yaw ψ) in rad of a unit quaternion (w, x, y, z)."""
    w, x, y, z = (float(c) for c in quat)  # scalar math: this runs every step
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(min(1.0, max(-1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def euler_rates(euler, gyro) -> np.ndarray:
    """Returns (φ̇, θ̇, ψ̇) from the body angular velocity (p, q, r) (ZYX kinematics)."""
    roll, pitch = float(euler[0]), float(euler[1])
    p, q, r = (float(c) for c in gyro)
    sr, cr, cp = math.sin(roll), math.cos(roll), math.cos(pitch)
    lateral = q * sr + r * cr
    return np.array([p + lateral * math.tan(pitch), q * cr - r * sr, lateral / cp])


def yaw_quat(yaw: float) -> np.ndarray:
    """Returns the quaternion (w, x, y, z) of a pure yaw rotation."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


class Physics(TrackingPhysics):
    """QDrone physics with named accessors."""

    def _vector(self, name: str, size: int) -> np.ndarray:
        start = self.sensor_index((name,))[0]
        return self.data.sensordata[start:start + size].copy()

    def position(self) -> np.ndarray:
        """Returns the world position of the IMU / centre of mass (m), (3,)."""
        return self._vector("qdrone_position", 3)

    def velocity(self) -> np.ndarray:
        """Returns the world linear velocity (m/s), (3,)."""
        return self._vector("qdrone_velocity", 3)

    def euler(self) -> np.ndarray:
        """Returns (roll, pitch, yaw) in rad, ZYX convention."""
        return euler_zyx(self._vector("imu_orientation", 4))

    def body_rates(self) -> np.ndarray:
        """Returns the body angular velocity (p, q, r) from the gyro (rad/s)."""
        return self._vector("imu_gyro", 3)

    def euler_rates(self) -> np.ndarray:
        """Returns (φ̇, θ̇, ψ̇) (rad/s)."""
        return euler_rates(self.euler(), self.body_rates())

    def rotor_thrusts(self) -> np.ndarray:
        """Returns the delivered rotor thrusts (N): the lagged actuator states, (4,)."""
        return self.data.act.copy()

    def outputs(self) -> np.ndarray:
        return np.concatenate([self.position(), self.euler()[2:]])

    def output_rates(self) -> np.ndarray:
        return np.concatenate([self.velocity(), self.euler_rates()[2:]])

    def state_observation(self) -> dict[str, np.ndarray]:
        euler, gyro = self.euler(), self.body_rates()
        return {"position": self.position(), "velocity": self.velocity(), "euler": euler,
                "euler_rates": euler_rates(euler, gyro), "body_rates": gyro,
                "rotor_thrusts": self.rotor_thrusts()}


def hover_thrust(physics) -> float:
    """Returns the per-rotor hover thrust of the ``hover`` keyframe (N): m·g/4 nominal."""
    key = physics.model.ptr.key("hover")
    return float(key.ctrl[0])


def initial_state(physics: Physics, spec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns (qpos, qvel, act): hovering at the reference's initial point and yaw, with
    the rotors at the nominal hover thrust (the keyframe's)."""
    r0 = {ch: float(spec.reference[ch].evaluate(0.0)) for ch in OUTPUTS}
    qpos = np.concatenate([[r0["x"], r0["y"], r0["z"]], yaw_quat(r0["yaw"])])
    act = np.full(physics.model.na, hover_thrust(physics))
    return qpos, np.zeros(physics.model.nv), act
