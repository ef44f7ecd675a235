"""The tracking task every plant shares, and the environment factory.

Sign and timing convention (the one place it is applied):

* ``e = y_d − y`` for every output channel, ``ė = ẏ_d − ẏ``.
* Sample k belongs to time t_k = k·Δ. The observation at t_k is what the policy sees
  when it chooses u_k; u_k is held over [t_k, t_k + Δ). A trial is N control steps, so a
  recorded trial has N samples t_0 … t_{N−1}.
* Disturbances that depend on time are evaluated at t_k and held over the step.

Unlike dm_control's own suite, whose tasks draw random initial states, every ILC trial
starts from the same state: ``initialize_episode`` sets it deterministically (the plant's
``initial_state``), and MuJoCo's reset clears the warm-start, so three resets give a
bitwise-identical full physics state. ``self.random`` is never used.
"""

from __future__ import annotations

import collections
import math
from typing import NamedTuple

import mujoco
import numpy as np
from dm_control.mujoco import wrapper
from dm_control.rl import control
from dm_control.suite import base

from ilc_mj.env.spec import TaskSpec
from ilc_mj.errors import ConfigError
from ilc_mj.plants import plant_module


class SampleGrid(NamedTuple):
    """A task's tables on the sample grid t_k = k·Δ, k = 0 … N: what ``before_step`` and the
    observation look up, for a caller that steps the physics itself (the runner's fast
    path)."""

    reference: np.ndarray  # (N + 1, 3, n_outputs): y_d, ẏ_d, ÿ_d
    #: input disturbances in task order: (actuator id, (N + 1,) added to its ctrl after DZ)
    inputs: tuple[tuple[int, np.ndarray], ...]
    #: force disturbances in task order: (body id, (N + 1, 3) world force, xfrc_applied[:3])
    forces: tuple[tuple[int, np.ndarray], ...]


class TrackingTask(base.Task):
    """Track ``spec.reference`` on the plant's output channels over a fixed horizon.

    Observations (all float arrays): ``time`` (1,), ``reference`` y_d, ``reference_rate``
    ẏ_d, ``reference_accel`` ÿ_d, ``output`` y (as measured: encoder quantisation
    applies), ``output_rate`` ẏ, ``error`` e, ``error_rate`` ė (each (n_outputs,), in the
    output units) plus the plant's own state entries. Reward: mean over channels of
    exp(−(e/tol)²), in [0, 1].

    The reference and the time-varying disturbances are tabulated once on the sample
    grid t_k = k·Δ, k = 0 … N (the per-step path only looks them up); at a time off the
    grid (a user stepping the physics by hand) they are evaluated directly.
    """

    def __init__(self, spec: TaskSpec, random=None):
        super().__init__(random=random)
        self._spec = spec
        self._module = plant_module(spec.plant)
        self._dt = spec.control_timestep
        grid = np.arange(spec.horizon_steps + 1) * self._dt
        # (N + 1, order 0..2, n_outputs)
        self._ref_grid = np.stack([self.reference(grid, k) for k in range(3)], axis=1)
        self._inputs = [(d.target, d.signals["signal"]) for d in spec.disturbances if d.type == "input"]
        self._input_grid = [signal.evaluate(grid) for _, signal in self._inputs]
        self._forces = [d for d in spec.disturbances if d.type == "force"]
        self._force_grid = [
            np.stack(
                [d.signals[a].evaluate(grid) if a in d.signals else np.zeros_like(grid) for a in "xyz"],
                axis=1,
            )
            for d in self._forces
        ]
        self._ids: tuple[np.ndarray, np.ndarray] | None = None
        counts = spec.sensing.encoder_counts
        self._quantum = None if counts is None else 2.0 * np.pi / counts
        self._angular = np.asarray(spec.angular, dtype=bool)
        self._cache_time: float | None = None
        self._cache: tuple = ()

    @property
    def spec(self) -> TaskSpec:
        """Returns the task's validated spec."""
        return self._spec

    def initialize_episode(self, physics):
        qpos, qvel, act = self._module.initial_state(physics, self._spec)
        physics.data.qpos[:] = qpos
        physics.data.qvel[:] = qvel
        if physics.model.na:
            physics.data.act[:] = act
        physics.data.ctrl[:] = 0.0
        physics.data.xfrc_applied[:] = 0.0
        self._cache_time = None
        if self._ids is None:
            m = physics.model.ptr
            self._ids = (
                np.array(
                    [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a, _ in self._inputs],
                    dtype=int,
                ),
                np.array(
                    [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, d.target) for d in self._forces],
                    dtype=int,
                ),
            )
        super().initialize_episode(physics)

    def sample_grid(self, physics) -> SampleGrid:
        """Returns the reference and disturbance tables of this task on ``physics``' model."""
        m = physics.model.ptr
        act = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a, _ in self._inputs]
        body = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, d.target) for d in self._forces]
        return SampleGrid(
            self._ref_grid,
            tuple(zip(act, self._input_grid, strict=True)),
            tuple(zip(body, self._force_grid, strict=True)),
        )

    def _sample(self, t: float) -> int | None:
        """Returns k with t = k·Δ (to 1e-6 Δ: float time accumulates round-off) inside the
        horizon, else None."""
        k = round(t / self._dt)
        if 0 <= k <= self._spec.horizon_steps and abs(t - k * self._dt) <= 1e-6 * self._dt:
            return k
        return None

    def before_step(self, action, physics):
        super().before_step(action, physics)
        if not (self._inputs or self._forces):
            return
        t = physics.data.time
        k = self._sample(t)
        act_ids, body_ids = self._ids
        for j, (_, signal) in enumerate(self._inputs):
            value = self._input_grid[j][k] if k is not None else float(signal.evaluate(t))
            physics.data.ctrl[act_ids[j]] += value
        for j, dist in enumerate(self._forces):
            if k is not None:
                force = self._force_grid[j][k]
            else:
                force = [float(dist.signals[a].evaluate(t)) if a in dist.signals else 0.0 for a in "xyz"]
            physics.data.xfrc_applied[body_ids[j], :3] = force

    def reference(self, t, order: int = 0) -> np.ndarray:
        """Returns y_d (order 0), ẏ_d or ÿ_d at time(s) t: (n_outputs,) for a scalar t,
        (len(t), n_outputs) for an array."""
        values = [self._spec.reference[ch].evaluate(t, order) for ch in self._spec.outputs]
        return np.stack(values, axis=-1)

    def measured_output(self, physics) -> np.ndarray:
        """Returns y as the sensors report it (encoder quantisation applied)."""
        return self.quantise(np.array(physics.outputs(), dtype=float))

    def quantise(self, y: np.ndarray) -> np.ndarray:
        """Returns true outputs y (..., n_outputs) as the sensors report them: angular
        channels rounded to the encoder's quantum (none without ``[sensing]``)."""
        if self._quantum is None:
            return y
        return np.where(self._angular, np.round(y / self._quantum) * self._quantum, y)

    @property
    def quantised(self) -> bool:
        """Returns whether the measured output is quantised (an encoder on angular outputs)."""
        return self._quantum is not None and bool(self._angular.any())

    def quantise_sample(self, y: list[float]) -> list[float]:
        """Returns one sample of true outputs as :meth:`measured_output` reports it, in floats
        (the fast path's per-step form; the same IEEE operations, np.round's half-to-even
        and its sign of zero, non-finite values passed through)."""
        q = self._quantum
        if q is None:
            return y
        out = []
        for v, angular in zip(y, self._angular.tolist(), strict=True):
            x = v / q
            if angular and math.isfinite(x):
                v = math.copysign(float(round(x)), x) * q
            elif angular:
                v = x * q  # NaN stays NaN, ±inf stays ±inf, as through np.round
            out.append(v)
        return out

    def _signals(self, physics):
        """Returns (y_d, ẏ_d, ÿ_d, y, ẏ) at the physics' current time, computed once per
        time (dm_control asks for the reward and the observation of the same state)."""
        t = physics.data.time
        if self._cache_time != t:
            k = self._sample(t)
            if k is not None:
                ref = self._ref_grid[k]
                refs = (ref[0].copy(), ref[1].copy(), ref[2].copy())
            else:
                refs = tuple(self.reference(t, order) for order in range(3))
            self._cache = (
                *refs,
                self.measured_output(physics),
                np.array(physics.output_rates(), dtype=float),
            )
            self._cache_time = t
        return self._cache

    def get_observation(self, physics):
        t = physics.data.time
        y_d, yd_dot, yd_ddot, y, y_dot = self._signals(physics)
        obs = collections.OrderedDict()
        obs["time"] = np.array([t])
        obs["reference"] = y_d
        obs["reference_rate"] = yd_dot
        obs["reference_accel"] = yd_ddot
        obs["output"] = y
        obs["output_rate"] = y_dot
        obs["error"] = y_d - y
        obs["error_rate"] = yd_dot - y_dot
        obs.update(physics.state_observation())
        return obs

    def get_reward(self, physics):
        y_d, _, _, y, _ = self._signals(physics)
        e = (y_d - y) / self._spec.tolerance
        return float(np.exp(-(e * e)).mean())


def apply_model_disturbances(model: mujoco.MjModel, spec: TaskSpec) -> None:
    """Applies the task's model-level disturbances (payload, weaker actuator) in place."""
    for dist in spec.disturbances:
        if dist.type == "payload":
            body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, dist.target)
            model.body_mass[body] += dist.value
        elif dist.type == "actuator_gain":
            act = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, dist.target)
            model.actuator_gainprm[act, 0] *= dist.value
            model.actuator_biasprm[act, :] *= dist.value


def substeps(physics_timestep: float, control_timestep: float, where: str) -> int:
    """Returns the number of physics steps per control step; they must divide exactly."""
    n = round(control_timestep / physics_timestep)
    if n < 1 or abs(n * physics_timestep - control_timestep) > 1e-9 * control_timestep:
        raise ConfigError(
            where,
            "control_timestep",
            f"{control_timestep!r} s is not a multiple of the model timestep {physics_timestep!r} s",
        )
    return n


def make_environment(spec: TaskSpec) -> control.Environment:
    """Builds the dm_control environment of a task (no wrappers).

    The episode is exactly ``spec.horizon_steps`` control steps: dm_control ends an
    episode when its step count reaches time_limit / Δ, so the limit is set to
    (N − ½)·Δ, which rounds to N steps whatever the float error in N·Δ.
    """
    module = plant_module(spec.plant)
    model = module.build_model(spec.model)
    apply_model_disturbances(model, spec)
    physics = module.Physics.from_model(wrapper.MjModel(model))
    n_sub = substeps(physics.model.opt.timestep, spec.control_timestep, spec.source)
    dt = n_sub * physics.model.opt.timestep
    return control.Environment(
        physics, TrackingTask(spec), n_sub_steps=n_sub, time_limit=(spec.horizon_steps - 0.5) * dt
    )
