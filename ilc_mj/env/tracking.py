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

Trial-varying conditions (a task's ``[conditions]``, :mod:`ilc_mj.env.conditions`) apply
to an episode only when :meth:`TrackingTask.set_trial` chose its trial number before the
reset (the runner does, before every trial): that trial's draw is made at the reset —
plant variation on the model, the initial-state offset, the per-trial disturbance tables
— and its measurement noise is added to y and ẏ in the observation, where the law reads
them (y as measured = quantised y + n, e = y_d − (y + n)). With noise the observation
also carries ``true_output`` and ``true_error``, the noise-free ones a run records. The
plant's nominal values come back at the next reset or :meth:`TrackingTask.restore_nominal`.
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

from ilc_mj.env.conditions import TrialDraw, restore_model, trial_draw, vary_model
from ilc_mj.env.spec import TaskSpec
from ilc_mj.errors import ConfigError
from ilc_mj.plants import plant_module

#: observation entries of a task with measurement noise: the plant's noise-free output and
#: error (what a run records), beside ``output`` and ``error`` as the law sees them
TRUE_OUTPUT, TRUE_ERROR = "true_output", "true_error"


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
    output units) plus the plant's own state entries; with measurement noise (module
    docstring) y, ẏ, e, ė are the noisy ones and ``true_output``, ``true_error`` the plant's.
    Reward: mean over channels of exp(−(e/tol)²) on the plant's e, in [0, 1].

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
        # trial-varying conditions: random inputs are added to their actuator after the task's
        # input disturbances; a random force is added to the last force the task puts on
        # its body (the one xfrc_applied keeps), else it is a force entry of its own
        conditions = spec.conditions
        self._random_inputs = tuple(conditions.random_input) if conditions else ()
        bodies = [d.target for d in self._forces]
        self._random_forces = tuple(conditions.random_force) if conditions else ()
        self._force_targets = bodies + [b for b in self._random_forces if b not in bodies]
        self._input_targets = [a for a, _ in self._inputs] + list(self._random_inputs)
        self._noisy = conditions is not None and (conditions.has_noise or conditions.has_rate_noise)
        self._draw: TrialDraw | None = None  # the draw of the episode under way
        self._next: tuple[int, int] | None = None  # the trial set_trial chose for the next reset
        self._saved: list = []  # nominal model values the plant variation replaced
        self._trial_inputs, self._trial_forces = self._tables(None)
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

    def set_trial(self, trial: int, probe: int = 0) -> None:
        """Chooses the trial whose conditions the next reset draws: iteration ``trial``
        (from 1), or its ``probe``-th extra experiment (``probe`` ≥ 1). A no-op for a task
        without conditions; an episode no call chose runs the nominal plant."""
        if self._spec.conditions is not None:
            self._next = (int(trial), int(probe))

    @property
    def draw(self) -> TrialDraw | None:
        """Returns the draw of the episode under way (None: nominal, identically reset)."""
        return self._draw

    @property
    def conditioned(self) -> bool:
        """Returns whether the task has trial-varying conditions."""
        return self._spec.conditions is not None

    def restore_nominal(self) -> None:
        """Puts back, bitwise, the model values the current trial's plant variation changed."""
        restore_model(self._saved)
        self._saved = []

    def _tables(self, draw: TrialDraw | None) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Returns the input and force tables of a trial, in ``_input_targets`` and
        ``_force_targets`` order (the task's own, unchanged, without a draw)."""
        n = self._spec.horizon_steps + 1
        if draw is None:
            if not (self._random_inputs or self._random_forces):
                return self._input_grid, self._force_grid
            zeros = [np.zeros(n)] * len(self._random_inputs)
            extra = len(self._force_targets) - len(self._force_grid)
            return self._input_grid + zeros, self._force_grid + [np.zeros((n, 3))] * extra
        inputs = list(self._input_grid if draw.inputs is None else draw.inputs)
        forces = list(self._force_grid if draw.forces is None else draw.forces)
        inputs += [table for _, table in draw.random_input]
        forces += [np.zeros((n, 3))] * (len(self._force_targets) - len(forces))
        for body, table in draw.random_force:
            j = len(self._force_targets) - 1 - self._force_targets[::-1].index(body)
            forces[j] = forces[j] + table
        return inputs, forces

    def initialize_episode(self, physics):
        self.restore_nominal()
        self._draw = None
        if self._next is not None:
            self._draw = trial_draw(self._spec, *self._next)
            self._next = None
            self._saved = vary_model(physics.model.ptr, self._draw)
        self._trial_inputs, self._trial_forces = self._tables(self._draw)
        qpos, qvel, act = self._module.initial_state(physics, self._spec)
        if self._draw is not None and self._draw.initial_state:
            qpos = np.array(qpos, dtype=float)
            for joint, offset in self._draw.initial_state:
                adr = physics.model.ptr.joint(joint).qposadr[0]
                qpos[adr : adr + len(offset)] += offset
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
                    [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in self._input_targets],
                    dtype=int,
                ),
                np.array(
                    [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in self._force_targets],
                    dtype=int,
                ),
            )
        super().initialize_episode(physics)

    def sample_grid(self, physics) -> SampleGrid:
        """Returns the reference and disturbance tables of this task on ``physics``' model
        (those of the trial under way: its draw's, with trial-varying conditions)."""
        m = physics.model.ptr
        act = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in self._input_targets]
        body = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in self._force_targets]
        return SampleGrid(
            self._ref_grid,
            tuple(zip(act, self._trial_inputs, strict=True)),
            tuple(zip(body, self._trial_forces, strict=True)),
        )

    def trial_noise(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Returns the measurement noise of the trial under way on y and on ẏ, each
        (N + 1, n_outputs) or None where there is none."""
        draw = self._draw
        return (None, None) if draw is None else (draw.noise, draw.noise_rate)

    def _sample(self, t: float) -> int | None:
        """Returns k with t = k·Δ (to 1e-6 Δ: float time accumulates round-off) inside the
        horizon, else None."""
        k = round(t / self._dt)
        if 0 <= k <= self._spec.horizon_steps and abs(t - k * self._dt) <= 1e-6 * self._dt:
            return k
        return None

    def before_step(self, action, physics):
        super().before_step(action, physics)
        if not (self._input_targets or self._force_targets):
            return
        t = physics.data.time
        k = self._sample(t)
        act_ids, body_ids = self._ids
        for j in range(len(self._input_targets)):
            value = self._trial_inputs[j][k] if k is not None else self._off_grid_input(j, t)
            physics.data.ctrl[act_ids[j]] += value
        for j in range(len(self._force_targets)):
            force = self._trial_forces[j][k] if k is not None else self._off_grid_force(j, t)
            physics.data.xfrc_applied[body_ids[j], :3] = force

    def _varied(self, j: int, kind: str, t: float) -> tuple[float, float]:
        """Returns (scale, time) at which the j-th disturbance of ``kind`` is evaluated."""
        draw = self._draw
        if draw is None or not draw.scale:
            return 1.0, t
        index = [i for i, d in enumerate(self._spec.disturbances) if d.type == kind][j]
        return draw.scale[index], t - draw.delay[index]

    def _off_grid_input(self, j: int, t: float) -> float:
        """Returns input disturbance j at a time off the sample grid (random signals,
        defined on the grid only, are 0 there)."""
        if j >= len(self._inputs):
            return 0.0
        scale, at = self._varied(j, "input", t)
        return scale * float(self._inputs[j][1].evaluate(at))

    def _off_grid_force(self, j: int, t: float) -> list[float]:
        """Returns force disturbance j at a time off the sample grid (random forces are 0)."""
        if j >= len(self._forces):
            return [0.0, 0.0, 0.0]
        dist = self._forces[j]
        scale, at = self._varied(j, "force", t)
        return [scale * float(dist.signals[a].evaluate(at)) if a in dist.signals else 0.0 for a in "xyz"]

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
            y = self.measured_output(physics)
            y_dot = np.array(physics.output_rates(), dtype=float)
            seen, seen_rate = y, y_dot
            draw = self._draw
            if draw is not None and k is not None:  # what the law sees: y + n, ẏ + ṅ
                if draw.noise is not None:
                    seen = y + draw.noise[k]
                if draw.noise_rate is not None:
                    seen_rate = y_dot + draw.noise_rate[k]
            self._cache = (*refs, seen, seen_rate, y)
            self._cache_time = t
        return self._cache

    def get_observation(self, physics):
        t = physics.data.time
        y_d, yd_dot, yd_ddot, y, y_dot, true_y = self._signals(physics)
        obs = collections.OrderedDict()
        obs["time"] = np.array([t])
        obs["reference"] = y_d
        obs["reference_rate"] = yd_dot
        obs["reference_accel"] = yd_ddot
        obs["output"] = y
        obs["output_rate"] = y_dot
        obs["error"] = y_d - y
        obs["error_rate"] = yd_dot - y_dot
        if self._noisy:
            obs[TRUE_OUTPUT] = true_y
            obs[TRUE_ERROR] = y_d - true_y
        obs.update(physics.state_observation())
        return obs

    def get_reward(self, physics):
        y_d, _, _, _, _, y = self._signals(physics)  # what the plant did, without noise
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
