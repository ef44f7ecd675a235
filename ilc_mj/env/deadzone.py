"""Actuator dead-zone (thesis §3.2.2, eq. 3.61) and the wrapper that injects it between a
policy and the physics (the inverses the controllers use: ``ilc_mj.control.laws.deadzone``).

Sign convention (the one the inverses share): b_l ≤ 0 ≤ b_r, slopes m_l, m_r > 0,

    DZ(v) = m_r (v − b_r)   for v ≥ b_r
          = 0               for b_l < v < b_r
          = m_l (v − b_l)   for v ≤ b_l.

All functions are pure and broadcast over arrays; v and u are in actuator units (V).
"""

from __future__ import annotations

import dm_env
import numpy as np
from dm_control.rl import control

from ilc_mj.env.spec import DeadZoneSpec


def deadzone(v, b_r: float, b_l: float, m_r: float, m_l: float):
    """Returns DZ(v): the actuator's output for the command v (a float for a scalar v,
    else an array; the scalar branch is the wrapper's per-step path)."""
    if isinstance(v, float) or np.ndim(v) == 0:  # a float first: np.ndim costs ~1 µs a step
        v = float(v)
        return m_r * (v - b_r) if v >= b_r else (m_l * (v - b_l) if v <= b_l else 0.0)
    v = np.asarray(v, dtype=float)
    return np.where(v >= b_r, m_r * (v - b_r), np.where(v <= b_l, m_l * (v - b_l), 0.0))


class DeadZoneWrapper(dm_env.Environment):
    """Wraps a dm_control environment so that the named action channels pass DZ(·).

    The wrapper is stateless: nothing carries across steps or episodes. Every other
    attribute (``physics``, ``task``, ``control_timestep``) is the wrapped environment's.
    """

    def __init__(self, env: control.Environment, spec: DeadZoneSpec):
        self._env = env
        self.deadzone_spec = spec
        names = list(env.physics.named.data.ctrl.axes.row.names)
        self._channels = np.array([names.index(a) for a in spec.actuators], dtype=int)

    def apply(self, action) -> np.ndarray:
        """Returns the action after the dead-zone (what reaches the actuators)."""
        out = np.array(action, dtype=float, copy=True).reshape(-1)
        s = self.deadzone_spec
        for c in self._channels:  # a few channels: the scalar path beats np.where here
            out[c] = deadzone(out[c], s.b_r, s.b_l, s.m_r, s.m_l)
        return out

    def step(self, action):
        return self._env.step(self.apply(action))

    def reset(self):
        return self._env.reset()

    def observation_spec(self):
        return self._env.observation_spec()

    def action_spec(self):
        return self._env.action_spec()

    @property
    def unwrapped(self) -> control.Environment:
        """Returns the wrapped dm_control environment."""
        return self._env

    def __getattr__(self, name):
        return getattr(self._env, name)
