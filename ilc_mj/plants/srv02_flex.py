"""Quanser SRV02 with the flexible link (thesis §3.2): hub angle θ tracked, tip deflection p.

Model: ``models/srv02_flex.xml`` (hub, clamp, actuator, sensors, link constants) plus a chain
of N hinged segments (``[model] segments``, default 10) that :mod:`ilc_mj.plants.flex_chain`
adds with MjSpec at build time. The tracked output is the hub angle θ (rad); the tip
deflection p (m) is the lateral offset of the tip from the hub's rigid line (sensor
``tip_deflection``, component y in the hub frame; see models/README.md). Every run records p
as its signal ``tip_deflection`` (:data:`RECORDED_SENSORS`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from ilc_mj.plants import flex_chain
from ilc_mj.plants.base import TrackingPhysics, load_spec
from ilc_mj.schema import bounds

OUTPUTS = ("servo_angle",)  # rad, hub
ANGULAR_OUTPUTS = frozenset(OUTPUTS)
ACTUATORS = ("servo_voltage",)  # V, ±10 V
BODIES = ("hub", "clamp", "tip_mass")
TIP_SIGNAL = "tip_deflection"  # the recorded signal of p (m)
#: extra signals every run of this plant records, {signal: (sensor, component)}: the tip
#: deflection p (m), the samples t_0 … t_{N−1} the policy sees (``ilc_mj.env.recorders``)
RECORDED_SENSORS = {TIP_SIGNAL: ("tip_deflection", 1)}


@dataclass(frozen=True)
class ModelOptions:
    """``segments``: number N of hinged rigid segments of the link. The default 10 puts the
    first two hub-locked modes within 0.14 % and 0.40 % of the Euler–Bernoulli beam; N ≥ 6
    keeps both within 2 % (models/README.md, tests/test_models.py)."""

    segments: int = field(default=10, metadata=bounds(lo=2, hi=60))


def build_model(options: ModelOptions = ModelOptions()) -> mujoco.MjModel:
    """Returns the compiled MjModel: models/srv02_flex.xml with the N = ``options.segments``
    link added (:func:`ilc_mj.plants.flex_chain.add_link`)."""
    spec = load_spec("srv02_flex")
    flex_chain.add_link(spec, options.segments)
    return spec.compile()


class Physics(TrackingPhysics):
    """Flexible-link physics with named accessors."""

    OUTPUT_SENSORS = ("servo_angle",)
    RATE_SENSORS = ("servo_velocity",)

    def servo_angle(self) -> float:
        """Returns the hub angle θ (rad)."""
        return float(self.outputs()[0])

    def _tip_address(self, sensor: str) -> int:
        """Returns the sensordata address of a tip sensor's y component (in the hub frame)."""
        return int(self.sensor_index((sensor,))[0]) + 1

    def tip_deflection(self) -> float:
        """Returns the tip deflection p (m): the tip's offset from the hub's rigid line."""
        return float(self.data.sensordata[self._tip_address("tip_deflection")])

    def tip_deflection_rate(self) -> float:
        """Returns ṗ (m/s), relative to the rotating hub frame."""
        return float(self.data.sensordata[self._tip_address("tip_deflection_rate")])

    def sample_reader(self, names: tuple[str, ...]):
        """Returns ``read(s) -> (y, ẏ, entries)`` for ``s`` the sensordata as a list of floats:
        θ, θ̇ and the :meth:`state_observation` entries ``names`` (``tip_deflection``,
        ``tip_deflection_rate``) as float lists, by address (the runner's fast path reads
        them every control step). None for any other entry."""
        tips = ("tip_deflection", "tip_deflection_rate")
        if not set(names) <= set(tips):
            return None
        (out,), (rate,) = self.sensor_index(self.OUTPUT_SENSORS), self.sensor_index(self.RATE_SENSORS)
        out, rate = int(out), int(rate)
        picks = tuple(self._tip_address(n) for n in names)
        if len(picks) == 2:  # the flexible laws' (p, ṗ): no generator at every control step
            p, p_dot = picks
            return lambda s: ([s[out]], [s[rate]], ([s[p]], [s[p_dot]]))
        return lambda s: ([s[out]], [s[rate]], tuple([s[a]] for a in picks))

    def flex_angles(self) -> np.ndarray:
        """Returns the hinge angles of the link, (N,) rad."""
        return self.data.qpos[1:].copy()

    def state_observation(self) -> dict[str, np.ndarray]:
        return {
            "servo_angle": self.outputs().copy(),
            "servo_velocity": self.output_rates(),
            "tip_deflection": np.array([self.tip_deflection()]),
            "tip_deflection_rate": np.array([self.tip_deflection_rate()]),
            "flex_angles": self.flex_angles(),
        }


def initial_state(physics: Physics, spec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns (qpos, qvel, act): link straight and at rest, hub at θ_d(0)."""
    qpos = np.zeros(physics.model.nq)
    qpos[0] = float(spec.reference["servo_angle"].evaluate(0.0))
    return qpos, np.zeros(physics.model.nv), np.zeros(physics.model.na)
