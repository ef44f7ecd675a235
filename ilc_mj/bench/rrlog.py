"""Rerun logging of runs: time series as columns, per-iteration metrics, a 3D scene, and a
blueprint a user can read on opening the recording.

Logging is optional: nothing in control depends on it. A recording is written headless
to an ``.rrd`` file by default (:class:`Recording` with a path); ``spawn=True`` or
``connect=ADDR`` stream it to a viewer instead. There are two kinds:

* the **overview** of a bench or compare (``recording.rrd``, :func:`write_overview`):
  one tab per task (a ``task [condition]`` under a condition set is its own), grouped
  plant > task, each a grid of views shared by the task's controllers;
* a **run's own recording** (``ilc-mj run --rrd``, :class:`LiveRun`; ``ilc-mj report DIR
  --run-recordings --run TASK/CONTROLLER``, :func:`write_recording`): one tab, trials 1, 2
  and the last, the controller's signals, the metrics per iteration. Written on demand,
  not by the bench: a recording per run cost the bench about 20 CPU s.

Timelines: ``sim_time`` (duration, s from the start of a trial; the blueprint opens on it)
and, in a run's recording, ``iteration`` (sequence, trials from 1). ``<u>`` is a unit
(``deg``, ``m``, ``V``, ``N``), one view each.

Entities of the overview, under the task's ``/<plant>/<task>`` (:func:`task_prefix`), each
one chunk (:class:`TaskLogger`):

``convergence/<u>``                   static 2D plot: every controller's max |e| per
                                      iteration (the largest over the unit's channels)
                                      on a log scale, a line and dots in its colour, the
                                      tolerances dashed, a legend naming the controllers
``tracking/<u>``                      the last trial's y of each controller (``pd``; ``x
                                      pd`` when a view holds several channels) and the
                                      reference (``reference``), dashed black, as columns
                                      of one entity, their style in the first row
``error/<u>``, ``input/<u>``          the last trial's e and ± every tolerance; u. A run
                                      that diverged or ended diverging is hidden there
                                      (``visible_series``; its legend entry shows it),
                                      not left out
``scene/trials``                      each controller's last trial, its bodies in its
                                      colour (the best run opaque, the others
                                      translucent) and its tip path, and the world geoms
                                      in their own: one temporal chunk, the style in its
                                      first row
``info``                              a TextDocument: the controllers' table and the
                                      command that writes a run's own recording

Entities of a run's recording, under ``/<task>/<controller>`` (:class:`RunLogger`):

``tracking|error|input/<u>/trials``   the shown trials (1, 2, last) of a finished run as
                                      columns of one entity, named ``trial k`` (``x trial
                                      k`` when a view holds several channels), the
                                      reference y_d (tracking) and ± the tolerance
                                      (error) included, their style in the first row; a
                                      live run logs ``…/reference``, ``…/tolerance`` and
                                      ``…/trial_<iii>``, one entity per trial
``signals/<name>/…``                  the controller's own signals, likewise
``metrics``                           max |e|, RMS e, max |u|, tolerance: a row per
                                      iteration (``iteration`` timeline)
``convergence/<u>``                   static 2D plot of max |e| and RMS e per iteration
                                      on a log scale (rerun plots have no log axis), so
                                      it shows whatever timeline is selected
``scene/trials``                      a finished run's shown trials, every geom posed
                                      in world coordinates on ``sim_time`` (one archetype
                                      per shape type) and each trial's tip path; earlier
                                      trials are translucent ghosts in their trial colour
                                      (a live run: ``scene/trial_<iii>/<shape>``)
``scene/world``                       the world body's geoms (static), every shape type
``info``                              a TextDocument: the run's summary

What a web viewer's load time grows with is the number of chunks (blueprint chunks
included: a view is two, a view property or a container one), whatever their size, so
each entity is sent as one chunk where it can be (values and style together, shape types
side by side), and the overview's tab is one grid with as few view properties as it can
do with (a hidden legend or an x range is one chunk per plot): a view per controller and
run (the old per-run tabs, 7 582 chunks for the 238 runs of a bench) loaded in 4 minutes
here at load 5–7, a view per task and unit (818 chunks) in about 30 s
(``benchmarks/view_recording.py``; README, "Viewing a recording").

Trial colours are the same in plots and scene (:data:`TRIAL_COLOURS`), and so are a task's
controller colours (:data:`CONTROLLER_COLOURS`). Series are sent with ``send_columns``
(never per step), decimated by an integer stride to about ``SERIES_RATE_HZ`` (between
``MIN_SAMPLES`` and ``MAX_SAMPLES`` per trial); the saved ``.npz`` keeps every sample and
the metrics come from it. The scene is sampled by :class:`SceneRecorder`, an environment
wrapper, at ``SCENE_RATE_HZ`` (at most ``MAX_FRAMES`` per trial) for the trials it keeps
(by default 1, 2 and the last); a recording keeps at most ``RECORDED_FRAMES`` of them per
trial.

Each tab's :class:`TaskView` (overview) or :class:`RunView` (a run's recording) is stored
in the recording as a property, so :func:`recording_blueprint` rebuilds the layout from
the file alone (``benchmarks/view_recording.py`` uses it to switch tabs).
"""

from __future__ import annotations

import json
import os
import weakref
from collections.abc import Collection, Iterable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from ilc_mj.env import make
from ilc_mj.run.results import Run, atomic_write, savez_fast

APPLICATION_ID = "ilc_mj"
# What a recording keeps (the .npz files keep every sample): sized so that the whole
# benchmark's recording opens in rerun's web viewer in seconds (benchmarks/view_recording.py).
SERIES_RATE_HZ = 15.0  # recorded samples per second of trial time (decimated)
MIN_SAMPLES = 200  # … but never fewer per trial (short trials keep more detail)
MAX_SAMPLES = 400  # … nor more (a plot of the 1600 px wide viewer is about 450 px wide)
SCENE_RATE_HZ = 25.0  # body poses per second of trial time, sampled (the .scene.npz)
MAX_FRAMES = 200  # … at most, per trial
RECORDED_FRAMES = 100  # body poses per trial in a finished run's recording, at most
#: MuJoCo geom group 3 and above hold collision-only geoms (Menagerie convention)
VISUAL_GROUPS = (0, 1, 2)

_GEOM_PLANE, _GEOM_SPHERE, _GEOM_CAPSULE, _GEOM_ELLIPSOID, _GEOM_CYLINDER, _GEOM_BOX = (
    int(mujoco.mjtGeom.mjGEOM_PLANE),
    int(mujoco.mjtGeom.mjGEOM_SPHERE),
    int(mujoco.mjtGeom.mjGEOM_CAPSULE),
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID),
    int(mujoco.mjtGeom.mjGEOM_CYLINDER),
    int(mujoco.mjtGeom.mjGEOM_BOX),
)


def entity_prefix(task: str, controller: str) -> str:
    """Returns the entity path of a run: ``/srv02_rigid/sine/pd``."""
    parts = [*task.split("/"), controller]
    return "/" + "/".join(rr.escape_entity_path_part(p) for p in parts)


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo quaternions are (w, x, y, z); rerun's are (x, y, z, w)."""
    wxyz = np.asarray(wxyz, dtype=float)
    return np.concatenate([wxyz[..., 1:], wxyz[..., :1]], axis=-1)


# --- scene: geometry and poses ---------------------------------------------------------------


@dataclass(frozen=True)
class SceneGeometry:
    """The visual geoms of a model, in their bodies' frames (m, MuJoCo quaternions).

    ``bodies`` are the names of the moving bodies (world excluded) whose poses the
    :class:`SceneRecorder` samples; ``geom_body`` indexes the model's bodies (0 = world).
    """

    body_names: tuple[str, ...]  # every model body, index = MuJoCo body id
    bodies: np.ndarray  # (nb,) ids of the moving bodies with visual geoms
    geom_names: tuple[str, ...]
    geom_body: np.ndarray  # (ng,) body id
    geom_type: np.ndarray  # (ng,) mjtGeom
    geom_size: np.ndarray  # (ng, 3) MuJoCo size parameters
    geom_pos: np.ndarray  # (ng, 3) in the body frame
    geom_quat: np.ndarray  # (ng, 4) wxyz, in the body frame
    geom_rgba: np.ndarray  # (ng, 4) in [0, 1]
    geom_aabb: np.ndarray  # (ng, 6) centre, half sizes in the geom frame

    @classmethod
    def from_model(cls, model) -> SceneGeometry:
        """Reads the visual geoms of an ``MjModel`` (or a dm_control model wrapper)."""
        model = getattr(model, "ptr", model)
        names = tuple(
            mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body_{b}" for b in range(model.nbody)
        )
        keep = [
            g
            for g in range(model.ngeom)
            if model.geom_group[g] in VISUAL_GROUPS
            and model.geom_type[g] != _GEOM_PLANE
            and model.geom_rgba[g, 3] > 0
        ]
        rgba = model.geom_rgba[keep].copy()
        for j, g in enumerate(keep):
            if model.geom_matid[g] >= 0:
                rgba[j] = model.mat_rgba[model.geom_matid[g]]
        geom_body = model.geom_bodyid[keep].astype(int)
        return cls(
            body_names=names,
            bodies=np.array(sorted({int(b) for b in geom_body if b != 0}), dtype=int),
            geom_names=tuple(
                mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom_{g}" for g in keep
            ),
            geom_body=geom_body,
            geom_type=model.geom_type[keep].astype(int),
            geom_size=model.geom_size[keep].copy(),
            geom_pos=model.geom_pos[keep].copy(),
            geom_quat=model.geom_quat[keep].copy(),
            geom_rgba=rgba,
            geom_aabb=model.geom_aabb[keep].copy(),
        )

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Returns the geometry as named arrays (for an ``.npz``)."""
        return {
            "body_names": np.array(self.body_names),
            "bodies": self.bodies,
            "geom_names": np.array(self.geom_names),
            "geom_body": self.geom_body,
            "geom_type": self.geom_type,
            "geom_size": self.geom_size,
            "geom_pos": self.geom_pos,
            "geom_quat": self.geom_quat,
            "geom_rgba": self.geom_rgba,
            "geom_aabb": self.geom_aabb,
        }

    @classmethod
    def from_arrays(cls, a: dict[str, np.ndarray]) -> SceneGeometry:
        """Inverse of :meth:`to_arrays`."""
        return cls(
            body_names=tuple(str(n) for n in a["body_names"]),
            bodies=np.asarray(a["bodies"], dtype=int),
            geom_names=tuple(str(n) for n in a["geom_names"]),
            geom_body=np.asarray(a["geom_body"], dtype=int),
            geom_type=np.asarray(a["geom_type"], dtype=int),
            geom_size=a["geom_size"],
            geom_pos=a["geom_pos"],
            geom_quat=a["geom_quat"],
            geom_rgba=a["geom_rgba"],
            geom_aabb=a["geom_aabb"],
        )


@dataclass
class TrialPoses:
    """Body poses of one trial, sampled every ``stride`` control steps.

    ``t`` (M,) s; ``xpos`` (M, nb, 3) m and ``xquat`` (M, nb, 4) wxyz, world frame, for the
    bodies ``SceneGeometry.bodies`` in that order.
    """

    t: np.ndarray
    xpos: np.ndarray
    xquat: np.ndarray


@dataclass
class Scene:
    """A run's geometry and the sampled poses of the trials that were kept."""

    geometry: SceneGeometry
    trials: dict[int, TrialPoses]

    def save(self, path: str | Path) -> Path:
        """Writes the scene as one compressed ``.npz``, atomically."""
        arrays = {f"geometry__{k}": v for k, v in self.geometry.to_arrays().items()}
        for i, poses in self.trials.items():
            arrays[f"t__{i}"] = poses.t
            arrays[f"xpos__{i}"] = poses.xpos.astype(np.float32)
            arrays[f"xquat__{i}"] = poses.xquat.astype(np.float32)
        path = Path(path)
        atomic_write(path, lambda f: savez_fast(f, **arrays))  # as a run's arrays are written
        return path

    @classmethod
    def load(cls, path: str | Path) -> Scene:
        """Reads a scene written by :meth:`save`."""
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files}
        geometry = SceneGeometry.from_arrays(
            {k.removeprefix("geometry__"): v for k, v in arrays.items() if k.startswith("geometry__")}
        )
        trials = {}
        for key in arrays:
            if key.startswith("t__"):
                i = int(key.removeprefix("t__"))
                trials[i] = TrialPoses(
                    arrays[key], arrays[f"xpos__{i}"].astype(float), arrays[f"xquat__{i}"].astype(float)
                )
        return cls(geometry, dict(sorted(trials.items())))


def scene_trials(iterations: int) -> tuple[int, ...]:
    """Returns the trials whose scene a bench run keeps: 1, 2 and the last."""
    return tuple(sorted({i for i in (1, 2, iterations) if 1 <= i <= iterations}))


@dataclass(frozen=True)
class _States:
    """Physics states (``mj_getState`` of ``spec``) of a trial's sampled steps, whose poses
    are not worked out yet (:meth:`SceneRecorder.after_rollout`)."""

    model: Any
    spec: Any
    rows: np.ndarray  # (M, nstate)


class SceneRecorder:
    """Wraps a dm_control environment and samples the body poses of chosen trials.

    A trial starts at each ``reset()``; poses are read from ``physics.data.xpos`` and
    ``xquat`` (up to date after dm_control's step) every ``stride`` control steps,
    starting with the reset state at t = 0. ``trials=None`` keeps every trial. Every
    other attribute is the wrapped environment's, so controllers see the same env.
    """

    def __init__(self, env, trials: Collection[int] | None = None, rate_hz: float = SCENE_RATE_HZ):
        self._env = env
        self.geometry = SceneGeometry.from_model(env.physics.model)
        self.keep = None if trials is None else frozenset(trials)
        dt = float(env.control_timestep())
        duration = env.task.spec.duration if hasattr(env, "task") else 0.0
        rate = min(rate_hz, MAX_FRAMES / duration) if duration > 0 else rate_hz
        self.stride = max(1, round(1.0 / (rate * dt)))
        self.trial = 0
        self._k = 0
        self._samples: list[tuple[float, np.ndarray, np.ndarray]] = []
        self._done: dict[int, TrialPoses | list] = {}  # a finished trial: its samples, stacked when asked
        # dm_control's final step of a trial (its episode ends there: not sampled)
        self._last = env.task.spec.horizon_steps - 1 if hasattr(env, "task") else -1
        self._scratch: tuple[Any, Any] | None = None  # (MjModel, MjData) for after_rollout

    def _recording(self) -> bool:
        return self.keep is None or self.trial in self.keep

    def _sample(self) -> None:
        data = self._env.physics.data
        ids = self.geometry.bodies
        self._samples.append((float(data.time), np.array(data.xpos[ids]), np.array(data.xquat[ids])))

    def _poses(self, samples: list) -> TrialPoses | None:
        """Stacks a trial's samples: (t, xpos, xquat) read after a step, or a rollout's
        states, whose poses are worked out only now (``mj_kinematics`` into a scratch
        ``MjData``): most trials of a live run are never shown."""
        rows = []
        for sample in samples:
            if not isinstance(sample, _States):
                rows.append(sample)
                continue
            if self._scratch is None or self._scratch[0] is not sample.model:
                self._scratch = (sample.model, mujoco.MjData(sample.model))
            data, ids = self._scratch[1], self.geometry.bodies
            for state in sample.rows:
                mujoco.mj_setState(sample.model, data, state, sample.spec)
                mujoco.mj_kinematics(sample.model, data)
                rows.append((float(data.time), np.array(data.xpos[ids]), np.array(data.xquat[ids])))
        if not rows:
            return None
        t, xpos, xquat = zip(*rows, strict=True)
        return TrialPoses(np.array(t), np.stack(xpos), np.stack(xquat))

    def _current(self) -> TrialPoses | None:
        return self._poses(self._samples)

    def _finished(self, trial: int) -> TrialPoses | None:
        done = self._done.get(trial)
        if isinstance(done, list):  # stacked once, when first asked for
            done = self._done[trial] = self._poses(done)
        return done

    def reset(self):
        if self._samples:
            self._done[self.trial] = self._samples
        self._samples = []
        self.trial += 1
        self._k = 0
        time_step = self._env.reset()
        if self._recording():
            self._sample()
        return time_step

    def step(self, action):
        time_step = self._env.step(action)
        self.after_step(time_step.last())
        return time_step

    @property
    def wrapped(self):
        """Returns the environment this recorder wraps."""
        return self._env

    def watch_steps(self) -> bool:
        """Returns whether this trial's poses are kept: the runner's fast path, which steps
        the physics itself, then calls :meth:`after_step` after every control step."""
        return self._recording()

    def after_step(self, last: bool) -> None:
        """Counts one control step (``last``: the trial's final one) and samples the poses
        every ``stride`` steps, as :meth:`step` does."""
        self._k += 1
        if self._recording() and self._k % self.stride == 0 and not last:
            self._sample()

    def after_rollout(self, model, states: np.ndarray, spec) -> None:
        """Samples a trial the runner's fast path played in one ``mujoco.rollout``:
        ``states`` (N, nstate) is the physics state (``mj_getState`` of ``spec``) after each
        control step. The states of the steps :meth:`after_step` would sample are kept;
        their poses (``mj_kinematics`` of the same states: the same numbers) are worked out
        when asked for, so the trial keeps the rollout instead of the per-step loop."""
        if not self._recording():
            self._k += states.shape[0]
            return
        rows = np.arange(self.stride - 1 - self._k % self.stride, states.shape[0], self.stride)
        rows = rows[self._k + rows != self._last]  # dm_control's final step: not sampled either
        self._samples.append(_States(model, spec, np.array(states[rows])))
        self._k += states.shape[0]

    def poses(self, trial: int) -> TrialPoses | None:
        """Returns the poses of ``trial`` if it was kept (the running trial included)."""
        return self._current() if trial == self.trial else self._finished(trial)

    def scene(self) -> Scene:
        """Returns the geometry and the poses of every kept trial so far."""
        trials = {i: self._finished(i) for i in list(self._done)}
        trials = {i: p for i, p in trials.items() if p is not None}
        current = self._current()
        if current is not None:
            trials[self.trial] = current
        return Scene(self.geometry, trials)

    def __getattr__(self, name):
        return getattr(self._env, name)


# --- units, names, colours -------------------------------------------------------------------

#: Unit of each actuator's command, by its MJCF name: the SRV02 voltage drive takes volts
#: (models/common/srv02_actuator.xml), a QDrone rotor a thrust in newtons
#: (models/common/qdrone_actuator.xml). MuJoCo models carry no units.
_INPUT_UNITS = (("voltage", "V"), ("rotor", "N"))


def input_units(actuators: Sequence[str]) -> list[str]:
    """Returns the unit of each actuator's command (``V``, ``N``; ``""`` if unknown)."""
    return [next((u for key, u in _INPUT_UNITS if key in a), "") for a in actuators]


def with_unit(label: str, unit: str) -> str:
    """``"max|e| x"`` + ``"m"`` -> ``"max|e| x [m]"``; no brackets without a unit."""
    return f"{label} [{unit}]" if unit else label


def _groups(units: Sequence[str]) -> list[tuple[str, list[int]]]:
    """Channels grouped by unit, in order of first appearance: [(unit, [channel, ...])]."""
    out: dict[str, list[int]] = {}
    for c, u in enumerate(units):
        out.setdefault(u, []).append(c)
    return list(out.items())


def _slug(unit: str) -> str:
    return rr.escape_entity_path_part(unit or "1")


#: Colours of the trials shown, first to last: the same in plots and in the 3D scene.
TRIAL_COLOURS = ((86, 156, 255), (64, 200, 120), (255, 150, 40), (230, 80, 200), (240, 220, 70))
#: Colours of the channels of a multi-channel plot (x, y, z, yaw …); trials fade in alpha.
CHANNEL_COLOURS = ((240, 90, 90), (80, 210, 110), (90, 150, 255), (230, 190, 60), (200, 120, 240))
# a mid grey: the wide band shows on the web viewer's light theme and the native dark one alike
# (a light grey one vanished on white: benchmarks/view_recording.py's screenshots)
REFERENCE_COLOUR = (128, 128, 128)
TOLERANCE_COLOUR = (170, 170, 170)
GHOST_ALPHA = 0.3  # opacity of the bodies of earlier trials in the 3D scene


def trial_colour(rank: int, shown: int) -> tuple[int, int, int]:
    """Colour of the ``rank``-th (0-based) of ``shown`` trials: the last one is always
    the last colour of the first three (orange), so "last trial" reads the same everywhere."""
    if rank == shown - 1 and shown <= 3:
        return TRIAL_COLOURS[2]
    return TRIAL_COLOURS[rank % len(TRIAL_COLOURS)]


def _fade(rank: int, shown: int) -> float:
    """Opacity of a trial's line in a multi-channel plot: earlier trials fainter."""
    return 1.0 if shown <= 1 else 0.3 + 0.7 * rank / (shown - 1)


def _rgba(rgb: Sequence[int], alpha: float = 1.0) -> list[int]:
    return [*(int(v) for v in rgb), int(round(255 * alpha))]


# --- what a run's tab shows ------------------------------------------------------------------


@dataclass(frozen=True)
class RunView:
    """What the blueprint of one run needs, JSON-able so that a recording carries it (a
    recording property) and its blueprint can be rebuilt from the file alone.

    ``shown``: the trials drawn (1, 2 and the last); ``horizon``: a trial's length, s;
    ``merged``: a plot's trials are one entity ``…/trials`` (a finished run), not one
    entity per trial ``…/trial_<iii>`` (a live run, logged trial by trial);
    ``outputs`` / ``inputs``: the units of the output / input channel groups, one view
    each; ``signals``: controller signals, one view each; ``eye``: camera position and
    target in the scene frame (m), or None for rerun's default.
    """

    task: str
    controller: str
    horizon: float
    shown: tuple[int, ...]
    outputs: tuple[str, ...]
    inputs: tuple[str, ...]
    signals: tuple[str, ...] = ()
    scene: bool = False
    eye: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    order: int = 0
    merged: bool = False  # the shown trials' series in one entity per plot (``trials``)

    @property
    def prefix(self) -> str:
        return entity_prefix(self.task, self.controller)

    @property
    def title(self) -> str:
        return f"{self.task} · {self.controller}"

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> RunView:
        d = json.loads(text)
        eye = d.get("eye")
        return cls(
            task=d["task"],
            controller=d["controller"],
            horizon=float(d["horizon"]),
            shown=tuple(d["shown"]),
            outputs=tuple(d["outputs"]),
            inputs=tuple(d["inputs"]),
            signals=tuple(d.get("signals", ())),
            scene=bool(d.get("scene", False)),
            eye=None if eye is None else (tuple(eye[0]), tuple(eye[1])),
            order=int(d.get("order", 0)),
            merged=bool(d.get("merged", False)),
        )


def run_view(run: Run, shown: Sequence[int] | None = None, scene: Scene | None = None, **kw) -> RunView:
    """Returns the :class:`RunView` of a run (the camera framed on ``scene``'s poses)."""
    units = run.display_units()
    return RunView(
        task=run.task,
        controller=run.controller,
        horizon=round(run.t.shape[0] * run.dt, 9),
        shown=tuple(shown if shown is not None else scene_trials(run.iterations)),
        outputs=tuple(u for u, _ in _groups(units)),
        inputs=tuple(u for u, _ in _groups(input_units(run.actuators))),
        signals=tuple(run.signals),
        scene=scene is not None,
        eye=None if scene is None else camera(scene),
        **kw,
    )


def finished_view(run: Run, scene: Scene | None, order: int, shown: Sequence[int] | None = None) -> RunView:
    """The :class:`RunView` of a finished run as :meth:`RunLogger.log_run` logs it: trials
    ``shown`` (default 1, 2 and the last) merged into one entity per plot."""
    shown = tuple(t for t in (shown or scene_trials(run.iterations)) if t <= run.iterations)
    return replace(run_view(run, shown, scene, order=order), merged=True)


# --- scene framing ---------------------------------------------------------------------------


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (…, 4) wxyz quaternions."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotates (…, 3) vectors by (…, 4) wxyz unit quaternions."""
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _geom_world(g: SceneGeometry, poses: TrialPoses, j: int, offset: np.ndarray | None = None):
    """World position (M, 3) and wxyz orientation (M, 4) of geom ``j`` (plus ``offset``
    in the geom frame) over a trial's frames."""
    local = g.geom_pos[j] + (
        0.0 if offset is None else _rotate(np.asarray(g.geom_quat[j], float), np.asarray(offset, float))
    )
    if g.geom_body[j] == 0:
        return np.broadcast_to(local, (poses.t.shape[0], 3)), np.broadcast_to(
            g.geom_quat[j], (poses.t.shape[0], 4)
        )
    col = int(np.flatnonzero(g.bodies == g.geom_body[j])[0])
    bq = poses.xquat[:, col]
    return poses.xpos[:, col] + _rotate(bq, np.broadcast_to(local, bq[..., 1:].shape)), _quat_mul(
        bq, np.broadcast_to(g.geom_quat[j], bq.shape)
    )


def camera(scene: Scene, direction: Sequence[float] = (1.0, -1.3, 0.8)) -> tuple[tuple[float, ...], ...]:
    """Returns an eye position and target (m, scene frame) that frame every geom at every
    kept pose: the target is the centre of their bounding box, the eye along
    ``direction`` at 1.9 bounding radii (a 60° field of view sees the whole sphere)."""
    g = scene.geometry
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    radius = np.linalg.norm(g.geom_aabb[:, 3:], axis=1) if len(g.geom_names) else np.zeros(0)
    frames = list(scene.trials.values()) or [
        TrialPoses(np.zeros(1), np.zeros((1, 0, 3)), np.zeros((1, 0, 4)))
    ]
    for poses in frames:
        for j in range(len(g.geom_names)):
            if g.geom_body[j] != 0 and poses.xpos.shape[1] == 0:
                continue  # no poses: frame the world geoms only
            centre, _ = _geom_world(g, poses, j, g.geom_aabb[j, :3])
            lo = np.minimum(lo, centre.min(axis=0) - radius[j])
            hi = np.maximum(hi, centre.max(axis=0) + radius[j])
    if not np.all(np.isfinite(lo)):
        lo, hi = -np.ones(3), np.ones(3)
    target = (lo + hi) / 2
    r = max(float(np.linalg.norm(hi - lo)) / 2, 1e-3)
    d = np.asarray(direction, float)
    eye = target + 1.9 * r * d / np.linalg.norm(d)
    return tuple(round(float(v), 4) for v in eye), tuple(round(float(v), 4) for v in target)


# --- recordings ------------------------------------------------------------------------------

# The run views logged into each stream, for the blueprint a Recording sends when it closes
# (RunLogger is given a bare stream by its callers).
_VIEWS: weakref.WeakKeyDictionary[rr.RecordingStream, dict[str, Any]] = weakref.WeakKeyDictionary()


class Recording:
    """A rerun RecordingStream with one sink: an ``.rrd`` file (written atomically: to a
    temporary file renamed into place by :meth:`close`), a spawned viewer, or a gRPC
    address. Use as a context manager.

    Closing sends the blueprint of every tab registered with the stream (a run's
    :class:`RunView`, logged through a :class:`RunLogger`, or an overview's
    :class:`TaskView`, :func:`write_overview`; cameras included) and stores the tabs as a
    recording property; ``blueprint`` is what a viewer shows until then. A file gets only
    the final blueprint, and gets it *first*, so a viewer opening the file lays out the
    views before the data arrives (without a blueprint it would run its view heuristics
    on every entity as it loads: minutes for a bench): ``final=True`` says ``blueprint``
    is that one (:func:`write_recording` and :func:`write_overview` know every run and
    scene beforehand), else the data is logged to a scratch file and copied after the
    blueprint when the recording closes.
    """

    def __init__(
        self,
        recording_id: str,
        *,
        path: str | Path | None = None,
        spawn: bool = False,
        connect: str | None = None,
        blueprint: rrb.Blueprint | None = None,
        final: bool = False,
    ):
        if sum([path is not None, spawn, connect is not None]) != 1:
            raise ValueError("Recording: give exactly one of path, spawn, connect")
        self.recording_id = recording_id
        self.stream = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id, send_properties=True)
        self.stream.set_log_time_enabled(False)
        self.stream.set_log_tick_enabled(False)
        self.path = None if path is None else Path(path)
        self._tmp: Path | None = None
        self._blueprint = blueprint
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
            self._data = self.path.with_name(f".{self.path.name}.{os.getpid()}.data.tmp")
            self._final = final and blueprint is not None
            # a final blueprint goes first now; else the data waits in a scratch file
            if self._final:
                self.stream.save(self._tmp, default_blueprint=blueprint)
            else:
                self.stream.save(self._data)
        elif spawn:
            self.stream.spawn(default_blueprint=blueprint)
        else:
            self.stream.connect_grpc(connect or None, default_blueprint=blueprint)
        # One ViewCoordinates for the whole recording: every scene in it is z-up.
        self.stream.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    def send_blueprint(self, blueprint: rrb.Blueprint) -> None:
        """Makes ``blueprint`` the recording's active and default layout."""
        self.stream.send_blueprint(blueprint, make_active=True, make_default=True)

    def close(self, keep: bool = True) -> Path | None:
        """Sends the final blueprint, flushes and closes the sink; a file is written and
        renamed into place (or deleted when ``keep`` is false). Returns the file path, if
        any."""
        final = None
        try:
            views = list(_VIEWS.pop(self.stream, {}).values())
            overview = bool(views) and isinstance(views[0], TaskView)
            build = overview_blueprint if overview else blueprint_of
            final = build(views) if views and not getattr(self, "_final", False) else self._blueprint
            if views and keep:
                # One property holds every tab's view: recording_blueprint() reads it back.
                prop = TASK_PROPERTY if overview else VIEW_PROPERTY
                text = json.dumps([json.loads(v.to_json()) for v in views])
                self.stream.send_property(prop, rr.AnyValues(**{prop: text}))
            if final is not None and keep and self._tmp is None:
                self.send_blueprint(final)
            self.stream.flush()
        finally:
            self.stream.disconnect()
        if self._tmp is None:
            return None
        try:
            if keep and self._final:  # written in order already
                os.replace(self._tmp, self.path)
                return self.path
            if keep:
                out = rr.RecordingStream(
                    APPLICATION_ID, recording_id=self.recording_id, send_properties=False
                )
                out.save(self._tmp, default_blueprint=final)
                try:
                    rr.send_chunks(rr.chunk.RrdReader(str(self._data)).store(), recording=out)
                    out.flush()
                finally:
                    out.disconnect()
                os.replace(self._tmp, self.path)
                return self.path
        finally:
            for scratch in (self._data, self._tmp):
                if scratch.exists():
                    scratch.unlink()
        return None

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(keep=exc_type is None)


class FirstRow:
    """A component column of ``n`` rows holding ``column``'s values at the first row and
    nothing (null) at the others: a series' style (names, colours, widths) sent in the
    same ``send_columns`` chunk as its values. The viewer carries a row's style forward,
    and the recording saves the static chunk a separate ``log(..., static=True)`` costs
    (a web viewer's load time grows with the number of chunks, not bytes:
    ``benchmarks/view_recording.py``)."""

    def __init__(self, column: rr.ComponentColumn, n: int):
        self.column, self.n = column, n

    def component_descriptor(self) -> rr.ComponentDescriptor:
        return self.column.component_descriptor()

    def as_arrow_array(self) -> pa.Array:
        values = self.column.component_batch.as_arrow_array()
        offsets = np.concatenate([[0], np.full(self.n, len(values))]).astype(np.int32)
        return pa.ListArray.from_arrays(pa.array(offsets), values, mask=pa.array(np.arange(self.n) > 0))


def first_row(columns: Iterable[rr.ComponentColumn], n: int) -> list[FirstRow]:
    """Every column of an archetype's ``columns(...)`` at the first of ``n`` rows only."""
    return [FirstRow(c, n) for c in columns]


def series_stride(n: int, dt: float) -> int:
    """Returns the decimation stride of a trial of ``n`` samples of ``dt`` s in a
    recording: about ``SERIES_RATE_HZ``, between ``MIN_SAMPLES`` and ``MAX_SAMPLES``."""
    target = min(max(round(n * dt * SERIES_RATE_HZ), MIN_SAMPLES), MAX_SAMPLES)
    return max(1, -(-n // target))


class RunLogger:
    """Logs one run into a recording: :meth:`log_run` for a finished run (its trials
    ``shown``: 1, 2 and the last), or :meth:`log_trial` after each trial (live: every
    trial, the blueprint shows 1, 2 and the latest).

    Entities under the run's prefix ``P`` (``<u>``: a unit, one view each):
    ``P/tracking/<u>/reference`` and ``P/tracking/<u>/trial_<iii>``, ``P/error/<u>/…``
    (with ``tolerance``), ``P/input/<u>/trial_<iii>``, ``P/signals/<name>/trial_<iii>`` on
    ``sim_time``; ``P/metrics/*`` on ``iteration``; ``P/convergence/<u>/*`` static (a
    log-scale plot drawn in 2D, so it shows whatever timeline is selected);
    ``P/scene/trial_<iii>/<geom type>`` (every geom of a trial in one entity per type, in
    world coordinates, on ``sim_time``) and ``P/scene/world``; ``P/info``.
    """

    def __init__(
        self,
        stream: rr.RecordingStream,
        run: Run,
        geometry: SceneGeometry | None,
        full_rate: bool = False,
        shown: Sequence[int] | None = None,
    ):
        self.stream = stream
        self.prefix = entity_prefix(run.task, run.controller)
        self.full_rate = full_rate
        self.geometry = geometry
        self.shown = tuple(shown) if shown is not None else None
        self.scale = run.display_scale()
        self.out_units = run.display_units()
        self.in_units = input_units(run.actuators)
        self._static_done = False
        self._reference_done = False
        self._logged: set[int] = set()
        self._scened: set[int] = set()
        self._paths: set[int] = set()
        self._styled: dict[int, tuple[int, int, bool]] = {}

    # -- names and colours of a trial's series

    def _style(self, names: Sequence[str], rank: int, shown: int, trial: int) -> tuple[list[str], list]:
        if len(names) == 1:
            return [f"trial {trial}"], [_rgba(trial_colour(rank, shown))]
        alpha = _fade(rank, shown)
        return (
            [f"{n} trial {trial}" for n in names],
            [_rgba(CHANNEL_COLOURS[c % len(CHANNEL_COLOURS)], alpha) for c in range(len(names))],
        )

    def _metric_names(self, run: Run) -> list[str]:
        out = [with_unit(o, u) for o, u in zip(run.outputs, self.out_units, strict=True)]
        inp = [with_unit(a, u) for a, u in zip(run.actuators, self.in_units, strict=True)]
        names = [f"max|e| {o}" for o in out] + [f"rms e {o}" for o in out] + [f"max|u| {a}" for a in inp]
        if run.tolerance is not None:
            names += [f"tolerance {o}" for o in out]
        return names

    def _log_static(self, run: Run, metric_names: bool = True) -> None:
        """The run's static parts: the metrics' names (a live run; a finished run's go
        with its metrics, :meth:`_log_metrics`), the scene's world geoms."""
        if self._static_done:
            return
        s, p = self.stream, self.prefix
        if metric_names:
            s.log(f"{p}/metrics", rr.SeriesLines(names=self._metric_names(run)), static=True)
        if self.geometry is not None:
            # The world body's geoms (a housing, a stand) do not move: log them once.
            _log_world(s, f"{p}/scene/world", self.geometry)
        self._static_done = True

    def _indexes(self, t: np.ndarray) -> list:
        return [rr.TimeColumn("sim_time", duration=t)]

    def _series(self, run: Run) -> list[tuple[str, np.ndarray, list[str], np.ndarray]]:
        """(entity path tail, data (K, N, c), channel names, display scale) of each plotted
        group: tracking / error per output unit, input per unit, each controller signal."""
        out = []
        for kind, data in (("tracking", run.y), ("error", run.e)):
            for unit, chans in _groups(self.out_units):
                out.append(
                    (
                        f"{kind}/{_slug(unit)}",
                        data[..., chans],
                        [run.outputs[c] for c in chans],
                        self.scale[chans],
                    )
                )
        for unit, chans in _groups(self.in_units):
            out.append(
                (
                    f"input/{_slug(unit)}",
                    run.u[..., chans],
                    [run.actuators[c] for c in chans],
                    np.ones(len(chans)),
                )
            )
        for name, data in run.signals.items():
            width = data.shape[-1]
            names = [name] if width == 1 else [f"{name}[{c}]" for c in range(width)]
            out.append((f"signals/{rr.escape_entity_path_part(name)}", data, names, np.ones(width)))
        return out

    def log_trial(
        self,
        run: Run,
        trial: int,
        poses: TrialPoses | None = None,
        faded: bool = False,
        rank: int | None = None,
        shown: int = 3,
    ) -> None:
        """Logs trial ``trial`` (from 1) of ``run``: its series, metrics and scene.

        ``rank`` / ``shown``: its place among the trials a view shows (its colour; default:
        the last of ``shown``); ``faded``: its bodies drawn as ghosts in its colour, to set
        earlier trials off the last."""
        self._log_static(run)
        k = trial - 1
        stride = 1 if self.full_rate else series_stride(run.t.shape[0], run.dt)
        index = self._indexes(run.t[::stride])
        for tail, data, _, scale in self._series(run):
            if data.shape[0] > k:
                self.stream.send_columns(
                    f"{self.prefix}/{tail}/trial_{trial:03d}",
                    indexes=index,
                    columns=rr.Scalars.columns(scalars=data[k][::stride] * scale),
                )
        self._log_references(run)
        self._logged.add(trial)
        self._log_metrics(run, trial)
        if poses is not None and self.geometry is not None:
            self._log_scene(trial, poses)
        self.style_trial(run, trial, shown - 1 if rank is None else rank, shown, faded)

    def style_trial(
        self, run: Run, trial: int, rank: int, shown: int, ghost: bool, series: bool = True
    ) -> None:
        """Names and colours trial ``trial``'s series (``trial k``, the colour of its place
        ``rank`` among ``shown`` trials) and its bodies in the scene (their own colours, or
        ``ghost``: translucent in the trial's colour; ``series=False``: the scene only).
        Static, so re-styling replaces."""
        if self._styled.get(trial) == (rank, shown, ghost):
            return
        for tail, data, names, _ in self._series(run) if series else ():
            if data.shape[0] >= trial:
                labels, colours = self._style(names, rank, shown, trial)
                self.stream.log(
                    f"{self.prefix}/{tail}/trial_{trial:03d}",
                    rr.SeriesLines(names=labels, colors=colours),
                    static=True,
                )
        g = self.geometry
        if g is not None and trial in self._scened:
            base = f"{self.prefix}/scene/trial_{trial:03d}"
            for kind, geoms in _moving_geoms(g).items():
                if not geoms:
                    continue
                if ghost:
                    colours = [_rgba(trial_colour(rank, shown), GHOST_ALPHA)] * len(geoms)
                else:
                    colours = [
                        _rgba(np.round(g.geom_rgba[j, :3] * 255), float(g.geom_rgba[j, 3])) for j in geoms
                    ]
                self.stream.log(f"{base}/{kind}", _shape_cls(kind).from_fields(colors=colours), static=True)
            if trial in self._paths:
                self.stream.log(
                    f"{base}/path",
                    rr.LineStrips3D.from_fields(colors=[_rgba(trial_colour(rank, shown))]),
                    static=True,
                )
        self._styled[trial] = (rank, shown, ghost)

    def _log_references(self, run: Run) -> None:
        """The reference and the tolerance of each output unit's plots, once."""
        if self._reference_done:
            return
        for unit, chans in _groups(self.out_units):
            self._log_reference(run, unit, chans)
            if run.tolerance is not None:
                self._log_tolerance(run, unit, chans)
        self._reference_done = True

    def _reference_style(self, run: Run, chans: list[int]) -> tuple[list[str], list, list[float]]:
        """Names, colours and widths of the reference y_d of channels ``chans``: a wide
        translucent band under the trials' thin lines (mid grey; the channel's colour
        when a plot holds several channels)."""
        if len(chans) == 1:
            return ["reference"], [_rgba(REFERENCE_COLOUR, 0.6)], [REFERENCE_WIDTH]
        return (
            [f"{run.outputs[c]} reference" for c in chans],
            [_rgba(CHANNEL_COLOURS[j % len(CHANNEL_COLOURS)], 0.45) for j in range(len(chans))],
            [REFERENCE_WIDTH] * len(chans),
        )

    def _tolerance_style(self, run: Run, unit: str, chans: list[int]) -> tuple[list[str], list, np.ndarray]:
        """Names, colours and values (display units) of the ± tolerance lines."""
        tol = float(run.tolerance * self.scale[chans[0]])
        names = [f"+tolerance {tol:.3g} {unit}".rstrip(), f"−tolerance {tol:.3g} {unit}".rstrip()]
        return names, [_rgba(TOLERANCE_COLOUR)] * 2, np.array([tol, -tol])

    def _log_reference(self, run: Run, unit: str, chans: list[int]) -> None:
        """The reference y_d of a live run's tracking plot, its own entity."""
        path = f"{self.prefix}/tracking/{_slug(unit)}/reference"
        names, colours, widths = self._reference_style(run, chans)
        self.stream.log(path, rr.SeriesLines(names=names, colors=colours, widths=widths), static=True)
        stride = 1 if self.full_rate else series_stride(run.t.shape[0], run.dt)
        self.stream.send_columns(
            path,
            indexes=self._indexes(run.t[::stride]),
            columns=rr.Scalars.columns(scalars=run.y_d[0][::stride][:, chans] * self.scale[chans]),
        )

    def _log_tolerance(self, run: Run, unit: str, chans: list[int]) -> None:
        """± the convergence tolerance on a live run's error plot, as two flat lines."""
        path = f"{self.prefix}/error/{_slug(unit)}/tolerance"
        names, colours, tol = self._tolerance_style(run, unit, chans)
        self.stream.log(path, rr.SeriesLines(names=names, colors=colours), static=True)
        t_end = float(run.t[-1]) if run.t.shape[0] else 0.0
        self.stream.send_columns(
            path,
            indexes=self._indexes(np.array([0.0, t_end])),
            columns=rr.Scalars.columns(scalars=np.array([tol, tol])),
        )

    def _log_metrics(self, run: Run, first: int, last: int | None = None, named: bool = False) -> None:
        """The metrics of trials ``first`` to ``last`` (default: ``first`` alone), one row
        each on ``iteration``, in one chunk: max |e|, RMS e per output, max |u| per
        actuator, the tolerance per output (``named``: their names in the first row)."""
        last = first if last is None else last
        trials = np.arange(first, last + 1)
        index = [rr.TimeColumn("iteration", sequence=trials)]
        p = f"{self.prefix}/metrics"
        sl = slice(first - 1, last)
        values = [run.max_error[sl] * self.scale, run.rms_error[sl] * self.scale, run.max_input[sl]]
        if run.tolerance is not None:
            values.append(np.tile(run.tolerance * self.scale, (len(trials), 1)))
        data = np.concatenate(values, axis=1)
        columns = [*rr.Scalars.columns(scalars=data)]
        if named:
            columns += first_row(rr.SeriesLines.columns(names=self._metric_names(run)), len(trials))
        self.stream.send_columns(p, indexes=index, columns=columns)

    def log_convergence(self, run: Run) -> None:
        """Draws max |e| and RMS e per iteration on a log scale, one static 2D plot per
        output unit (see :func:`convergence_plot`)."""
        for unit, chans in _groups(self.out_units):
            path = f"{self.prefix}/convergence/{_slug(unit)}"
            self.stream.log(path, *convergence_plot(run, unit, chans, self.scale), static=True)

    def _log_scene(self, trial: int, poses: TrialPoses) -> None:
        g = self.geometry
        base = f"{self.prefix}/scene/trial_{trial:03d}"
        every = max(1, -(-poses.t.shape[0] // RECORDED_FRAMES))
        sub = TrialPoses(poses.t[::every], poses.xpos[::every], poses.xquat[::every])
        index = self._indexes(sub.t)
        for kind, geoms in _moving_geoms(g).items():
            if not geoms:
                continue
            n = len(geoms)
            cols = _pose_columns(g, sub, kind, geoms)
            self.stream.send_columns(
                f"{base}/{kind}", indexes=index, columns=cols.partition([n] * len(sub.t))
            )
            self.stream.log(f"{base}/{kind}", _shape_static(g, kind, geoms), static=True)
        path = _tip_path(g, sub)
        if path is not None:
            # The path of the part that moves most (arm tip, drone): a trial's whole motion
            # at a glance, in the trial's colour (style_trial).
            self.stream.log(f"{base}/path", rr.LineStrips3D([path], radii=[-1.5]), static=True)
            self._paths.add(trial)
        self._scened.add(trial)

    def log_run(self, run: Run, scene: Scene | None = None) -> None:
        """Logs a finished run: the trials it shows (1, 2 and the last) as one entity per
        plot (reference and tolerance columns included) and one per shape type in the
        scene, every trial's metrics, the convergence plot, the summary and its
        :class:`RunView`."""
        shown = tuple(t for t in (self.shown or scene_trials(run.iterations)) if t <= run.iterations)
        self._log_static(run, metric_names=not run.iterations)
        stride = 1 if self.full_rate else series_stride(run.t.shape[0], run.dt)
        t_rec = run.t[::stride]
        index = self._indexes(t_rec)
        groups = dict(_groups(self.out_units))
        for tail, data, names, scale in self._series(run):
            labels, colours, widths, values = [], [], [], []
            kind, _, unit_slug = tail.partition("/")
            unit = next((u for u in groups if _slug(u) == unit_slug), None)
            if kind == "tracking" and unit is not None:
                lab, col, wid = self._reference_style(run, groups[unit])
                labels, colours, widths = lab, col, wid
                values.append(run.y_d[0][::stride][:, groups[unit]] * self.scale[groups[unit]])
            for rank, trial in enumerate(shown):
                lab, col = self._style(names, rank, len(shown), trial)
                labels, colours, widths = labels + lab, colours + col, widths + [TRIAL_WIDTH] * len(lab)
                values.append(data[trial - 1][::stride] * scale)
            if kind == "error" and unit is not None and run.tolerance is not None:
                lab, col, tol = self._tolerance_style(run, unit, groups[unit])
                labels, colours, widths = labels + lab, colours + col, widths + [1.0, 1.0]
                values.append(np.tile(tol, (t_rec.shape[0], 1)))
            # values and style in one chunk (the style in the first row)
            style = rr.SeriesLines.columns(
                names=labels, colors=np.array(colours, dtype=np.uint8), widths=widths
            )
            self.stream.send_columns(
                f"{self.prefix}/{tail}/trials",
                indexes=index,
                columns=[
                    *rr.Scalars.columns(scalars=np.concatenate(values, axis=1)),
                    *first_row(style, t_rec.shape[0]),
                ],
            )
        if run.iterations:
            self._log_metrics(run, 1, run.iterations, named=True)
        kept = [t for t in shown if scene is not None and t in scene.trials]
        if kept and self.geometry is not None:
            self._log_scene_trials(scene, kept, shown)
        self.log_convergence(run)
        self.log_info(run)
        views = _VIEWS.setdefault(self.stream, {})
        self.log_view(finished_view(run, scene if self.geometry is not None else None, len(views), shown))

    def _log_scene_trials(self, scene: Scene, kept: Sequence[int], shown: Sequence[int]) -> None:
        """The shown trials' bodies and tip paths in one entity, ``scene/trials``: every shape
        type's archetype side by side (the trials' geoms next to each other each frame;
        earlier trials as ghosts in their colour), the poses in one temporal chunk, sizes,
        colours and paths in one static chunk. A viewer's load time grows with the number
        of chunks, not bytes (``benchmarks/view_recording.py``): one entity per shape type
        cost two chunks each."""
        g = self.geometry
        base = f"{self.prefix}/scene/trials"
        m = min(scene.trials[t].t.shape[0] for t in kept)
        every = max(1, -(-m // RECORDED_FRAMES))
        subs = {
            t: TrialPoses(p.t[:m:every], p.xpos[:m:every], p.xquat[:m:every])
            for t, p in ((t, scene.trials[t]) for t in kept)
        }
        index = self._indexes(subs[kept[0]].t)
        frames = len(subs[kept[0]].t)
        columns: list[Any] = []
        shapes: list[Any] = []
        for kind, geoms in _moving_geoms(g).items():
            if not geoms:
                continue
            cols = [_pose_arrays(g, subs[t], kind, geoms) for t in kept]
            pos = np.concatenate([c[0] for c in cols], axis=1).reshape(-1, 3)  # frame-major
            quat = np.concatenate([c[1] for c in cols], axis=1).reshape(-1, 4)
            key = "translations" if kind == "capsules" else "centers"
            n = len(geoms) * len(kept)
            columns += _shape_cls(kind).columns(**{key: pos, "quaternions": quat}).partition([n] * frames)
            sizes = _size_columns(g, kind, geoms)
            colours = []
            for t in kept:
                rank = list(shown).index(t)
                if t != shown[-1]:
                    colours += [_rgba(trial_colour(rank, len(shown)), GHOST_ALPHA)] * len(geoms)
                else:
                    colours += [
                        _rgba(np.round(g.geom_rgba[j, :3] * 255), float(g.geom_rgba[j, 3])) for j in geoms
                    ]
            tiled = {
                k: v if isinstance(v, str) else np.concatenate([np.asarray(v)] * len(kept))
                for k, v in sizes.items()
            }
            shapes.append(_shape_cls(kind).from_fields(**tiled, colors=colours))
        if columns:
            self.stream.send_columns(base, indexes=index, columns=columns)
        paths = [(t, _tip_path(g, subs[t])) for t in kept]
        paths = [(t, p) for t, p in paths if p is not None]
        if paths:
            shapes.append(
                rr.LineStrips3D(
                    [p for _, p in paths],
                    colors=[_rgba(trial_colour(list(shown).index(t), len(shown))) for t, _ in paths],
                    radii=[-1.5],
                )
            )
        if shapes:
            self.stream.log(base, *shapes, static=True)

    def log_view(self, view: RunView) -> None:
        """Registers ``view`` for the recording: its closing blueprint and its property."""
        _VIEWS.setdefault(self.stream, {})[view.title] = view

    def log_info(self, run: Run) -> None:
        """Logs the run's summary as a markdown TextDocument at ``<prefix>/info``."""
        self.stream.log(
            f"{self.prefix}/info",
            rr.TextDocument(summary_markdown(run), media_type=rr.MediaType.MARKDOWN),
            static=True,
        )


VIEW_PROPERTY = "ilc_mj_view"
REFERENCE_WIDTH = 4.0  # the reference's line, wide and translucent under the trials'
TRIAL_WIDTH = 1.5


def summary_markdown(run: Run) -> str:
    """The run's summary: status, convergence and a table of the metrics with units."""
    conv = run.converged_at
    units = run.display_units()
    scale = run.display_scale()
    lines = [
        f"### {run.task} · {run.controller} ({run.law})",
        "",
        f"- status: **{run.status}**" + (f" ({run.message})" if run.message else ""),
        f"- iterations: {run.iterations}",
    ]
    if run.tolerance is not None:
        tol = ", ".join(sorted({f"{run.tolerance * s:.3g} {u}" for s, u in zip(scale, units, strict=True)}))
        lines.append(f"- converged at: {conv if conv is not None else 'not converged'} (max |e| ≤ {tol})")
    if run.iterations:
        lines += [
            "",
            "| output | max \\|e\\| trial 1 | max \\|e\\| last | RMS e last |",
            "|---|---:|---:|---:|",
        ]
        for c, o in enumerate(run.outputs):
            u, first, last = units[c], run.max_error[0, c] * scale[c], run.max_error[-1, c] * scale[c]
            lines.append(
                f"| {o} | {first:.4g} {u} | {last:.4g} {u} | {run.rms_error[-1, c] * scale[c]:.4g} {u} |"
            )
        iu = input_units(run.actuators)
        lines += ["", "| input | max \\|u\\| last |", "|---|---:|"]
        lines += [
            f"| {a} | {v:.4g} {u} |".replace("  |", " |")
            for a, v, u in zip(run.actuators, run.max_input[-1], iu, strict=True)
        ]
    return "\n".join(lines)


# --- the convergence plot --------------------------------------------------------------------

PLOT_W, PLOT_H = 300.0, 150.0  # the convergence plot's box, in its own 2D units
DOT_W = 1.5  # length of a max |e| dot's strip, same units (drawn 3 px thick: a dot)


def _decades(values: np.ndarray) -> tuple[float, float]:
    """The (top, bottom) decades, log10, of a log-scale plot of ``values`` (its finite
    positive ones; 1 where there are none), at least one decade apart."""
    vals = values[np.isfinite(values) & (values > 0)]
    if vals.size == 0:
        vals = np.array([1.0])
    top, bot = np.ceil(np.log10(vals.max())), np.floor(np.log10(vals.min()))
    if top - bot < 1:
        bot = top - 1
    return top, bot


def _dashes(y: float) -> list[np.ndarray]:
    """A dashed line across a convergence plot's box at height ``y``: short strips."""
    dash = PLOT_W / 60
    return [np.array([[x, y], [x + dash, y]]) for x in np.arange(0.0, PLOT_W, 2 * dash)]


#: a max |e| dot of a convergence plot: a short thick strip around its point (a zero-length
#: strip is not drawn), so that lines and dots are one archetype
_DOT = np.array([[-DOT_W / 2, 0.0], [DOT_W / 2, 0.0]])


def convergence_plot(run: Run, unit: str, chans: Sequence[int], scale: np.ndarray) -> list[Any]:
    """Returns the static 2D archetypes of a log-scale plot of max |e| (thick, dots) and
    RMS e (thin) against the iteration for output channels ``chans`` (display units), with
    decade grid lines, the tolerance (dashed), iteration ticks and, right of the box, a
    legend: each channel's last max |e|. x: iteration 1..K across ``PLOT_W``; y: log10 of
    the value, down the screen (2D views have y down). Two archetypes of one entity, all
    channels in each (one static chunk: a viewer's load time grows with the chunks): a
    LineStrips2D (the lines, and the max |e| dots as short strips) and a Points2D
    (the labels)."""
    k = run.iterations
    mx = run.max_error[:, chans] * scale[chans]
    rms = run.rms_error[:, chans] * scale[chans]
    tol = None if run.tolerance is None else float(run.tolerance * scale[chans[0]])
    vals = np.concatenate([mx.ravel(), rms.ravel(), [] if tol is None else [tol]])
    top, bot = _decades(vals)

    def xy(i, v) -> np.ndarray:
        x = np.asarray(i, float) * (PLOT_W / max(k - 1, 1))
        lv = np.log10(np.clip(np.asarray(v, float), 10.0**bot, None))
        return np.stack([x, PLOT_H * (top - lv) / (top - bot)], axis=-1)

    grey, dark = [170, 170, 170, 255], [80, 80, 80, 255]
    it = np.arange(k)
    decades = np.arange(bot, top + 1)
    ys = PLOT_H * (top - decades) / (top - bot)
    colours = [
        _rgba(CHANNEL_COLOURS[j % len(CHANNEL_COLOURS)] if len(chans) > 1 else TRIAL_COLOURS[0])
        for j in range(len(chans))
    ]
    # lines: decade grid, max |e| (thick), RMS e (thin, faint), tolerance dashes
    strips = [np.array([[0.0, y], [PLOT_W, y]]) for y in ys]
    s_col, s_rad = [dark] * len(ys), [-0.5] * len(ys)
    for j, c in enumerate(colours):
        strips += [xy(it, mx[:, j]), xy(it, rms[:, j])]
        s_col += [c, _rgba(c[:3], 0.55)]
        s_rad += [-1.5, -0.75]
    # labels: decades on the left, iterations below, the legend on the right
    at = [[-4.0, y] for y in ys] + [[x, PLOT_H + 10.0] for x in xy(it, np.ones(k))[:, 0]]
    text = [f"{10.0**d:g} {unit}".rstrip() for d in decades]
    text += [str(i + 1) if k <= 15 or i % 5 == 4 or i == 0 else "" for i in it]
    l_col = [grey] * len(at)
    legend_x, row = PLOT_W + 14.0, PLOT_H / 5
    for j, c in enumerate(chans):
        at.append([legend_x, j * row])
        text.append(f"{run.outputs[c]} {mx[-1, j]:.3g} {unit}".rstrip())
        l_col.append(colours[j])
    if tol is not None:
        y = float(xy([0], [tol])[0, 1])
        dashes = _dashes(y)
        strips += dashes
        s_col += [_rgba(TOLERANCE_COLOUR)] * len(dashes)
        s_rad += [-1.0] * len(dashes)
        at.append([legend_x, len(chans) * row])
        text.append(f"tolerance {tol:.3g} {unit}".rstrip())
        l_col.append(_rgba(TOLERANCE_COLOUR))
    keep = [i for i, t in enumerate(text) if t]
    # max |e| dots: short thick strips (a zero-length strip is not drawn), so that lines,
    # dots and labels are two archetypes of one entity: one static chunk per plot.
    for j, c in enumerate(colours):
        strips += [p + _DOT for p in xy(it, mx[:, j])]
        s_col += [c] * k
        s_rad += [-3.0] * k
    return [
        rr.LineStrips2D(strips, colors=s_col, radii=s_rad),
        rr.Points2D(
            [at[i] for i in keep],
            colors=[l_col[i] for i in keep],
            radii=[-1.0],
            labels=[text[i] for i in keep],
            show_labels=True,
        ),
    ]


def convergence_bounds() -> rrb.VisualBounds2D:
    """The visible region of a convergence plot: the box plus room for its labels."""
    return rrb.VisualBounds2D(x_range=[-50.0, PLOT_W + 130.0], y_range=[-12.0, PLOT_H + 22.0])


# --- scene geoms -----------------------------------------------------------------------------

_KINDS = {
    _GEOM_BOX: "boxes",
    _GEOM_SPHERE: "ellipsoids",
    _GEOM_ELLIPSOID: "ellipsoids",
    _GEOM_CAPSULE: "capsules",
    _GEOM_CYLINDER: "cylinders",
}


def _kind(gtype: int) -> str:
    return _KINDS.get(int(gtype), "boxes")  # meshes, height fields: their bounding box


def _shape_cls(kind: str):
    return {
        "boxes": rr.Boxes3D,
        "ellipsoids": rr.Ellipsoids3D,
        "capsules": rr.Capsules3D,
        "cylinders": rr.Cylinders3D,
    }[kind]


def _moving_geoms(g: SceneGeometry) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {k: [] for k in ("boxes", "ellipsoids", "capsules", "cylinders")}
    for j in range(len(g.geom_names)):
        if g.geom_body[j] != 0 and g.geom_body[j] in g.bodies:
            out[_kind(g.geom_type[j])].append(j)
    return out


def _offset(g: SceneGeometry, j: int) -> np.ndarray | None:
    """Where a geom's rerun shape is anchored, in the geom frame: a capsule at one end
    (rerun's runs from 0 to its length along z, MuJoCo's is centred), a mesh at the centre
    of its bounding box."""
    gtype = int(g.geom_type[j])
    if gtype == _GEOM_CAPSULE:
        return np.array([0.0, 0.0, -g.geom_size[j, 1]])
    if _kind(gtype) == "boxes" and gtype != _GEOM_BOX:
        return g.geom_aabb[j, :3]
    return None


def _size_columns(g: SceneGeometry, kind: str, geoms: Sequence[int]) -> dict[str, Any]:
    size = g.geom_size[list(geoms)]
    if kind == "boxes":
        half = [g.geom_size[j] if g.geom_type[j] == _GEOM_BOX else g.geom_aabb[j, 3:] for j in geoms]
        return {"half_sizes": half, "fill_mode": "solid"}
    if kind == "ellipsoids":
        half = [[g.geom_size[j, 0]] * 3 if g.geom_type[j] == _GEOM_SPHERE else g.geom_size[j] for j in geoms]
        return {"half_sizes": half, "fill_mode": "solid"}
    return {"lengths": 2 * size[:, 1], "radii": size[:, 0]}


def _shape_static(g: SceneGeometry, kind: str, geoms: Sequence[int]):
    return _shape_cls(kind).from_fields(**_size_columns(g, kind, geoms))


def _pose_arrays(g: SceneGeometry, poses: TrialPoses, kind: str, geoms: Sequence[int]):
    """World positions (M, n, 3) and xyzw orientations (M, n, 4) of ``geoms`` (rerun's
    anchor of each shape) over a trial's frames."""
    pos, quat = zip(*(_geom_world(g, poses, j, _offset(g, j)) for j in geoms), strict=True)
    return np.stack(pos, axis=1), _xyzw(np.stack(quat, axis=1))


def _pose_columns(g: SceneGeometry, poses: TrialPoses, kind: str, geoms: Sequence[int]):
    """Per-frame world poses of ``geoms`` as columns, frame-major ((M·n,) rows)."""
    pos, quat = zip(*(_geom_world(g, poses, j, _offset(g, j)) for j in geoms), strict=True)
    p = np.stack(pos, axis=1).reshape(-1, 3)
    q = _xyzw(np.stack(quat, axis=1).reshape(-1, 4))
    key = "translations" if kind == "capsules" else "centers"
    return _shape_cls(kind).columns(**{key: p, "quaternions": q})


def _tip_path(g: SceneGeometry, poses: TrialPoses) -> np.ndarray | None:
    """The world path (M, 3) of the centre of the moving geom that travels farthest over a
    trial, or None when no geom moves."""
    geoms = [j for js in _moving_geoms(g).values() for j in js]
    if not geoms:
        return None
    paths = [_geom_world(g, poses, j, g.geom_aabb[j, :3])[0] for j in geoms]
    lengths = [float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) for p in paths]
    return np.asarray(paths[int(np.argmax(lengths))], dtype=np.float32)


def _log_world(stream: rr.RecordingStream, path: str, g: SceneGeometry) -> None:
    """Logs the world body's geoms (static) as one entity, every shape type's archetype
    side by side: one chunk."""
    still = TrialPoses(
        np.zeros(1), np.zeros((1, len(g.bodies), 3)), np.tile([1.0, 0, 0, 0], (1, len(g.bodies), 1))
    )
    by_kind: dict[str, list[int]] = {}
    for j in np.flatnonzero(g.geom_body == 0):
        by_kind.setdefault(_kind(g.geom_type[j]), []).append(int(j))
    shapes = []
    for kind, geoms in by_kind.items():
        pos, quat = zip(*(_geom_world(g, still, j, _offset(g, j)) for j in geoms), strict=True)
        key = "translations" if kind == "capsules" else "centers"
        colours = [_rgba(np.round(g.geom_rgba[j, :3] * 255), float(g.geom_rgba[j, 3])) for j in geoms]
        shapes.append(
            _shape_cls(kind).from_fields(
                **_size_columns(g, kind, geoms),
                **{key: np.concatenate(pos)},
                quaternions=_xyzw(np.concatenate(quat)),
                colors=colours,
            )
        )
    if shapes:
        stream.log(path, *shapes, static=True)


# --- blueprints ------------------------------------------------------------------------------


def run_container(view: RunView, name: str | None = None) -> rrb.Container:
    """Returns the layout of one run: 3D scene, the convergence plot(s) and the summary
    on the left; tracking / error per output unit, input per unit and controller signals
    at the trials shown on the right."""
    p = view.prefix

    def series(kind: str, unit: str, extra: Sequence[str] = ()) -> list[str]:
        base = f"$origin/{kind}/{_slug(unit)}"
        if view.merged:  # reference and tolerance are columns of the one entity
            return [f"+ {base}/trials"]
        return [f"+ {base}/{e}" for e in [*extra, *(f"trial_{i:03d}" for i in view.shown)]]

    def ts(contents: list[str], title: str) -> rrb.TimeSeriesView:
        # No x axis of its own: a plot's x axis fits its data, which is its run's alone
        # (0 to the horizon), whatever the longest run; an axis_x would be one more
        # blueprint chunk per plot (about a thousand in a bench recording).
        return rrb.TimeSeriesView(origin=p, contents=contents, name=title)

    right: list[Any] = []
    for u in view.outputs:
        right.append(ts(series("tracking", u, ["reference"]), with_unit("tracking y_d, y", u)))
        right.append(ts(series("error", u, ["tolerance"]), with_unit("error e = y_d − y", u)))
    for u in view.inputs:
        right.append(ts(series("input", u), with_unit("input u", u)))
    for s in view.signals:
        right.append(ts(series("signals", s), f"signal {s}"))
    left: list[Any] = []
    shares: list[float] = []
    for u in view.outputs:  # first: what a user looks for, whatever timeline is selected
        left.append(
            rrb.Spatial2DView(
                origin=f"{p}/convergence/{_slug(u)}",
                name=f"max|e| (dots), RMS e per iteration [{u}], log",
                visual_bounds=convergence_bounds(),
            )
        )
        shares.append(3)
    if view.scene:
        eye = None
        if view.eye is not None:
            eye = rrb.EyeControls3D(
                kind="Orbital", position=view.eye[0], look_target=view.eye[1], eye_up=[0, 0, 1]
            )
        trials = ["trials"] if view.merged else [f"trial_{i:03d}" for i in view.shown]
        contents = ["+ $origin/world/**"] + [f"+ $origin/{t}/**" for t in trials]
        left.append(rrb.Spatial3DView(origin=f"{p}/scene", contents=contents, name="scene", eye_controls=eye))
        shares.append(3)
    left.append(rrb.TextDocumentView(origin=f"{p}/info", name="summary"))
    shares.append(2)
    right_box = rrb.Grid(*right, grid_columns=2) if len(right) > 3 else rrb.Vertical(*right)
    return rrb.Horizontal(
        rrb.Vertical(*left, row_shares=shares),
        right_box,
        column_shares=[5, 7],
        name=name or view.title,
    )


def find_view(views: Sequence[Any], active: str | None) -> Any:
    """The tab named ``active``: a run's (:class:`RunView`: its title ``task · controller``,
    entity path or ``task/controller``) or a task's (:class:`TaskView`: the task, ``task
    [condition]``, or its entity path); None for None; KeyError naming the tabs if none
    matches."""
    if active is None:
        return None
    for v in views:
        names = {v.title, v.prefix}
        if isinstance(v, RunView):
            names.add(f"{v.task}/{v.controller}")
        if active in names:
            return v
    raise KeyError(f"no tab {active!r} in the recording (tabs: {', '.join(v.title for v in views)})")


def blueprint_of(views: Sequence[RunView], active: str | None = None) -> rrb.Blueprint:
    """Returns the layout of a recording: nested tabs, plant > task > controller (a level
    with one entry is left out), ``active`` (a run's title ``task · controller`` or entity
    path) selected, else the first run; the ``sim_time`` timeline selected."""
    views = sorted(views, key=lambda v: v.order)
    chosen = find_view(views, active) or views[0]
    tree: dict[str, dict[str, list[RunView]]] = {}
    for v in views:
        plant, _, rest = v.task.partition("/")
        tree.setdefault(plant, {}).setdefault(rest or plant, []).append(v)

    def tabs(items: list[tuple[str, Any]], selected: str, name: str | None = None) -> Any:
        if len(items) == 1:
            return items[0][1]
        keys = [k for k, _ in items]
        return rrb.Tabs(*(c for _, c in items), active_tab=keys.index(selected), name=name)

    c_plant, _, c_rest = chosen.task.partition("/")
    plants = []
    for plant, tasks in tree.items():
        task_items = []
        for task, runs in tasks.items():
            # A tab is named for what its strip does not already say.
            if len(runs) > 1:
                names = [v.controller for v in runs]
            else:
                names = [f"{task} · {runs[0].controller}" if len(tasks) > 1 else runs[0].title]
            ctrl = [(v.controller, run_container(v, name=n)) for v, n in zip(runs, names, strict=True)]
            pick = chosen.controller if (plant, task) == (c_plant, c_rest or c_plant) else runs[0].controller
            task_items.append((task, tabs(ctrl, pick, task if len(tasks) > 1 else runs[0].task)))
        pick = (c_rest or c_plant) if plant == c_plant else next(iter(tasks))
        plants.append((plant, tabs(task_items, pick, plant)))
    body = tabs(plants, c_plant)
    # The time panel on sim_time alone: selecting the open tab's horizon in it (time_selection,
    # loop_mode) made the viewer load the 214-run bench recording slower (> 370 s against
    # 298 s here; benchmarks/view_recording.py), and the trial plots' x axes are each
    # run's horizon already.
    return rrb.Blueprint(body, rrb.TimePanel(timeline="sim_time"), collapse_panels=False)


def blueprint(runs: Iterable[Run], scene: bool = True) -> rrb.Blueprint:
    """Returns the layout of a recording of ``runs`` (trials 1, 2 and the last shown),
    before their scenes are known (no camera framing; a :class:`Recording` sends the
    framed one when it closes)."""
    return blueprint_of([replace(run_view(r, order=i), scene=scene) for i, r in enumerate(runs)])


def recording_views(path: str | Path) -> list[Any]:
    """Reads the tabs of an ``.rrd`` (its recording properties): a :class:`TaskView` per
    task of an overview, or a :class:`RunView` per run of a run's recording."""
    views: list[Any] = []
    kinds = {f"/__properties/{VIEW_PROPERTY}": (VIEW_PROPERTY, RunView)}
    kinds[f"/__properties/{TASK_PROPERTY}"] = (TASK_PROPERTY, TaskView)
    for chunk in rr.chunk.RrdReader(str(path)).store().stream().to_chunks():
        if chunk.entity_path not in kinds:
            continue
        prop, cls = kinds[chunk.entity_path]
        batch = chunk.to_record_batch()
        if prop in batch.schema.names:
            for cell in batch.column(prop).to_pylist():
                views += [cls.from_json(json.dumps(v)) for v in json.loads(cell[0])] if cell else []
    return sorted(views, key=lambda v: v.order)


def recording_blueprint(path: str | Path, active: str | None = None) -> rrb.Blueprint:
    """Rebuilds the blueprint of a recording written by this module, ``active`` selected
    (a tab's name or entity path, :func:`find_view`; KeyError naming the tabs if it has
    none such)."""
    views = recording_views(path)
    if not views:
        raise KeyError(f"{path}: no tabs in the recording (written by an older ilc_mj?)")
    return (overview_blueprint if isinstance(views[0], TaskView) else blueprint_of)(views, active)


def send_blueprint(url: str, path: str | Path, bp: rrb.Blueprint) -> None:
    """Sends ``bp`` to the viewer(s) of a gRPC server (``rerun+http://…/proxy``) that show
    the recording at ``path``, as its active blueprint."""
    entry = rr.chunk.RrdReader(str(path)).recordings()[0]
    stream = rr.RecordingStream(entry.application_id, recording_id=entry.recording_id, send_properties=False)
    stream.connect_grpc(url)
    try:
        stream.send_blueprint(bp, make_active=True, make_default=True)
        stream.flush()
    finally:
        stream.disconnect()


class LiveRun:
    """Logs a run trial by trial while it runs (``ilc-mj run --rrd/--spawn/--connect``).

    Pass :attr:`env` (the task's environment wrapped in a :class:`SceneRecorder` that
    keeps every trial) and :meth:`on_trial` to ``run_controller``; :meth:`close` at the
    end. A viewer (``spawn`` / ``connect``) is sent every trial as it ends; the views show
    trials 1, 2 and the latest, earlier ones as ghosts in the 3D scene. An ``.rrd`` file
    appears only when closed (renamed into place), so it gets the finished run at once,
    as ``ilc-mj bench`` logs one (:meth:`RunLogger.log_run`: one entity per plot, trials
    1, 2 and the last, every trial's metrics): logging then costs a few send_columns
    calls per run, not per trial (``benchmarks/bench_logging.py``).
    """

    def __init__(
        self,
        spec,
        controller: str,
        *,
        path: str | Path | None = None,
        spawn: bool = False,
        connect: str | None = None,
        recording_id: str = "",
        per_trial: bool | None = None,
    ):
        self.env = SceneRecorder(make(spec), trials=None)
        self.task, self.controller = spec.name, controller
        self.recording_id = recording_id or f"{spec.name}/{controller}"
        self.logger: RunLogger | None = None
        self.logged = 0
        # ``per_trial``: log each trial as it ends (default: for a viewer, not for a file)
        self.deferred = not per_trial if per_trial is not None else path is not None
        self.sink: dict[str, Any] = {"path": path, "spawn": spawn, "connect": connect}
        self.recording: Recording | None = None  # deferred: written at close by write_recording
        if not self.deferred:
            self.recording = Recording(self.recording_id, path=path, spawn=spawn, connect=connect)

    def _shown(self, iterations: int) -> tuple[int, ...]:
        return scene_trials(iterations)

    def on_trial(self, run: Run) -> None:
        """Logs the trials of ``run`` not logged yet (called after every trial) and
        re-colours the trials shown before (the latest is the last colour); nothing for
        a file (:meth:`close` logs the run)."""
        if self.deferred:
            return
        if self.logger is None:
            self.logger = RunLogger(self.recording.stream, run, self.env.geometry)
        for trial in range(self.logged + 1, run.iterations + 1):
            shown = self._shown(trial)
            self.logger.log_trial(run, trial, self.env.poses(trial), rank=len(shown) - 1, shown=len(shown))
            self.logged = trial
        shown = self._shown(run.iterations)
        for rank, trial in enumerate(shown):
            self.logger.style_trial(run, trial, rank, len(shown), ghost=trial != shown[-1])
        self.logger.log_convergence(run)
        scene = self.env.scene()
        view = run_view(
            run, shown, Scene(scene.geometry, {i: scene.trials[i] for i in shown if i in scene.trials})
        )
        self.logger.log_view(view)
        if self.recording.path is None:  # a viewer: show the new trial now (a file gets one, at close)
            self.recording.send_blueprint(blueprint_of([view]))

    def close(self, run: Run | None = None, keep: bool = True) -> Path | None:
        """Logs the run's summary (a file: the whole run) and closes the recording;
        returns the ``.rrd`` path."""
        if self.recording is None:  # deferred: the finished run, as a bench writes it
            if run is None or not keep:
                return None
            # the poses of the shown trials only: the others' are never worked out
            # (mj_kinematics of each sampled state: most of what a file's logging cost)
            shown = scene_trials(run.iterations)
            poses = {i: self.env.poses(i) for i in shown}
            kept = Scene(self.env.geometry, {i: p for i, p in poses.items() if p is not None})
            sink = self.sink
            return write_recording(
                sink["path"], [(run, kept)], self.recording_id, spawn=sink["spawn"], connect=sink["connect"]
            )
        if run is not None:
            if self.logger is None:
                self.logger = RunLogger(self.recording.stream, run, self.env.geometry)
            self.logger.log_info(run)
        return self.recording.close(keep=keep)


def write_recording(
    path: str | Path | None,
    runs: Sequence[tuple[Run, Scene | None]],
    recording_id: str,
    *,
    spawn: bool = False,
    connect: str | None = None,
) -> Path | None:
    """Logs finished runs (with their scenes) into one recording: the ``.rrd`` file
    ``path`` (written atomically; returned), or, with ``path`` None, a spawned viewer
    (``spawn``) or the gRPC address ``connect`` (None returned). A viewer is sent the
    layout of every run before their data (a file gets its final one first anyway)."""
    sink = {"spawn": True} if spawn else {"connect": connect} if connect is not None else {}
    if sink:
        initial = blueprint([r for r, _ in runs], scene=any(s is not None for _, s in runs))
    else:  # the scenes are known: the file's one blueprint, first (no scratch copy)
        initial = blueprint_of([finished_view(r, s, i) for i, (r, s) in enumerate(runs)])
    with Recording(recording_id, path=path, blueprint=initial, final=not sink, **sink) as rec:
        for run, scene in runs:
            RunLogger(rec.stream, run, None if scene is None else scene.geometry).log_run(run, scene)
    return None if path is None else Path(path)


# --- the overview: one tab per task, its controllers side by side ------------------------------

#: Colours of a task's controllers (in the task's order), the same in every view of its tab
#: (plots, convergence, 3D scene): a qualitative palette without greys (the reference is
#: black, the tolerance grey).
CONTROLLER_COLOURS = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (188, 189, 34),
    (23, 190, 207),
    (0, 0, 128),
    (255, 187, 120),
    (152, 223, 138),
)
#: Run statuses whose last trial the overview's time plots hide (its error would set
#: their scale) and that are never a task's best run.
UNSTABLE = ("diverged", "diverging")
OVERVIEW_REFERENCE_COLOUR = (0, 0, 0)
OVERVIEW_ALPHA = 0.45  # the bodies of every controller but the best one, in the 3D scene
TASK_PROPERTY = "ilc_mj_tasks"
#: Lines of the reference y_d, drawn dashed: a sample in ``DASH[0]`` of every ``DASH[1]``
#: is left out (NaN: the viewer breaks a line there).
DASH = (3, 8)


def controller_colour(rank: int) -> tuple[int, int, int]:
    """Colour of a task's ``rank``-th (0-based) controller."""
    return CONTROLLER_COLOURS[rank % len(CONTROLLER_COLOURS)]


def _lighter(rgb: Sequence[int], j: int) -> tuple[int, ...]:
    """The ``j``-th channel of a multi-channel plot in its controller's colour, mixed with
    white (0 %, 35 %, 60 %, 75 %): the hue says the controller, the shade the channel."""
    w = (0.0, 0.35, 0.6, 0.75)[min(j, 3)]
    return tuple(int(round(c + (255 - c) * w)) for c in rgb)


def task_prefix(task: str) -> str:
    """Returns the entity path of a task's tab in the overview: ``/srv02_rigid/sine``
    (``/srv02_rigid/sine [noise]`` under a condition set)."""
    return "/" + "/".join(rr.escape_entity_path_part(p) for p in task.split("/"))


@dataclass(frozen=True)
class TaskView:
    """What one task's tab of the overview shows, JSON-able (a recording property, so
    that its blueprint can be rebuilt from the file alone, as a :class:`RunView`).

    ``controllers``: the task's runs in their order (their colours); ``scene``: the
    controllers whose last trial the 3D scene shows (empty: no scene); ``eye``: its
    camera, as :class:`RunView`'s; ``horizon``: a trial's length, s (every run's)."""

    task: str
    controllers: tuple[str, ...]
    horizon: float
    outputs: tuple[str, ...]
    inputs: tuple[str, ...]
    scene: tuple[str, ...] = ()
    eye: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    order: int = 0

    @property
    def prefix(self) -> str:
        return task_prefix(self.task)

    @property
    def title(self) -> str:
        return self.task

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> TaskView:
        d = json.loads(text)
        eye = d.get("eye")
        return cls(
            task=d["task"],
            controllers=tuple(d["controllers"]),
            horizon=float(d["horizon"]),
            outputs=tuple(d["outputs"]),
            inputs=tuple(d["inputs"]),
            scene=tuple(d.get("scene", ())),
            eye=None if eye is None else (tuple(eye[0]), tuple(eye[1])),
            order=int(d.get("order", 0)),
        )


def run_command(name: str, directory: str | Path | None = None) -> str:
    """The command that writes the own recording of the run ``name`` (``TASK/CONTROLLER``,
    ``TASK/CONTROLLER@CONDITION`` under a condition set)."""
    return f"ilc-mj report {directory or 'RESULTS_DIR'} --run-recordings --run {name}"


def _task_groups(
    runs: Sequence[tuple[Run, Scene | None]],
) -> list[tuple[str, list[tuple[Run, Scene | None]]]]:
    """The runs grouped by task (a ``task [condition]`` is its own), in order of first
    appearance."""
    out: dict[str, list[tuple[Run, Scene | None]]] = {}
    for run, scene in runs:
        out.setdefault(run.task, []).append((run, scene))
    return list(out.items())


def _score(run: Run) -> float:
    """How far a run's last trial is from converging (max over channels of max |e| over
    the tolerance; max |e| without one): the lowest is the task's best run. A run that
    diverged or ended diverging is never the best."""
    if not run.iterations or run.status in UNSTABLE:
        return np.inf
    last = run.max_error[-1]
    value = float(np.max(last / run.tolerance)) if run.tolerance else float(np.max(last))
    return value if np.isfinite(value) else np.inf


def _plotted(runs: Sequence[Run]) -> list[Run]:
    """The runs whose last trial a task's time plots show: those with a trial, on the
    first one's time grid (a task's runs share it; one that does not is left out of the
    time plots, not of the convergence plot or the summary)."""
    with_trials = [r for r in runs if r.iterations]
    if not with_trials:
        return []
    ref = with_trials[0]
    return [r for r in with_trials if r.t.shape == ref.t.shape and r.dt == ref.dt]


def _dashed(values: np.ndarray) -> np.ndarray:
    """``values`` (n, c) with the samples that make the gaps of a dashed line set to NaN."""
    out = np.array(values, dtype=float)
    gap = (np.arange(out.shape[0]) % DASH[1]) >= DASH[1] - DASH[0]
    gap[[0, -1]] = False  # the line reaches both ends of the horizon
    out[gap] = np.nan
    return out


class TaskLogger:
    """Logs one task's tab of the overview: its runs' last trials side by side.

    Entities under the task's prefix ``T`` (:func:`task_prefix`; ``<u>`` a unit, one view
    each), each one chunk: ``T/convergence/<u>`` (static, every controller's max |e| per
    iteration on a log scale), ``T/tracking/<u>`` (the reference, dashed black, and each
    controller's y), ``T/error/<u>`` (each controller's e and ± every tolerance),
    ``T/input/<u>`` (each controller's u), all of the last trial on ``sim_time``;
    ``T/scene/trials`` (each controller's last trial, its bodies in its colour: the best
    run's opaque, the others translucent; and the world's geoms); ``T/info``.
    """

    def __init__(self, task: str, runs: Sequence[tuple[Run, Scene | None]]):
        self.stream: rr.RecordingStream | None = None  # given to :meth:`log`
        self.task = task
        self.runs = [r for r, _ in runs]
        self.scenes = {r.controller: s for r, s in runs}
        self.prefix = task_prefix(task)
        first = self.runs[0]
        self.out_units = first.display_units()
        self.in_units = input_units(first.actuators)
        self.scale = first.display_scale()
        self.colours = {r.controller: controller_colour(i) for i, r in enumerate(self.runs)}
        self.scene = self._scene()

    def _names(self, run: Run, chans: Sequence[int], names: Sequence[str]) -> tuple[list[str], list]:
        """Series names and colours of ``run``'s channels ``chans`` (``names``)."""
        rgb = self.colours[run.controller]
        if len(chans) == 1:
            return [run.controller], [_rgba(rgb)]
        return [f"{n} {run.controller}" for n in names], [_rgba(_lighter(rgb, j)) for j in range(len(chans))]

    def _send(self, tail: str, t: np.ndarray, values: list[np.ndarray], style: dict[str, list]) -> None:
        """One plot's columns and style (first row) in one ``send_columns`` chunk."""
        columns = rr.SeriesLines.columns(
            names=style["names"],
            colors=np.array(style["colors"], dtype=np.uint8),
            widths=style["widths"],
            visible_series=style["visible"],
        )
        self.stream.send_columns(
            f"{self.prefix}/{tail}",
            indexes=[rr.TimeColumn("sim_time", duration=t)],
            columns=[
                *rr.Scalars.columns(scalars=np.concatenate(values, axis=1)),
                *first_row(columns, t.shape[0]),
            ],
        )

    def log_series(self) -> None:
        """The last trial of every plotted run: tracking and error per output unit, input
        per input unit. A run that diverged or ended diverging is logged but hidden
        (``visible_series``: its error would set the plots' scale; a click on its name in
        the plot's legend shows it, and so does its own recording)."""
        runs = _plotted(self.runs)
        if not runs:
            return
        ref = runs[0]
        stride = series_stride(ref.t.shape[0], ref.dt)
        t = ref.t[::stride]
        for unit, chans in _groups(self.out_units):
            outs = [ref.outputs[c] for c in chans]
            scale = self.scale[chans]
            for kind in ("tracking", "error"):
                style: dict[str, list] = {"names": [], "colors": [], "widths": [], "visible": []}
                values = []
                for run in runs:
                    data = run.y if kind == "tracking" else run.e
                    names, colours = self._names(run, chans, outs)
                    style["names"] += names
                    style["colors"] += colours
                    style["widths"] += [TRIAL_WIDTH] * len(names)
                    style["visible"] += [run.status not in UNSTABLE] * len(names)
                    values.append(data[-1][::stride][:, chans] * scale)
                if kind == "tracking":  # last: drawn over the controllers' lines, dashed
                    style["names"] += ["reference"] if len(chans) == 1 else [f"{o} reference" for o in outs]
                    style["colors"] += [_rgba(OVERVIEW_REFERENCE_COLOUR)] * len(chans)
                    style["widths"] += [2.0] * len(chans)
                    style["visible"] += [True] * len(chans)
                    values.append(_dashed(ref.y_d[0][::stride][:, chans] * scale))
                if kind == "error":
                    for tol in _tolerances(runs, scale[0]):
                        style["names"] += [
                            f"+tolerance {tol:.3g} {unit}".rstrip(),
                            f"−tolerance {tol:.3g} {unit}".rstrip(),
                        ]
                        style["colors"] += [_rgba(TOLERANCE_COLOUR)] * 2
                        style["widths"] += [1.0, 1.0]
                        style["visible"] += [True, True]
                        values.append(np.tile([tol, -tol], (t.shape[0], 1)))
                self._send(f"{kind}/{_slug(unit)}", t, values, style)
        for unit, chans in _groups(self.in_units):
            style = {"names": [], "colors": [], "widths": [], "visible": []}
            values = []
            for run in runs:
                names, colours = self._names(run, chans, [run.actuators[c] for c in chans])
                style["names"] += names
                style["colors"] += colours
                style["widths"] += [TRIAL_WIDTH] * len(names)
                style["visible"] += [run.status not in UNSTABLE] * len(names)
                values.append(run.u[-1][::stride][:, chans])
            self._send(f"input/{_slug(unit)}", t, values, style)

    def log_convergence(self) -> None:
        """One static log-scale plot per output unit (:func:`task_convergence_plot`)."""
        for unit, chans in _groups(self.out_units):
            path = f"{self.prefix}/convergence/{_slug(unit)}"
            plot = task_convergence_plot(self.runs, unit, chans, self.scale, self.colours)
            self.stream.log(path, *plot, static=True)

    def scene_runs(self) -> list[Run]:
        """The runs the 3D scene shows: every one whose last trial's poses were kept, on
        the first one's model (the same geoms)."""
        out, geometry = [], None
        for run in self.runs:
            scene = self.scenes.get(run.controller)
            if scene is None or run.iterations not in scene.trials:
                continue
            if geometry is None:
                geometry = scene.geometry
            if scene.geometry.geom_names == geometry.geom_names:
                out.append(run)
        return out

    def best(self) -> str | None:
        """The controller of the task's best run (:func:`_score`), None if none is."""
        scores = [(_score(r), i, r.controller) for i, r in enumerate(self.runs)]
        score, _, name = min(scores)
        return name if np.isfinite(score) else None

    def _scene(self) -> tuple[list[Run], Scene | None]:
        """The scene runs and their last trials' poses, subsampled to at most
        ``RECORDED_FRAMES`` on the shortest one's frames (keyed by rank: what the camera
        frames and :meth:`log_scene` logs)."""
        runs = self.scene_runs()
        if not runs:
            return [], None
        last = [self.scenes[r.controller].trials[r.iterations] for r in runs]
        m = min(p.t.shape[0] for p in last)
        every = max(1, -(-m // RECORDED_FRAMES))
        subs = {i: TrialPoses(p.t[:m:every], p.xpos[:m:every], p.xquat[:m:every]) for i, p in enumerate(last)}
        return runs, Scene(self.scenes[runs[0].controller].geometry, subs)

    def log_scene(self) -> None:
        """Every scene run's last trial and the world geoms in one entity and one chunk,
        ``scene/trials``: each frame's poses (every shape type side by side: each run's
        moving geoms, then the world's, which do not move), the sizes, colours and tip
        paths in the first row only (the viewer carries them forward, as a series' style:
        :class:`FirstRow`), so a tab's scene costs one chunk, not three."""
        runs, scene = self.scene
        if scene is None:
            return
        g = scene.geometry
        subs = scene.trials
        t = subs[0].t
        frames = t.shape[0]
        best = self.best()
        moving = _moving_geoms(g)
        world: dict[str, list[int]] = {k: [] for k in moving}
        for j in np.flatnonzero(g.geom_body == 0):
            world[_kind(g.geom_type[j])].append(int(j))
        still = TrialPoses(
            np.zeros(frames),
            np.zeros((frames, len(g.bodies), 3)),
            np.tile([1.0, 0, 0, 0], (frames, len(g.bodies), 1)),
        )
        columns: list[Any] = []
        for kind in moving:
            mv, wd = moving[kind], world[kind]
            if not mv and not wd:
                continue
            cols = [_pose_arrays(g, subs[i], kind, mv) for i in range(len(runs))] if mv else []
            if wd:
                cols.append(_pose_arrays(g, still, kind, wd))
            pos = np.concatenate([c[0] for c in cols], axis=1).reshape(-1, 3)  # frame-major
            quat = np.concatenate([c[1] for c in cols], axis=1).reshape(-1, 4)
            key = "translations" if kind == "capsules" else "centers"
            n = len(mv) * len(runs) + len(wd)
            columns += _shape_cls(kind).columns(**{key: pos, "quaternions": quat}).partition([n] * frames)
            colours = []
            for r in runs if mv else ():
                alpha = 1.0 if r.controller == best else OVERVIEW_ALPHA
                colours += [_rgba(self.colours[r.controller], alpha)] * len(mv)
            colours += [_rgba(np.round(g.geom_rgba[j, :3] * 255), float(g.geom_rgba[j, 3])) for j in wd]
            parts = ([_size_columns(g, kind, mv)] * len(runs) if mv else []) + (
                [_size_columns(g, kind, wd)] if wd else []
            )
            sizes = {
                k: v if isinstance(v, str) else np.concatenate([np.asarray(p[k]) for p in parts])
                for k, v in parts[0].items()
            }
            columns += first_row(_shape_cls(kind).columns(**sizes, colors=colours), frames)
        paths = [(r.controller, _tip_path(g, subs[i])) for i, r in enumerate(runs)]
        paths = [(c, p) for c, p in paths if p is not None]
        if paths:
            strips = rr.LineStrips3D.columns(
                strips=[p for _, p in paths], colors=[_rgba(self.colours[c]) for c, _ in paths], radii=[-1.5]
            )
            columns += first_row(strips, frames)
        if columns:
            self.stream.send_columns(
                f"{self.prefix}/scene/trials",
                indexes=[rr.TimeColumn("sim_time", duration=t)],
                columns=columns,
            )

    def log_info(self, directory: str | Path | None, names: dict[str, str] | None = None) -> None:
        """The task's summary (:func:`task_summary_markdown`), a TextDocument ``T/info``."""
        text = task_summary_markdown(self.task, self.runs, self.best(), self.scene[0], directory, names)
        self.stream.log(
            f"{self.prefix}/info", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True
        )

    def log(
        self,
        stream: rr.RecordingStream,
        directory: str | Path | None = None,
        names: dict[str, str] | None = None,
    ) -> None:
        """Logs the task's tab into ``stream`` (its :meth:`view` registered by the caller);
        ``directory`` and ``names`` (controller -> run name) for the summary's command."""
        self.stream = stream
        self.log_convergence()
        self.log_series()
        self.log_scene()
        self.log_info(directory, names)

    def view(self, order: int) -> TaskView:
        """The tab's :class:`TaskView` (its camera framed on the scene runs' last trials)."""
        first = self.runs[0]
        runs, scene = self.scene
        return TaskView(
            task=self.task,
            controllers=tuple(r.controller for r in self.runs),
            horizon=round(first.t.shape[0] * first.dt, 9),
            outputs=tuple(u for u, _ in _groups(self.out_units)),
            inputs=tuple(u for u, _ in _groups(self.in_units)),
            scene=tuple(r.controller for r in runs),
            eye=None if scene is None else camera(scene),
            order=order,
        )


def _tolerances(runs: Sequence[Run], scale: float) -> list[float]:
    """The distinct tolerances of ``runs`` in display units (a task's controllers may
    have their own: the thesis' PD-type 0.6°, adaptive-type 0.35°), largest first."""
    return sorted(
        {round(float(r.tolerance * scale), 12) for r in runs if r.tolerance is not None}, reverse=True
    )


#: The region a task's convergence plot shows (its own 2D units): the box, the labels left
#: and below it, the legend right of it.
OVERVIEW_PLOT_H = 280.0  # a task's convergence plot: taller than a run's (a grid cell is)
CONVERGENCE_FRAME = ((-50.0, -12.0), (PLOT_W + 170.0, OVERVIEW_PLOT_H + 22.0))
LEGEND_DX = 85.0  # the legend's labels are centred this far right of the box


def task_convergence_plot(
    runs: Sequence[Run], unit: str, chans: Sequence[int], scale: np.ndarray, colours: dict[str, Sequence[int]]
) -> list[Any]:
    """Returns the static 2D archetypes of a log-scale plot of each run's max |e| per
    iteration (the largest over the output channels ``chans``, display units): a line and
    dots per controller in its colour, decade grid lines, every tolerance (dashed) and a
    legend right of the box (each controller and its last max |e|). As
    :func:`convergence_plot`: x iteration 1..K (the longest run) across ``PLOT_W``, y down
    the screen, a LineStrips2D and a Points2D of one entity: one static chunk."""
    chans = list(chans)
    curves = {
        r.controller: np.max(r.max_error[:, chans] * scale[chans], axis=1) if r.iterations else np.zeros(0)
        for r in runs
    }
    tols = _tolerances(runs, float(scale[chans[0]]))
    k = max((c.shape[0] for c in curves.values()), default=1)
    vals = np.concatenate([*curves.values(), tols])
    top, bot = _decades(vals)

    def xy(i, v) -> np.ndarray:
        x = np.asarray(i, float) * (PLOT_W / max(k - 1, 1))
        lv = np.log10(np.clip(np.nan_to_num(np.asarray(v, float), nan=10.0**top), 10.0**bot, 10.0**top))
        return np.stack([x, OVERVIEW_PLOT_H * (top - lv) / (top - bot)], axis=-1)

    grey, dark = [170, 170, 170, 255], [80, 80, 80, 255]
    decades = np.arange(bot, top + 1)
    ys = OVERVIEW_PLOT_H * (top - decades) / (top - bot)
    strips = [np.array([[0.0, y], [PLOT_W, y]]) for y in ys]
    s_col, s_rad = [dark] * len(ys), [-0.5] * len(ys)
    it = np.arange(k)
    at = [[-4.0, y] for y in ys] + [[x, OVERVIEW_PLOT_H + 10.0] for x in xy(it, np.ones(k))[:, 0]]
    # every other decade named when there are many (the labels keep their pixel size)
    step = 1 if len(decades) <= 6 else 2
    text = [f"{10.0**d:g} {unit}".rstrip() if (top - d) % step == 0 else "" for d in decades]
    text += [str(i + 1) if k <= 15 or i % 5 == 4 or i == 0 else "" for i in it]
    l_col = [grey] * len(at)
    rows = len(runs) + len(tols)
    row = min(OVERVIEW_PLOT_H / 5, (OVERVIEW_PLOT_H + 10.0) / max(rows - 1, 1))
    legend_x = PLOT_W + LEGEND_DX  # a label is centred on its point
    dots, d_col = [], []
    for j, r in enumerate(runs):
        c = _rgba(colours[r.controller])
        curve = curves[r.controller]
        if curve.shape[0]:
            pts = xy(np.arange(curve.shape[0]), curve)
            strips.append(pts)
            s_col.append(c)
            s_rad.append(-1.5)
            dots += [p + _DOT for p in pts]
            d_col += [c] * len(pts)
        # the name alone (its last max |e| is in the summary): the labels keep their size
        # in pixels however small the view, and a grid cell is a third of the window wide
        at.append([legend_x, j * row])
        text.append(r.controller if curve.shape[0] else f"{r.controller} (no trial)")
        l_col.append(c)
    for i, tol in enumerate(tols):
        y = float(xy([0], [tol])[0, 1])
        dashes = _dashes(y)
        strips += dashes
        s_col += [_rgba(TOLERANCE_COLOUR)] * len(dashes)
        s_rad += [-1.0] * len(dashes)
        at.append([legend_x, (len(runs) + i) * row])
        text.append(f"tol. {tol:.3g} {unit}".rstrip())
        l_col.append(_rgba(TOLERANCE_COLOUR))
    strips += dots
    s_col += d_col
    s_rad += [-3.0] * len(dots)
    keep = [i for i, t in enumerate(text) if t]
    # Two invisible points at the corners of the region to show (the box, its labels and
    # the legend): the view frames its data, so it needs no visual bounds of its own (one
    # blueprint chunk less per plot).
    corners = [list(c) for c in CONVERGENCE_FRAME]
    return [
        rr.LineStrips2D(strips, colors=s_col, radii=s_rad),
        rr.Points2D(
            [at[i] for i in keep] + corners,
            colors=[l_col[i] for i in keep] + [[0, 0, 0, 0]] * 2,
            radii=[-1.0],
            labels=[text[i] for i in keep] + ["", ""],
            show_labels=True,
        ),
    ]


def task_summary_markdown(
    task: str,
    runs: Sequence[Run],
    best: str | None,
    scene_runs: Sequence[Run],
    directory: str | Path | None = None,
    names: dict[str, str] | None = None,
) -> str:
    """A task's summary: a table of its controllers (status, converged at, max |e| of
    the first and the last trial per output unit, with units), what the 3D scene shows and
    the command that writes one run's own recording (``names``: controller -> the run's
    name as ``ilc-mj report --run`` takes it; default ``task/controller``)."""
    first = runs[0]
    units, scale = first.display_units(), first.display_scale()
    groups = _groups(units)
    head = ["controller", "status", "converged at"]
    for _, chans in groups:
        what = ", ".join(first.outputs[c] for c in chans)
        head += [f"max \\|e\\| {what}: trial 1", "last (trial)"]
    by_tol: dict[str, list[str]] = {}
    for r in runs:
        if r.tolerance is not None:
            by_tol.setdefault(f"{r.tolerance * scale[0]:.3g} {units[0]}", []).append(r.controller)
    tols = "; ".join(f"{k} ({', '.join(v)})" if len(by_tol) > 1 else k for k, v in by_tol.items())
    lines = [
        f"### {task}",
        "",
        "Plots and 3D: each controller's **last trial**, coloured by controller; the "
        "convergence plot: every trial (the largest max |e| over a unit's channels)"
        + (f"; converged at: the first trial within the tolerance from then on, {tols}." if tols else "."),
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * 3 + "---:|" * (2 * len(groups)),
    ]
    for r in runs:
        conv = "–" if r.tolerance is None else str(r.converged_at) if r.converged_at is not None else "no"
        row = [r.controller, r.status, conv]
        for u, chans in groups:
            mx = r.max_error[:, chans] * scale[chans] if r.iterations else None
            row += (
                ["–", "–"]
                if mx is None
                else [f"{mx[0].max():.4g} {u}", f"{mx[-1].max():.4g} {u} ({r.iterations})"]
            )
        lines.append("| " + " | ".join(row) + " |")
    hidden = [r for r in runs if r.status in UNSTABLE]
    if hidden:
        which = ", ".join(f"{r.controller} ({r.status})" for r in hidden)
        lines += [
            "",
            f"Hidden in the time plots (its error would set their scale; click its name in a plot's "
            f"legend to show it; its own recording shows it too): {which}.",
        ]
    if scene_runs:
        shown = ", ".join(r.controller for r in scene_runs)
        how = (
            f"**{best}** (lowest last max |e| over its tolerance) opaque, the others translucent"
            if best is not None
            else "all translucent (every run diverged)"
        )
        lines += ["", f"3D: the last trial of {shown}; {how}."]
    example = runs[0].controller
    name = (names or {}).get(example, f"{task}/{example}")
    lines += [
        "",
        "One run in detail (trials 1, 2 and the last, its signals and metrics per iteration, "
        f"earlier trials as ghosts in 3D), any controller in place of `{example}`: "
        f"`{run_command(name, directory)}` writes `recordings/<run>.rrd` in the results "
        "directory and prints its path.",
    ]
    return "\n".join(lines)


def overview_container(view: TaskView, name: str | None = None) -> rrb.Container:
    """Returns the layout of one task's tab, one grid of three columns: per output unit a
    row of its convergence plot, tracking and error (the last trial of every controller),
    then the 3D scene, the input per input unit and the summary. One container, not
    nested ones: every container is a blueprint chunk, and a viewer's load time grows
    with the chunks (a bench has about 35 tabs)."""
    p = view.prefix

    def ts(tail: str, title: str) -> rrb.TimeSeriesView:
        # No x axis of its own: it fits the data, the task's horizon (see run_container).
        # The legend as it is: hiding it (a line per controller and channel, up to 14
        # entries, covers part of the plot) is a view property, one blueprint chunk per
        # plot: 130 in a bench, which made the overview load in 36-40 s against 25-30 s
        # (back to back, load 4-5).
        return rrb.TimeSeriesView(origin=f"{p}/{tail}", name=title)

    cells: list[Any] = []
    for u in view.outputs:
        # no visual bounds of their own either: the plot frames itself (CONVERGENCE_FRAME)
        cells.append(
            rrb.Spatial2DView(origin=f"{p}/convergence/{_slug(u)}", name=f"max|e| per iteration [{u}], log")
        )
        cells.append(ts(f"tracking/{_slug(u)}", with_unit("tracking y_d, y, last trial", u)))
        cells.append(ts(f"error/{_slug(u)}", with_unit("error e = y_d − y, last trial", u)))
    if view.scene:
        eye = None
        if view.eye is not None:
            eye = rrb.EyeControls3D(
                kind="Orbital", position=view.eye[0], look_target=view.eye[1], eye_up=[0, 0, 1]
            )
        cells.append(
            rrb.Spatial3DView(
                origin=f"{p}/scene", name="scene: each controller's last trial", eye_controls=eye
            )
        )
    for u in view.inputs:
        cells.append(ts(f"input/{_slug(u)}", with_unit("input u, last trial", u)))
    cells.append(rrb.TextDocumentView(origin=f"{p}/info", name="summary"))
    return rrb.Grid(*cells, grid_columns=3, name=name or view.title)


def overview_blueprint(views: Sequence[TaskView], active: str | None = None) -> rrb.Blueprint:
    """Returns the overview's layout: tabs plant > task (a level with one entry left out),
    ``active`` (a task, ``task [condition]``, or its entity path) selected, else the
    first; the ``sim_time`` timeline selected."""
    views = sorted(views, key=lambda v: v.order)
    chosen = find_view(views, active) or views[0]
    tree: dict[str, list[TaskView]] = {}
    for v in views:
        tree.setdefault(v.task.partition("/")[0], []).append(v)
    plants = []
    for plant, tasks in tree.items():
        items = [(v.task, overview_container(v, v.task.partition("/")[2] or v.task)) for v in tasks]
        if len(items) == 1:
            plants.append((plant, overview_container(tasks[0], tasks[0].task)))
            continue
        keys = [k for k, _ in items]
        pick = chosen.task if chosen.task in keys else keys[0]
        plants.append((plant, rrb.Tabs(*(c for _, c in items), active_tab=keys.index(pick), name=plant)))
    if len(plants) == 1:
        body = plants[0][1]
    else:
        keys = [k for k, _ in plants]
        body = rrb.Tabs(*(c for _, c in plants), active_tab=keys.index(chosen.task.partition("/")[0]))
    # The blueprint and selection panels closed: a third of the window more for the views
    # (a tab's grid is three views wide); the time panel as a bar (sim_time, play).
    return rrb.Blueprint(
        body,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline="sim_time", state="collapsed"),
    )


def write_overview(
    path: str | Path | None,
    runs: Sequence[tuple[Run, Scene | None]],
    recording_id: str,
    *,
    directory: str | Path | None = None,
    names: Sequence[str] | None = None,
    spawn: bool = False,
    connect: str | None = None,
) -> Path | None:
    """Logs finished runs into one overview recording: a tab per task, its controllers'
    last trials side by side (:class:`TaskLogger`); the ``.rrd`` file ``path`` (written
    atomically; returned), or a spawned viewer / the gRPC address ``connect``.
    ``directory``: the results directory the summaries' ``ilc-mj report … --run`` names;
    ``names``: each run's name there (default ``task/controller``), in ``runs``' order.

    A file gets its one blueprint first (the cameras are worked out from the scenes
    before anything is logged), so no scratch copy is made."""
    sink = {"spawn": True} if spawn else {"connect": connect} if connect is not None else {}
    by_run = {id(r): n for (r, _), n in zip(runs, names or [], strict=False)}
    loggers = [TaskLogger(task, items) for task, items in _task_groups(runs)]
    views = [lg.view(i) for i, lg in enumerate(loggers)]
    with Recording(
        recording_id, path=path, blueprint=overview_blueprint(views), final=not sink, **sink
    ) as rec:
        for logger, view in zip(loggers, views, strict=True):
            logger.log(
                rec.stream, directory, {r.controller: by_run[id(r)] for r in logger.runs} if names else None
            )
            _VIEWS.setdefault(rec.stream, {})[view.title] = view
    return None if path is None else Path(path)


def recording_contents(path: str | Path) -> dict[str, list[str]]:
    """Reads an ``.rrd`` back with rerun's own reader: {"entities": [...], "timelines": [...]}
    of its (first) recording."""
    store = rr.chunk.RrdReader(str(path)).store()
    schema = store.schema()
    return {
        "entities": sorted(schema.entity_paths()),
        "timelines": sorted(c.name for c in schema.index_columns()),
    }
