"""Quanser QDrone (first generation) in free flight (thesis §4.1).

Model: ``models/qdrone.xml``. Tracked outputs: world position x, y, z (m) and yaw ψ (rad,
ZYX Euler angles: ψ about world z, then θ pitch about y, φ roll about x). Inputs: the
four rotor thrusts (N, 0 … 5.5, each through a 40 ms first-order lag).
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass

import mujoco
import numpy as np

from ilc_mj.plants.base import TrackingPhysics, load_spec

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
    return np.array(euler_zyx_list(quat))


def euler_zyx_list(quat) -> list[float]:
    """Returns :func:`euler_zyx` as a list of floats (the per-step form)."""
    return _euler_zyx(*map(float, quat))


def _euler_zyx(w: float, x: float, y: float, z: float) -> list[float]:
    """:func:`euler_zyx_list` of the quaternion's four floats (scalar math: this runs every step)."""
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(min(1.0, max(-1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return [roll, pitch, yaw]


def euler_rates(euler, gyro) -> np.ndarray:
    """Returns (φ̇, θ̇, ψ̇) from the body angular velocity (p, q, r) (ZYX kinematics)."""
    return np.array(euler_rates_list(euler, gyro))


def euler_rates_list(euler, gyro) -> list[float]:
    """Returns :func:`euler_rates` as a list of floats (the per-step form)."""
    return _euler_rates(float(euler[0]), float(euler[1]), *map(float, gyro))


def _euler_rates(roll: float, pitch: float, p: float, q: float, r: float) -> list[float]:
    """:func:`euler_rates_list` of roll, pitch (rad) and the body rates p, q, r (rad/s)."""
    sr, cr, cp = math.sin(roll), math.cos(roll), math.cos(pitch)
    lateral = q * sr + r * cr
    return [p + lateral * math.tan(pitch), q * cr - r * sr, lateral / cp]


def yaw_quat(yaw: float) -> np.ndarray:
    """Returns the quaternion (w, x, y, z) of a pure yaw rotation."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


class Physics(TrackingPhysics):
    """QDrone physics with named accessors."""

    def _vector(self, name: str, size: int) -> np.ndarray:
        start = self.sensor_index((name,))[0]
        return self.data.sensordata[start : start + size].copy()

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
        return {
            "position": self.position(),
            "velocity": self.velocity(),
            "euler": euler,
            "euler_rates": euler_rates(euler, gyro),
            "body_rates": gyro,
            "rotor_thrusts": self.rotor_thrusts(),
        }

    def sample_reader(self, names: tuple[str, ...]):
        """Returns ``read(s) -> (y, ẏ, entries)`` for ``s`` the sensordata as a list of floats:
        the values :meth:`outputs`, :meth:`output_rates` and :meth:`state_observation` (the
        entries ``names``) give, as float lists, from one pass over the sensors (the runner's
        fast path reads them every control step). None if a name is not read from sensors."""
        kinds = ("position", "velocity", "euler", "euler_rates", "body_rates")
        if not set(names) <= set(kinds):
            return None
        pos, vel, quat, gyro = (
            int(self.sensor_index((n,))[0])
            for n in ("qdrone_position", "qdrone_velocity", "imu_orientation", "imu_gyro")
        )
        pick = tuple(kinds.index(n) for n in names)
        if len(pick) > 1:
            select = operator.itemgetter(*pick)
        else:  # itemgetter of one index gives the item, of none fails: a tuple either way
            select = (lambda values: ()) if not pick else (lambda values, i=pick[0]: (values[i],))

        def read(s: list[float]):
            angles = _euler_zyx(s[quat], s[quat + 1], s[quat + 2], s[quat + 3])
            body = s[gyro : gyro + 3]
            rates = _euler_rates(angles[0], angles[1], *body)
            p, v = s[pos : pos + 3], s[vel : vel + 3]
            return p + angles[2:], v + rates[2:], select((p, v, angles, rates, body))

        return read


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


# mixer ---------------------------------------------------------------------------------


def allocation_matrix(model: mujoco.MjModel, body: str = "qdrone") -> np.ndarray:
    """Returns A (4, 4): [U₁ (N), τ_x, τ_y, τ_z (N·m)] = A·f for rotor thrusts f (N).

    Built from the model alone: each actuator's site position relative to the body's
    centre of mass, its thrust direction (the site's z axis) and the reaction moment of
    its gear (entries 3–5, along the site axes), all in the body frame. Columns follow
    the actuator order (rotor_1 … rotor_4).
    """
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
    com = np.array(model.body_ipos[b])
    a = np.zeros((4, model.nu))
    for i in range(model.nu):
        if model.actuator_trntype[i] != mujoco.mjtTrn.mjTRN_SITE:
            raise ValueError(f"actuator {i} does not act on a site")
        site = model.actuator_trnid[i, 0]
        if model.site_bodyid[site] != b:
            raise ValueError(f"actuator {i}'s site is not on body {body!r}")
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.site_quat[site])
        rot = rot.reshape(3, 3)
        gear = model.actuator_gear[i]
        direction = rot @ gear[:3]
        moment = np.cross(model.site_pos[site] - com, direction) + rot @ gear[3:6]
        a[0, i] = direction[2]
        a[1:, i] = moment
    return a


def mix(u, a_inv, lo, hi) -> np.ndarray:
    """Returns rotor thrusts f (4,) in N for U = [U₁, τ_x, τ_y, τ_z] (N, N·m).

    f = A⁻¹·U when that fits [lo, hi] per rotor. Otherwise the yaw part A⁻¹·[0, 0, 0, τ_z]
    is scaled by the largest factor in [0, 1] that keeps every rotor in range (yaw gives
    way first), then every rotor is clipped (the torques are then what the clipping
    leaves). ``a_inv`` (4, 4) may be an array or nested lists; the arithmetic is
    :func:`mix_list`'s."""
    rows = a_inv.tolist() if isinstance(a_inv, np.ndarray) else a_inv
    return np.array(mix_list(list(map(float, u)), rows, list(map(float, lo)), list(map(float, hi))))


def mix_list(u: list[float], rows: list[list[float]], lo: list[float], hi: list[float]) -> list[float]:
    """Returns :func:`mix` as a list of floats (the per-step form, run every control step:
    scalar arithmetic unrolled over the four rotors, because numpy's and a loop's per-call
    costs dominate at this size). ``u`` (4,) floats, ``rows`` A⁻¹ as 4 lists of 4 floats,
    ``lo``/``hi`` (4,) floats."""
    u0, u1, u2, u3 = u
    (a0, b0, c0, d0), (a1, b1, c1, d1), (a2, b2, c2, d2), (a3, b3, c3, d3) = rows
    rest = [a0 * u0 + b0 * u1 + c0 * u2, a1 * u0 + b1 * u1 + c1 * u2, a2 * u0 + b2 * u1 + c2 * u2,
            a3 * u0 + b3 * u1 + c3 * u2]  # fmt: skip
    yaw = [d0 * u3, d1 * u3, d2 * u3, d3 * u3]
    f = [rest[0] + yaw[0], rest[1] + yaw[1], rest[2] + yaw[2], rest[3] + yaw[3]]
    lo0, lo1, lo2, lo3 = lo
    hi0, hi1, hi2, hi3 = hi
    if lo0 <= f[0] <= hi0 and lo1 <= f[1] <= hi1 and lo2 <= f[2] <= hi2 and lo3 <= f[3] <= hi3:
        return f
    scale = 1.0
    for j in range(4):
        if yaw[j] > 0.0 and f[j] > hi[j]:
            scale = min(scale, max(hi[j] - rest[j], 0.0) / yaw[j])
        elif yaw[j] < 0.0 and f[j] < lo[j]:
            scale = min(scale, max(rest[j] - lo[j], 0.0) / -yaw[j])
    return [min(max(rest[j] + scale * yaw[j], lo[j]), hi[j]) for j in range(4)]
