"""Extra signals a run records beside the policy's own: named sensors of the plant.

A plant module may declare ``RECORDED_SENSORS = {signal: (sensor, component)}``: every run of
that plant then records, as ``run.signals[signal]`` (K, N, c), the named MuJoCo sensor's
component (``None``: all its components) at the samples t_0 … t_{N−1}, the states whose
observations the policy acts on. The flexible arm records its tip deflection p this way
(``ilc_mj.plants.srv02_flex``). The runner asks :func:`make_recorder` for the recorder of a
task and calls :meth:`SensorRecorder.sample` once per control step; it knows no plant.
"""

from __future__ import annotations

from collections.abc import Mapping

import mujoco
import numpy as np

from ilc_mj.env.spec import TaskSpec
from ilc_mj.plants import plant_module


class SensorRecorder:
    """Reads named components of a physics' sensors; one (c,) array per signal and sample.

    ``sensors`` maps each signal name to (sensor name, component or None for all).
    """

    def __init__(self, physics, sensors: Mapping[str, tuple[str, int | None]]):
        self._physics = physics
        model = physics.model.ptr
        self._index: list[np.ndarray] = []
        for signal, (sensor, component) in sensors.items():
            sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, sensor)
            if sid < 0:
                raise KeyError(f"recorded signal {signal!r}: the model has no sensor {sensor!r}")
            adr, dim = int(model.sensor_adr[sid]), int(model.sensor_dim[sid])
            if component is not None and not 0 <= component < dim:
                raise KeyError(f"recorded signal {signal!r}: sensor {sensor!r} has no component {component}")
            parts = range(dim) if component is None else (component,)
            self._index.append(np.array([adr + c for c in parts], dtype=int))
        self.names: tuple[str, ...] = tuple(sensors)

    def sample(self) -> list[np.ndarray]:
        """Returns the signals' values at the physics' current state, in ``names`` order
        (fresh arrays: the sensor buffer changes with the next step)."""
        return self.take(self._physics.data.sensordata)

    def take(self, sensordata: np.ndarray) -> list[np.ndarray]:
        """Returns the signals from sensordata (..., nsensordata): (..., c) each, in ``names``
        order (the runner's fast path keeps a trial's sensordata rows and picks them once)."""
        return [sensordata[..., i] for i in self._index]


def make_recorder(spec: TaskSpec, physics) -> SensorRecorder | None:
    """Returns the recorder of the sensors the task's plant declares (``RECORDED_SENSORS``),
    or None when it declares none."""
    sensors = getattr(plant_module(spec.plant), "RECORDED_SENSORS", None)
    return SensorRecorder(physics, sensors) if sensors else None
