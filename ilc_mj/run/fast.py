"""The fast trial path: trials of an :class:`~ilc_mj.control.policies.base.ILCPolicy` on a
tracking environment, stepped without dm_control's TimeStep and observation dicts.

The dm_control path (``env.step`` per control step, :func:`ilc_mj.run.runner.run_trials`)
stays the reference, and the viewer's; this path computes the same trials bitwise:

* **rollout** (a policy whose trial input is fixed before the trial,
  :meth:`~ilc_mj.control.policies.base.ILCPolicy.planned_input`: P, PD and the other
  feed-forward laws): the dead-zone and the task's input disturbances are applied to the
  whole input at once, the wind forces become per-step ``xfrc_applied`` controls, and the
  trial is one ``mujoco.rollout`` call; the outputs at the samples t_k are the sensors
  rollout records at physics step k·n_sub (computed from that state, as dm_control's
  ``mj_step1`` computes them).
* **lean** (feedback laws, and any trial a watching wrapper follows): one Python loop per
  control step that reads the sensors once (a float list), gives the policy's
  :meth:`~ilc_mj.control.policies.base.ILCPolicy.step_arrays` e, ė, ẏ_d, ÿ_d and the plant
  entries it :attr:`~ilc_mj.control.policies.base.ILCPolicy.observes`, writes ``ctrl``
  (dead-zone, then the input disturbances added) and ``xfrc_applied`` as
  ``TrackingTask.before_step`` does, and steps the physics as dm_control's legacy step
  does: ``mj_step2``, ``mj_step(n_sub − 1)``, ``mj_step1`` (same arithmetic as
  ``mj_step(n_sub)``, and the sensors are those of the new state).

What the outputs are: plants whose tracked outputs are scalar named sensors
(``TrackingPhysics.OUTPUT_SENSORS`` / ``RATE_SENSORS``) are read by address; a plant that
computes them (the QDrone's yaw from its IMU quaternion) may give a
``Physics.sample_reader(names)`` that returns them from one read of the sensors, else its
``outputs()`` / ``output_rates()`` are called. A policy's plant entries (``tip_deflection``,
``euler``) come from the physics method of the same name, else from
``state_observation()``. Encoder quantisation is the task's
(:meth:`~ilc_mj.env.tracking.TrackingTask.quantise_sample`).

Wrappers: the dead-zone wrapper is applied here; a wrapper that watches the physics (the
bench's scene recorder) takes part by defining ``wrapped`` (the environment it wraps),
``watch_steps()`` (asked after its ``reset()``: does it follow this trial?) and
``after_step(last)`` (called after every control step of a followed trial, which then
runs in the lean loop); one that also defines ``after_rollout(model, states, spec)`` is
instead given a rollout trial's physics states after every control step ((N, nstate),
``mj_getState`` of ``spec``), and the trial stays in the rollout. Any other wrapper, or
any other policy, keeps the run on the dm_control path (:func:`plan_fast` says why).

Trial-varying conditions (:mod:`ilc_mj.env.conditions`): each trial's disturbance tables
are read from the task after its reset (which drew them), and its measurement noise enters
only what the policy learns from: the e, ė handed to ``step_arrays`` (lean) or to
``record_trial`` (rollout) are y_d − (y + n), ẏ_d − (ẏ + ṅ); the rows keep the plant's y.

Failures are those of the dm_control path: a non-finite control of the policy (before
the dead-zone, :func:`check_finite`) raises :class:`NonFinite`, a MuJoCo warning in a trial
``PhysicsError`` with dm_control's message (both checked once per trial: MuJoCo resets a
bad state, so the rest of the trial stays finite and is discarded), and the outputs are
checked for non-finite or runaway values after the trial.
"""

from __future__ import annotations

import gc
from operator import sub

import mujoco
import numpy as np
from dm_control.rl import control
from mujoco import rollout as mj_rollout

from ilc_mj.control.policies.base import ILCPolicy, stack_rows
from ilc_mj.env.deadzone import DeadZoneWrapper, deadzone
from ilc_mj.env.tracking import TrackingTask
from ilc_mj.plants.base import TrackingPhysics

#: ``--path`` values: the fast path where it applies, else dm_control (``auto``); the fast
#: path or an error (``fast``); always the environment's step (``dm_control``)
PATHS = ("auto", "fast", "dm_control")

_WARNINGS = tuple(n for n in mujoco.mjtWarning.__members__ if n != "mjNWARNING")
_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS


class NotFast(Exception):
    """Raised by :func:`plan_fast` with the reason a run cannot take the fast path."""


class NonFinite(FloatingPointError):
    """A control or signal the policy emitted is NaN or infinite."""


def check_finite(what: str, x: np.ndarray, t: np.ndarray) -> None:
    """Raises :class:`NonFinite` naming the first sample of x (N, c) that is not finite:
    ``t = 0.1 s (step 50): control [nan] non-finite``; t (N,) the sample times (s).

    Controls are checked before the dead-zone: deadzone(NaN) is 0 V, so a NaN control
    would play as a finite input and pass every check on the outputs."""
    x = np.asarray(x, dtype=float).reshape(len(x), -1)
    bad = ~np.isfinite(x)
    if np.any(bad):
        k = int(np.flatnonzero(np.any(bad, axis=1))[0])
        raise NonFinite(f"t = {float(t[k]):.6g} s (step {k}): {what} {x[k].tolist()} non-finite")


def check_outputs(y: np.ndarray, final: np.ndarray, limit: float) -> None:
    """Raises FloatingPointError for a non-finite or runaway output: y (N, n) of the
    samples, ``final`` (n,) after the last step, ``limit`` the largest |y| accepted."""
    bad = ~np.isfinite(y) | (np.abs(y) > limit)
    if np.any(bad):
        k = int(np.flatnonzero(np.any(bad, axis=1))[0])
        raise FloatingPointError(f"output {y[k].tolist()} at step {k}")
    if not np.all(np.isfinite(final)):
        raise FloatingPointError(f"output {final.tolist()} at the end of the trial")


def _unwrap(env):
    """Returns (dm_control environment, dead-zone wrapper or None, watching wrappers)."""
    dz, watchers = None, []
    while not isinstance(env, control.Environment):
        kind = type(env)
        if isinstance(env, DeadZoneWrapper) and dz is None:
            dz, env = env, env.unwrapped
        elif all(callable(getattr(kind, a, None)) for a in ("watch_steps", "after_step")) and hasattr(
            kind, "wrapped"
        ):
            watchers.append(env)
            env = env.wrapped
        else:
            raise NotFast(f"the environment is wrapped in {kind.__name__}, which the fast path does not know")
    return env, dz, watchers


def _floats(value) -> list[float]:
    return [float(value)] if np.ndim(value) == 0 else np.asarray(value, dtype=float).ravel().tolist()


def _entry_reader(physics, name: str):
    """Returns a callable giving the observation entry ``name`` as floats: the physics
    method of that name (the plants build ``state_observation()`` from them), else
    ``state_observation()[name]``."""
    method = getattr(physics, name, None)
    if callable(method):
        return lambda: _floats(method())
    return lambda: _floats(physics.state_observation()[name])


def make_reader(physics, names: tuple[str, ...]):
    """Returns ``read(s) -> (y, ẏ, entries)`` for ``s`` the sensordata as a float list: the
    true outputs (n,), their rates (n,) and the observation entries ``names``, as float
    lists (see the module docstring for where each comes from). Call it with the physics
    at the state the values belong to."""
    custom = getattr(physics, "sample_reader", None)
    if callable(custom):
        read = custom(names)
        if read is not None:
            return read
    entries = tuple(_entry_reader(physics, n) for n in names)
    kind = type(physics)
    if kind.outputs is TrackingPhysics.outputs and kind.output_rates is TrackingPhysics.output_rates:
        out = physics.sensor_index(kind.OUTPUT_SENSORS).tolist()
        rate = physics.sensor_index(kind.RATE_SENSORS).tolist()
        if len(out) == 1:
            (o,), (r,) = out, rate
            if not entries:
                return lambda s: ([s[o]], [s[r]], ())
            return lambda s: ([s[o]], [s[r]], tuple(f() for f in entries))
        return lambda s: ([s[a] for a in out], [s[a] for a in rate], tuple(f() for f in entries))
    return lambda s: (
        _floats(physics.outputs()),
        _floats(physics.output_rates()),
        tuple(f() for f in entries),
    )


class FastTrials:
    """Runs the trials of one policy on one environment (see the module docstring); made by
    :func:`plan_fast`. :meth:`trial` runs the next one."""

    def __init__(
        self, outer, env, dz, watchers, policy: ILCPolicy, horizon: int, recorder, limit: float, rollout=None
    ):
        physics = env.physics
        task: TrackingTask = env.task
        self._outer, self._watchers, self._policy = outer, tuple(watchers), policy
        self._n, self._limit, self._recorder = horizon, limit, recorder
        self._task, self._physics = task, physics
        self._model, self._data = physics.model.ptr, physics.data.ptr
        m = self._model
        self._n_sub = round(float(env.control_timestep()) / m.opt.timestep)
        grid = task.sample_grid(physics)
        ref = grid.reference[:horizon]
        self._y_d = np.array(ref[:, 0])  # (N, n) y_d
        self._yd_dot = np.array(ref[:, 1])
        self._ref_rows = tuple(np.ascontiguousarray(ref[:, j]).tolist() for j in range(3))
        self._load_disturbances(grid)
        # trial-varying conditions: each trial's disturbance tables and noise, read after its reset
        self._conditioned = task.conditioned
        self._noise: tuple[np.ndarray | None, np.ndarray | None] = (None, None)
        self._dz_spec = None if dz is None else dz.deadzone_spec
        self._dz_channels: tuple[int, ...] = ()
        if dz is not None:
            ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in dz.deadzone_spec.actuators]
            self._dz_channels = tuple(int(i) for i in ids)
        self._read = make_reader(physics, tuple(policy.observes))
        self._quantise = task.quantise_sample if task.quantised else None
        kind = type(physics)
        self._generic = (
            kind.outputs is TrackingPhysics.outputs and kind.output_rates is TrackingPhysics.output_rates
        )
        self._out_adr = self._rate_adr = None
        if self._generic:
            self._out_adr = physics.sensor_index(kind.OUTPUT_SENSORS)
            self._rate_adr = physics.sensor_index(kind.RATE_SENSORS)
        # what plays a rollout trial (``rollout(...)`` as mujoco.rollout.Rollout's): given by a
        # batch of runs (ilc_mj.run.batch), else made at the first rollout trial
        self._rollout = rollout
        self._buffers: tuple[np.ndarray, ...] = ()

    def _load_disturbances(self, grid) -> None:
        """Takes the input and force disturbance tables of ``grid`` (a SampleGrid)."""
        horizon = self._n
        # per actuator, the input disturbances added to its ctrl (in task order), as floats
        adds: dict[int, list[list[float]]] = {}
        for act, table in grid.inputs:
            adds.setdefault(int(act), []).append(table[:horizon].tolist())
        self._inputs_vec = grid.inputs
        self._adds = tuple((a, tuple(tables)) for a, tables in adds.items())
        self._forces = tuple((int(b), table[:horizon].tolist()) for b, table in grid.forces)
        self._forces_vec = grid.forces

    # --- one trial ------------------------------------------------------------------------
    def trial(self) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], str]:
        """Runs the next trial; returns (rows y_d, y, e, u, t, the signals, the loop that
        ran: ``rollout`` or ``lean``), as :func:`ilc_mj.run.runner.run_trials` records them.
        Raises dm_control's PhysicsError or FloatingPointError when the trial diverges."""
        self._outer.reset()  # the wrappers see the trial start, the physics is at t_0
        if self._conditioned:  # the reset drew this trial's conditions
            self._load_disturbances(self._task.sample_grid(self._physics))
            self._noise = self._task.trial_noise()
        watching = tuple(w for w in self._watchers if w.watch_steps())
        policy = self._policy
        policy.begin_trial()
        # a watcher that takes a rollout's states (after_rollout) leaves the trial in the rollout
        stepping = [w for w in watching if not callable(getattr(w, "after_rollout", None))]
        planned = policy.planned_input() if self._generic and not stepping else None
        if planned is not None:
            y, t, sensors = self._rollout_trial(np.asarray(planned, dtype=float))
            after = self._buffers[2][0, self._n_sub - 1 :: self._n_sub]  # the state after each step
            for w in watching:
                w.after_rollout(self._model, after, _FULL)
            loop = "rollout"
        else:
            y, t, sensors = self._lean_trial(watching)
            loop = "lean"
        record = policy.trial_record()
        rows = {"y_d": self._y_d.copy(), "y": y, "e": self._y_d - y, "u": np.array(record["u"]), "t": t}
        signals = {name: np.array(record[name]) for name in policy.signal_names()}
        if self._recorder is not None:
            for name, value in zip(self._recorder.names, self._recorder.take(sensors), strict=True):
                signals[name] = np.asarray(value, dtype=float).reshape(self._n, -1)
        return rows, signals, loop

    def _check_warnings(self) -> None:
        counts = self._data.warning.number
        if np.any(counts > 0):  # reset() cleared them: every one is this trial's
            names = ", ".join(n for n, c in zip(_WARNINGS, counts.tolist(), strict=False) if c > 0)
            raise control.PhysicsError(f"Physics state is invalid. Warning(s) raised: {names}")

    def _final_output(self) -> np.ndarray:
        y, _, _ = self._read(self._data.sensordata.tolist())
        return np.array(self._quantise(y) if self._quantise else y, dtype=float)

    def _lean_trial(self, watching) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        m, d, n, n_sub = self._model, self._data, self._n, self._n_sub
        step, step1, step2 = mujoco.mj_step, mujoco.mj_step1, mujoco.mj_step2
        # ctrl and xfrc_applied written a float at a time through memoryviews of MjData's
        # buffers: the same doubles numpy's slice assignment writes, in a third of its time
        sensordata, ctrl, xfrc = (
            d.sensordata,
            memoryview(d.ctrl),
            memoryview(d.xfrc_applied).cast("B").cast("d"),
        )
        read, quantise, act = self._read, self._quantise, self._policy.step_arrays
        yd_rows, rate_rows, accel_rows = self._ref_rows
        adds = self._adds
        forces = tuple((6 * body, table) for body, table in self._forces)  # xfrc_applied's flat offsets
        dz, channels = self._dz_spec, self._dz_channels
        shaped = dz is not None or bool(adds)
        b_r, b_l, m_r, m_l = (dz.b_r, dz.b_l, dz.m_r, dz.m_l) if dz is not None else (0.0, 0.0, 1.0, 1.0)
        single = self._y_d.shape[1] == 1
        noise, noise_rate = (None if a is None else a[:n].tolist() for a in self._noise)
        one_actuator = m.nu == 1
        keep_sensors = self._recorder is not None
        y_rows: list = [None] * n
        t_rows: list = [None] * n
        s_rows: list = [None] * n if keep_sensors else []
        last = self._task.spec.horizon_steps - 1  # where dm_control's episode ends
        # The loop keeps a few small lists per step alive in the rows: the cyclic garbage
        # collector would traverse them again and again (5–10 % of the loop); it has
        # nothing to find in them, so it waits until the trial is over.
        collecting = gc.isenabled()
        gc.disable()
        try:
            for k in range(n):
                s = sensordata.tolist()
                y, y_dot, extra = read(s)
                if quantise is not None:
                    y = quantise(y)
                y_d, yd_dot = yd_rows[k], rate_rows[k]
                seen, seen_rate = y, y_dot
                if noise is not None:  # what the law sees, y + n (the rows keep y)
                    seen = [a + b for a, b in zip(y, noise[k], strict=True)]
                if noise_rate is not None:
                    seen_rate = [a + b for a, b in zip(y_dot, noise_rate[k], strict=True)]
                if single:  # e = y_d − y, ė = ẏ_d − ẏ (ilc_mj.env.tracking's convention)
                    e, e_dot = [y_d[0] - seen[0]], [yd_dot[0] - seen_rate[0]]
                else:
                    e = list(map(sub, y_d, seen))
                    e_dot = list(map(sub, yd_dot, seen_rate))
                t = d.time
                u = act(k, t, e, e_dot, yd_dot, accel_rows[k], extra)
                if shaped:  # a copy: u is the policy's record of its action
                    u = u.copy()
                    for c in channels:
                        u[c] = deadzone(u[c], b_r, b_l, m_r, m_l)
                    for a, tables in adds:
                        for table in tables:
                            u[a] = u[a] + table[k]
                if one_actuator:
                    ctrl[0] = u[0]
                else:
                    for i, v in enumerate(u):
                        ctrl[i] = v
                for at, table in forces:  # the force (N) on the body, its torque stays 0
                    xfrc[at], xfrc[at + 1], xfrc[at + 2] = table[k]
                step2(m, d)
                if n_sub > 1:
                    step(m, d, n_sub - 1)
                step1(m, d)
                y_rows[k] = y
                t_rows[k] = t
                if keep_sensors:
                    s_rows[k] = s
                for w in watching:
                    w.after_step(k == last)
        except (ValueError, ArithmeticError):
            self._check_warnings()  # a policy that failed on a state MuJoCo flagged
            raise
        finally:
            if collecting:
                gc.enable()
        t_axis = np.array(t_rows, dtype=float)
        # the policy's own controls first: a NaN one is the cause of what MuJoCo flags next
        check_finite("control", self._policy.trial_record()["u"], t_axis)
        self._check_warnings()
        y = stack_rows(y_rows, n)
        check_outputs(y, self._final_output(), self._limit)
        return y, t_axis, (stack_rows(s_rows, n) if keep_sensors else None)

    def _rollout_buffers(self, ncontrol: int) -> tuple[np.ndarray, ...]:
        m, steps = self._model, self._n * self._n_sub
        if not self._buffers or self._buffers[0].shape[2] != ncontrol:
            nstate = mujoco.mj_stateSize(m, _FULL)
            self._buffers = (
                np.zeros((1, steps, ncontrol)),
                np.empty((1, nstate)),
                np.empty((1, steps, nstate)),
                np.empty((1, steps, m.nsensordata)),
            )
        return self._buffers

    def _rollout_trial(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Plays the planned input u (N, nu), clipped, in one rollout."""
        m, d, n, n_sub = self._model, self._data, self._n, self._n_sub
        policy, task = self._policy, self._task
        v = np.array(u)
        dz = self._dz_spec
        for c in self._dz_channels:
            v[:, c] = deadzone(v[:, c], dz.b_r, dz.b_l, dz.m_r, dz.m_l)
        for act, table in self._inputs_vec:  # in task order, as before_step adds them
            v[:, act] += table[:n]
        spec = mujoco.mjtState.mjSTATE_CTRL
        if self._forces_vec:
            spec = spec | mujoco.mjtState.mjSTATE_XFRC_APPLIED
        control_in, state0, states, sensors = self._rollout_buffers(mujoco.mj_stateSize(m, spec))
        control_in[0, :, : m.nu] = np.repeat(v, n_sub, axis=0)
        if self._forces_vec:  # [ctrl | xfrc_applied (nbody, 6)], mj_getState's order
            xfrc = control_in[0, :, m.nu :].reshape(n * n_sub, m.nbody, 6)
            xfrc[:] = 0.0
            for body, table in self._forces_vec:
                xfrc[:, body, :3] = np.repeat(table[:n], n_sub, axis=0)
        mujoco.mj_getState(m, d, state0[0], _FULL)
        if self._rollout is None:
            self._rollout = mj_rollout.Rollout(nthread=0)  # this thread: trials are sequential
        self._rollout.rollout(
            [m], [d], state0, control_in, control_spec=int(spec), skip_checks=True,
            nstep=n * n_sub, state=states, sensordata=sensors,
        )  # fmt: skip
        # d is now at t_N with the sensors of the state before: dm_control's last mj_step1
        mujoco.mj_step1(m, d)
        t = np.concatenate([state0[0, :1], states[0, n_sub - 1 : n * n_sub - 1 : n_sub, 0]])
        check_finite("control", u, t)  # the planned input, before the dead-zone played it
        self._check_warnings()
        at = sensors[0, ::n_sub]  # (N, nsensordata): the sensors of the state at t_k
        y = task.quantise(at[:, self._out_adr])
        y_dot = at[:, self._rate_adr]
        check_outputs(y, self._final_output(), self._limit)
        noise, noise_rate = self._noise  # the law learns from y + n, ẏ + ṅ; the rows keep y
        seen = y if noise is None else y + noise[:n]
        seen_rate = y_dot if noise_rate is None else y_dot + noise_rate[:n]
        policy.record_trial(u, self._y_d - seen, self._yd_dot - seen_rate)
        return y, t, at


def plan_fast(
    env, policy, horizon: int, recorder=None, divergence_limit: float = 1e6, rollout=None
) -> FastTrials:
    """Returns the fast path's runner of ``policy`` on ``env``, or raises :class:`NotFast`
    saying why the run must take the dm_control path. ``rollout``: what plays its rollout
    trials (an object with mujoco.rollout.Rollout's ``rollout`` method; default a
    single-threaded Rollout)."""
    if not isinstance(policy, ILCPolicy):
        raise NotFast(f"the policy {type(policy).__name__} is not an ILCPolicy")
    base, dz, watchers = _unwrap(env)
    if not isinstance(base.task, TrackingTask):
        raise NotFast(f"the task {type(base.task).__name__} is not a TrackingTask")
    if not getattr(base.physics, "legacy_step", False):
        raise NotFast("the environment does not use dm_control's legacy step")
    if policy.horizon != horizon or horizon > base.task.spec.horizon_steps:
        raise NotFast(
            f"the policy's horizon {policy.horizon}, the run's {horizon} and the task's "
            f"{base.task.spec.horizon_steps} steps do not agree"
        )
    kind = type(policy)
    if kind.planned_input is ILCPolicy.planned_input and kind.act_arrays is ILCPolicy.act_arrays:
        raise NotFast(f"{kind.__name__} has no array-level step (act_arrays)")
    if recorder is not None and not callable(getattr(recorder, "take", None)):
        raise NotFast(
            f"the recorder {type(recorder).__name__} cannot pick its signals from sensordata (take)"
        )
    if policy.n_actions != base.physics.model.nu:
        raise NotFast(
            f"{kind.__name__} drives {policy.n_actions} actuators, the model has {base.physics.model.nu}"
        )
    return FastTrials(env, base, dz, watchers, policy, horizon, recorder, divergence_limit, rollout)
