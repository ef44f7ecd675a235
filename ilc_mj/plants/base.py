"""What every plant module shares: loading its MJCF and reading its tracked outputs.

A plant module (``ilc_mj/<stem>.py`` beside ``models/<stem>.xml``) defines, in this order:
constants ``OUTPUTS`` (tracked output channels, each a named sensor), ``ANGULAR_OUTPUTS``,
``ACTUATORS``, ``BODIES`` (that disturbances may act on), a frozen ``ModelOptions``
dataclass, ``build_model(options) -> mujoco.MjModel``, a ``Physics`` subclass of
:class:`TrackingPhysics` with noun accessors, and ``initial_state(physics, spec)``.
"""

from __future__ import annotations

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco

from ilc_mj.resources import model_path


def load_spec(stem: str) -> mujoco.MjSpec:
    """Returns the editable MjSpec of ``models/<stem>.xml``."""
    return mujoco.MjSpec.from_file(str(model_path(stem)))


class TrackingPhysics(dm_mujoco.Physics):
    """Physics whose tracked outputs and their rates are named sensors.

    Subclasses set ``OUTPUT_SENSORS`` and ``RATE_SENSORS`` (scalar sensors, one per
    output channel) or override :meth:`outputs` and :meth:`output_rates`.
    """

    OUTPUT_SENSORS: tuple[str, ...] = ()
    RATE_SENSORS: tuple[str, ...] = ()

    def sensor(self, name: str) -> np.ndarray:
        """Returns a named sensor's reading (a copy)."""
        return np.array(self.named.data.sensordata[name], dtype=float)

    def sensor_index(self, names: tuple[str, ...]) -> np.ndarray:
        """Returns the sensordata addresses of scalar sensors (cached: named indexing is
        slow on the per-step path)."""
        cache = self.__dict__.setdefault("_sensor_index_cache", {})
        if names not in cache:
            model = self.model.ptr
            cache[names] = np.array(
                [model.sensor_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, n)] for n in names],
                dtype=int,
            )
        return cache[names]

    def outputs(self) -> np.ndarray:
        """Returns the true tracked outputs y, shape (n_outputs,)."""
        return self.data.sensordata[self.sensor_index(self.OUTPUT_SENSORS)]

    def output_rates(self) -> np.ndarray:
        """Returns ẏ, shape (n_outputs,)."""
        return self.data.sensordata[self.sensor_index(self.RATE_SENSORS)]

    def state_observation(self) -> dict[str, np.ndarray]:
        """Returns the plant's state entries of the observation."""
        return {"position": self.data.qpos.copy(), "velocity": self.data.qvel.copy()}
