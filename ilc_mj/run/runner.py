"""Run K trials of one policy on one environment, identically reset before each.

:func:`run_trials` works with any dm_control environment and any policy
(``policy(time_step) -> action``): it records the action of every step, and y_d, y, e
when the observation has them (keys ``reference``, ``output``, ``error`` by default), the
policy's signals (``signal_names()`` / ``last_signals``) and those of a ``recorder``
(:class:`~ilc_mj.env.recorders.SensorRecorder`: sensors the plant declares), all in
``run.signals``.
A policy with ``end_trial()`` (every :class:`~ilc_mj.control.policies.base.ILCPolicy`) learns
from the finished trial before the next reset. A policy with ``next_trial_kind()`` may ask
for ``"probe"`` trials, extra experiments its update needs (the model-free gradient's):
they run between iterations, are not counted as iterations and are kept apart
(``run.trial_kinds``, ``run.probes``); ``theory()``, where the policy has it, is saved as
``run.theory``.

Two paths (``path=``): ``"dm_control"`` steps the environment (``env.step`` per control
step, the reference); ``"fast"`` runs the same trials without TimeStep or observation dicts
(:mod:`ilc_mj.run.fast`: one ``mujoco.rollout`` call per trial for a feed-forward law, a
lean loop for a feedback law), bitwise the same; ``"auto"`` (the default) takes the fast
path where it applies (an :class:`~ilc_mj.control.policies.base.ILCPolicy` on a tracking
environment) and the dm_control path otherwise. ``run.trial_path`` says which ran.

Failure handling: a non-finite control (checked before the dead-zone, which maps NaN to
0 V) or policy signal, a MuJoCo warning (dm_control's ``PhysicsError``), a non-finite
observation or an output beyond ``divergence_limit`` ends the run with status
``"diverged"`` (``diverged at trial 2, t = 0.1 s (step 50): control [nan] non-finite``);
Ctrl-C ends it with status ``"interrupted"``. Either way the finished trials are kept, and
nothing divergent is recorded as numbers.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from dm_control.rl import control

from ilc_mj.control.registry import make_policy
from ilc_mj.env import make
from ilc_mj.env.conditions import describe as describe_conditions
from ilc_mj.env.recorders import make_recorder
from ilc_mj.env.tracking import TRUE_ERROR, TRUE_OUTPUT
from ilc_mj.errors import ConfigError, IlcError
from ilc_mj.run import metrics
from ilc_mj.run.fast import PATHS, NonFinite, NotFast, check_finite, check_outputs, plan_fast
from ilc_mj.run.results import Run, provenance

#: the kinds of trial a policy may ask for (``next_trial_kind()``): an iteration, or an
#: extra experiment its next update needs
TRIAL_KINDS = ("learn", "probe")
#: the most probe trials in a row before the run stops (a policy that never learns)
MAX_PROBES = 8
#: the signal of a run under measurement noise: the noise n the law saw on y (K, N, n_outputs)
MEASUREMENT_NOISE = "measurement_noise"


def _as_vector(x) -> np.ndarray:
    return np.atleast_1d(np.asarray(x, dtype=float)).ravel()


def _finite(action) -> bool:
    """Whether every entry of one step's action is finite (on a float list: under 1 µs,
    against about 5 µs for np.all(np.isfinite(...)) on one entry)."""
    values = action.ravel().tolist() if isinstance(action, np.ndarray) else np.ravel(action).tolist()
    return all(map(math.isfinite, values))


def _trial(
    env,
    policy,
    horizon: int,
    keys: tuple[str, str, str],
    limit: float,
    policy_signals: tuple[str, ...],
    recorder=None,
):
    ref_key, out_key, err_key = keys
    time_step = env.reset()
    obs = time_step.observation
    if (out_key, err_key) == ("output", "error") and TRUE_OUTPUT in obs:
        out_key, err_key = TRUE_OUTPUT, TRUE_ERROR  # measurement noise: record what the plant did
    has_out, has_ref, has_err = out_key in obs, ref_key in obs, err_key in obs
    rows: dict[str, list] = {"y_d": [], "y": [], "e": [], "u": [], "t": []}
    signals: dict[str, list] = {name: [] for name in policy_signals}
    recorded = [signals.setdefault(name, []) for name in recorder.names] if recorder is not None else []
    dt = env.control_timestep()
    # The per-step loop only collects references to the observation's arrays (fresh
    # every step); conversion and the divergence check happen once per trial.
    for k in range(horizon):
        if time_step.last():
            raise RuntimeError(f"the environment ended its episode after {k} of {horizon} steps")
        obs = time_step.observation
        if has_out:
            rows["y"].append(obs[out_key])
            if has_ref:
                rows["y_d"].append(obs[ref_key])
            if has_err:
                rows["e"].append(obs[err_key])
        rows["t"].append(obs["time"][0] if "time" in obs else k * dt)
        if recorded:  # the state the policy sees at t_k
            for column, value in zip(recorded, recorder.sample(), strict=True):
                column.append(value)
        action = policy(time_step)
        rows["u"].append(action)
        if not _finite(action):  # before env.step: the dead-zone maps NaN to 0 V
            check_finite("control", np.asarray(rows["u"], dtype=float), np.asarray(rows["t"], dtype=float))
        if policy_signals:
            last = policy.last_signals
            for name in policy_signals:
                signals[name].append(last[name])
        time_step = env.step(action)
    out = {key: np.asarray(v, dtype=float).reshape(len(v), -1) for key, v in rows.items() if key != "t" and v}
    out["t"] = np.asarray(rows["t"], dtype=float)
    if has_out:
        y = out["y"]
        check_outputs(y, _as_vector(time_step.observation[out_key]), limit)
        if not has_ref:
            out["y_d"] = np.zeros_like(y)
        if not has_err:
            out["e"] = out["y_d"] - y
    return out, {k: np.asarray(v, dtype=float).reshape(len(v), -1) for k, v in signals.items()}


def _trial_path(fast: bool, loops: list[str]) -> str:
    """Returns ``Run.trial_path``: ``dm_control``, or ``fast:`` and the loops that ran."""
    if not fast:
        return "dm_control"
    return "fast:" + "+".join(sorted(set(loops))) if loops else "fast"


def run_trials(
    env,
    policy,
    iterations: int,
    *,
    horizon: int | None = None,
    task: str = "",
    controller: str = "",
    law: str = "",
    tolerance: float | None = None,
    outputs: tuple[str, ...] = (),
    actuators: tuple[str, ...] = (),
    angular: tuple[bool, ...] = (),
    keys: tuple[str, str, str] = ("reference", "output", "error"),
    divergence_limit: float = 1e6,
    on_trial: Callable[[Run], None] | None = None,
    recorder=None,
    path: str = "auto",
    rollout=None,
    stop_diverging: bool = False,
) -> Run:
    """Runs ``iterations`` trials and returns the :class:`Run`.

    ``horizon`` (control steps per trial) defaults to the policy's. ``on_trial`` is
    called with the run so far after every finished trial (progress, live tables).
    ``recorder`` (``names``, ``sample()``) adds its signals to the policy's. ``path``:
    ``"auto"``, ``"fast"`` (an IlcError when the fast path does not apply, saying why) or
    ``"dm_control"`` (the module docstring). ``rollout``: what plays the fast path's
    rollout trials (:func:`ilc_mj.run.fast.plan_fast`; a batch of runs gives its own).

    A learning policy (``learning``, default True, and ``end_trial``) whose max |e| grows
    (:func:`ilc_mj.run.metrics.diverging`) ends with status ``"diverging"``; with
    ``stop_diverging`` the run stops at the first trial after which it is.
    """
    if isinstance(iterations, bool) or not isinstance(iterations, numbers.Integral) or iterations < 1:
        raise IlcError(f"{task or 'run'}: iterations must be an integer >= 1, got {iterations!r}")
    iterations = int(iterations)
    if horizon is None:
        horizon = getattr(policy, "horizon", None)
        if horizon is None:
            raise ValueError("run_trials: give horizon= for a policy without one")
    policy_signals = tuple(getattr(policy, "signal_names", lambda: ())())
    extra = tuple(recorder.names) if recorder is not None else ()
    clash = sorted(set(policy_signals) & set(extra))
    if clash:
        raise ValueError(f"run_trials: the policy and the recorder both record {', '.join(clash)}")
    # trial-varying conditions (ilc_mj.env.conditions): the task draws each trial's from its
    # number, chosen here before the reset; a probe trial draws its own (after trial i)
    conditions = getattr(env, "task", None)
    if not getattr(conditions, "conditioned", False):
        conditions = None
    noise_signal = conditions is not None and conditions.spec.conditions.has_noise
    if noise_signal:
        extra += (MEASUREMENT_NOISE,)
    signal_names = policy_signals + extra
    if path not in PATHS:
        raise IlcError(f"path {path!r}: expected one of {', '.join(PATHS)}")
    fast = None
    if path != "dm_control":
        try:
            if keys != ("reference", "output", "error"):
                raise NotFast(f"observation keys {keys} are not the tracking task's")
            fast = plan_fast(env, policy, horizon, recorder, divergence_limit, rollout)
        except NotFast as why:
            if path == "fast":
                raise IlcError(f"{task or 'run'}: the fast path does not apply: {why}") from None
    loops: list[str] = []
    per_trial: list[dict[str, np.ndarray]] = []
    per_signal: list[dict[str, np.ndarray]] = []
    kinds: list[str] = []
    probe_rows: list[dict[str, np.ndarray]] = []
    status, message = "complete", ""
    start = time.perf_counter()
    t_axis = np.arange(horizon) * env.control_timestep()
    # is the learning diverging? max |e| (channel,) and input saturation, per iteration
    learns = bool(getattr(policy, "learning", True)) and callable(getattr(policy, "end_trial", None))
    lower, upper = env.action_spec().minimum, env.action_spec().maximum
    trend: tuple[list, list] = ([], [])

    def why_diverging() -> metrics.Diverging | None:
        if not (learns and trend[0]):
            return None
        return metrics.diverging(np.array(trend[0]), tolerance, np.array(trend[1]))

    def build() -> Run:
        def stack(key, width):
            if per_trial and key in per_trial[0]:
                return np.stack([r[key] for r in per_trial])
            return np.zeros((len(per_trial), horizon, width))

        n_out = len(outputs)
        n_act = int(np.prod(env.action_spec().shape))
        return Run(
            task=task,
            controller=controller,
            law=law,
            dt=float(env.control_timestep()),
            outputs=outputs,
            actuators=actuators,
            angular=angular,
            tolerance=tolerance,
            t=np.asarray(per_trial[0]["t"]) if per_trial else t_axis,
            y_d=stack("y_d", n_out),
            y=stack("y", n_out),
            e=stack("e", n_out),
            u=stack("u", n_act),
            signals={
                k: np.stack([s[k] for s in per_signal]) if per_signal else np.zeros((0, horizon, 1))
                for k in signal_names
            },
            status=status,
            message=message,
            requested_iterations=iterations,
            wall_time=time.perf_counter() - start,
            trial_path=_trial_path(fast is not None, loops),
            trial_kinds=tuple(kinds),
            probes={k: np.stack([r[k] for r in probe_rows]) for k in ("y", "e", "u")} if probe_rows else {},
            theory=dict(getattr(policy, "theory", dict)()),
            conditions=describe_conditions(conditions.spec.conditions) if conditions is not None else {},
        )

    # A policy may ask for probe trials between iterations (next_trial_kind() == "probe"):
    # extra experiments its update needs, run here and kept apart from the iterations.
    next_kind = getattr(policy, "next_trial_kind", lambda: "learn")
    i, probes_in_a_row = 0, 0  # i: learning trials done
    while i < iterations:
        kind = next_kind()
        if kind not in TRIAL_KINDS:
            raise IlcError(f"{type(policy).__name__}: trial kind {kind!r} (known: {', '.join(TRIAL_KINDS)})")
        probes_in_a_row = probes_in_a_row + 1 if kind == "probe" else 0
        if probes_in_a_row > MAX_PROBES:
            raise IlcError(f"{type(policy).__name__}: more than {MAX_PROBES} probe trials in a row")
        label = f"trial {i + 1}" if kind == "learn" else f"probe trial after trial {i}"
        if conditions is not None:
            conditions.set_trial(i + 1 if kind == "learn" else i, probes_in_a_row)
        try:
            if fast is None:
                rows, signals = _trial(env, policy, horizon, keys, divergence_limit, policy_signals, recorder)
            else:
                rows, signals, loop = fast.trial()
                loops.append(loop)
            if noise_signal:  # the noise the law saw on y (the recorded y and e are without it)
                signals[MEASUREMENT_NOISE] = conditions.trial_noise()[0][:horizon]
            for name, values in signals.items():  # nothing non-finite is kept
                check_finite(f"signal {name}", values, rows["t"])
        except (control.PhysicsError, FloatingPointError) as err:
            status = "diverged"
            message = f"diverged at {label}{', ' if isinstance(err, NonFinite) else ': '}{err}"
            break
        except KeyboardInterrupt:
            status, message = "interrupted", f"interrupted during {label}"
            break
        finally:
            if conditions is not None:  # the nominal plant between trials, bitwise
                conditions.restore_nominal()
        kinds.append(kind)
        if kind == "probe":
            probe_rows.append(rows)
        else:
            i += 1
            per_trial.append(rows)
            per_signal.append(signals)
            if learns and "e" in rows:
                trend[0].append(np.max(np.abs(rows["e"]), axis=0))
                trend[1].append(metrics.saturated(rows["u"][None], lower, upper)[0])
        end_trial = getattr(policy, "end_trial", None)
        if end_trial is not None and i < iterations:
            end_trial()
        if on_trial is not None and kind == "learn":
            on_trial(build())
        if stop_diverging and kind == "learn" and i < iterations and (why := why_diverging()) is not None:
            status = "diverging"
            message = f"{diverging_message(why, np.array(trend[0]), outputs, angular)}; stopped after {label}"
            break
    if status == "complete" and (why := why_diverging()) is not None:
        status, message = "diverging", diverging_message(why, np.array(trend[0]), outputs, angular)
    return build()


def diverging_message(
    why: metrics.Diverging, max_error: np.ndarray, outputs: tuple[str, ...], angular: tuple[bool, ...]
) -> str:
    """Returns the ``"diverging"`` run's message: which rule, channel and values (max_error
    (trial, channel) in output units; shown in degrees for angles)."""
    c = why.channel
    deg = c < len(angular) and angular[c]
    scale, unit = (180.0 / np.pi, "°") if deg else (1.0, " m")
    name = outputs[c] if c < len(outputs) else f"output {c}"
    a, b = (max_error[why.first - 1, c] * scale, max_error[why.last - 1, c] * scale)
    if why.rule == "growth":
        return (
            f"max |e| of {name} grew from {a:.3g}{unit} in trial 1 to {b:.3g}{unit} in "
            f"trial {why.last} (above {metrics.GROWTH_FACTOR:g} × trial 1's in the last "
            f"{metrics.GROWTH_TRIALS} trials)"
        )
    return (
        f"max |e| of {name} rose in each of trials {why.first + 1}–{why.last} "
        f"({a:.3g}{unit} → {b:.3g}{unit}) with the input at its limit"
    )


def configured_controller(spec, controller: str):
    """Returns the task's ``ControllerSpec`` named ``controller``; an unknown name is a
    ConfigError naming the task file and the configured controllers."""
    if controller not in spec.controllers:
        known = ", ".join(spec.controllers) or "none"
        close = difflib.get_close_matches(str(controller), list(spec.controllers), n=3)
        hint = f"; closest: {', '.join(close)}" if close else ""
        raise ConfigError(
            spec.source, "controllers", f"no controller {controller!r} (configured: {known}{hint})"
        )
    return spec.controllers[controller]


def run_controller(
    spec,
    controller: str,
    iterations: int | None = None,
    on_trial: Callable[[Run], None] | None = None,
    env=None,
    path: str = "auto",
    plant_change: Callable | None = None,
    rollout=None,
    stop_diverging: bool = False,
    overrides: dict[str, Any] | None = None,
) -> Run:
    """Runs the task's configured controller ``controller`` (a ``[controllers.*]`` name),
    recording the sensors the task's plant declares (:func:`ilc_mj.env.recorders.make_recorder`);
    ``path``, ``rollout`` and ``stop_diverging`` as in :func:`run_trials`. ``overrides``:
    the task keys and gains ``spec`` was loaded with (``load_task(name, **overrides)``),
    recorded in ``run.provenance`` (:func:`ilc_mj.run.results.provenance`).
    ``plant_change(env)``, called after the policy is made, changes the plant in a way the
    controller does not know (a sweep's model-uncertainty sample, :mod:`ilc_mj.bench.sweep`)."""
    ctrl = configured_controller(spec, controller)
    iterations = ctrl.iterations if iterations is None else iterations
    env = env if env is not None else make(spec)
    policy = make_policy(ctrl, env)
    if plant_change is not None:
        plant_change(env)
    gains, made = dataclasses.asdict(ctrl.gains), provenance(spec, controller, iterations, overrides)

    def labelled(run: Run) -> Run:  # the run so far (on_trial: a save after every trial) too
        run.gains, run.provenance = gains, made
        return run

    run = run_trials(
        env,
        policy,
        iterations,
        horizon=spec.horizon_steps,
        task=spec.name,
        controller=controller,
        law=ctrl.law,
        tolerance=ctrl.tolerance,
        outputs=spec.outputs,
        actuators=tuple(env.physics.named.data.ctrl.axes.row.names),
        angular=spec.angular,
        on_trial=None if on_trial is None else (lambda r: on_trial(labelled(r))),
        recorder=make_recorder(spec, env.physics),
        path=path,
        rollout=rollout,
        stop_diverging=stop_diverging,
    )
    return labelled(run)
