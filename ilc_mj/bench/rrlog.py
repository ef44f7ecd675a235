"""Rerun logging of runs: time series as columns, per-iteration metrics, a 3D scene.

Logging is optional: nothing in control depends on it. A recording is written headless
to an ``.rrd`` file by default (:func:`open_recording` with a path); ``spawn=True`` or
``connect=ADDR`` stream it to a viewer instead.

Timelines: ``iteration`` (sequence, trials from 1) and ``sim_time`` (duration, s from the
start of the trial). Entities of one run, under ``/<task>/<controller>`` (e.g.
``/srv02_rigid/sine/pd``):

``trials/<iii>/y_d``, ``y``, ``e``  Scalars, one series per output channel (deg for angles)
``trials/<iii>/u``                  Scalars, one series per actuator (V, N)
``trials/<iii>/<signal>``           the controller's own signals (``s`` …)
``metrics/max_abs_error``, ``metrics/rms_error``, ``metrics/max_abs_input``,
``metrics/tolerance``               one row per iteration (``iteration`` timeline only)
``scene/trial_<iii>/<body>``        Transform3D per body (MuJoCo ``xpos``/``xquat``) with its
                                    geoms below it as static boxes / capsules / spheres
                                    (trials before the last drawn translucent)
``info``                            a TextDocument: the run's summary

A trial's series are sent once per trial with ``send_columns`` (never per step), with
both timelines. To keep a recording of the whole benchmark small they are decimated by an
integer stride to about ``SERIES_RATE_HZ`` (at least ``MIN_SAMPLES``, at most
``MAX_SAMPLES`` per trial); the saved ``.npz`` keeps every sample and the metrics come
from it. The scene is sampled at ``SCENE_RATE_HZ`` (at most ``MAX_FRAMES`` per trial) by
:class:`SceneRecorder`, an environment wrapper, for the trials it is asked to keep (by
default 1, 2 and the last, as in the figures).
"""

from __future__ import annotations

import os
from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ilc_mj.env import make
from ilc_mj.run.results import Run, atomic_write

APPLICATION_ID = "ilc_mj"
SERIES_RATE_HZ = 20.0  # recorded samples per second of trial time (decimated)
MIN_SAMPLES = 400  # … but never fewer per trial (short trials keep more detail)
MAX_SAMPLES = 1000  # … nor more
SCENE_RATE_HZ = 25.0  # body poses per second of trial time
MAX_FRAMES = 400  # … at most, per trial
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
        atomic_write(path, lambda f: np.savez_compressed(f, **arrays))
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
        self._done: dict[int, TrialPoses] = {}

    def _recording(self) -> bool:
        return self.keep is None or self.trial in self.keep

    def _sample(self) -> None:
        data = self._env.physics.data
        ids = self.geometry.bodies
        self._samples.append((float(data.time), np.array(data.xpos[ids]), np.array(data.xquat[ids])))

    def _current(self) -> TrialPoses | None:
        if not self._samples:
            return None
        t, xpos, xquat = zip(*self._samples, strict=True)
        return TrialPoses(np.array(t), np.stack(xpos), np.stack(xquat))

    def reset(self):
        current = self._current()
        if current is not None:
            self._done[self.trial] = current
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

    def poses(self, trial: int) -> TrialPoses | None:
        """Returns the poses of ``trial`` if it was kept (the running trial included)."""
        return self._current() if trial == self.trial else self._done.get(trial)

    def scene(self) -> Scene:
        """Returns the geometry and the poses of every kept trial so far."""
        trials = dict(self._done)
        current = self._current()
        if current is not None:
            trials[self.trial] = current
        return Scene(self.geometry, trials)

    def __getattr__(self, name):
        return getattr(self._env, name)


# --- recordings ------------------------------------------------------------------------------


class Recording:
    """A rerun RecordingStream with one sink: an ``.rrd`` file (written atomically: to a
    temporary file renamed into place by :meth:`close`), a spawned viewer, or a gRPC
    address. Use as a context manager."""

    def __init__(
        self,
        recording_id: str,
        *,
        path: str | Path | None = None,
        spawn: bool = False,
        connect: str | None = None,
        blueprint: rrb.Blueprint | None = None,
    ):
        if sum([path is not None, spawn, connect is not None]) != 1:
            raise ValueError("Recording: give exactly one of path, spawn, connect")
        self.stream = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id, send_properties=True)
        self.stream.set_log_time_enabled(False)
        self.stream.set_log_tick_enabled(False)
        self.path = None if path is None else Path(path)
        self._tmp: Path | None = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
            self.stream.save(self._tmp, default_blueprint=blueprint)
        elif spawn:
            self.stream.spawn(default_blueprint=blueprint)
        else:
            self.stream.connect_grpc(connect or None, default_blueprint=blueprint)

    def send_blueprint(self, blueprint: rrb.Blueprint) -> None:
        """Makes ``blueprint`` the recording's layout."""
        self.stream.send_blueprint(blueprint, make_active=True, make_default=True)

    def close(self, keep: bool = True) -> Path | None:
        """Flushes and closes the sink; a file is renamed into place (or deleted when
        ``keep`` is false). Returns the file path, if any."""
        try:
            self.stream.flush()
        finally:
            self.stream.disconnect()
        if self._tmp is None:
            return None
        if keep:
            os.replace(self._tmp, self.path)
            return self.path
        if self._tmp.exists():
            self._tmp.unlink()
        return None

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(keep=exc_type is None)


def series_stride(n: int, dt: float) -> int:
    """Returns the decimation stride of a trial of ``n`` samples of ``dt`` s in a
    recording: about ``SERIES_RATE_HZ``, between ``MIN_SAMPLES`` and ``MAX_SAMPLES``."""
    target = min(max(round(n * dt * SERIES_RATE_HZ), MIN_SAMPLES), MAX_SAMPLES)
    return max(1, -(-n // target))


def _series_names(run: Run, kind: str) -> list[str]:
    if kind == "u":
        return list(run.actuators)
    unit = ["deg" if a else "" for a in run.angular]
    return [f"{o} [{u}]" if u else o for o, u in zip(run.outputs, unit, strict=True)]


class RunLogger:
    """Logs one run into a recording, trial by trial: :meth:`log_trial` after each trial
    (live) or :meth:`log_run` for a finished run (from saved results)."""

    def __init__(
        self, stream: rr.RecordingStream, run: Run, geometry: SceneGeometry | None, full_rate: bool = False
    ):
        self.stream = stream
        self.prefix = entity_prefix(run.task, run.controller)
        self.full_rate = full_rate
        self.geometry = geometry
        self._static_done = False
        self._series_done: set[str] = set()
        self._meta(run)

    def _meta(self, run: Run) -> None:
        self.outputs, self.actuators, self.angular = run.outputs, run.actuators, run.angular
        self.scale = run.display_scale()

    def _log_static(self, run: Run) -> None:
        if self._static_done:
            return
        s = self.stream
        p = self.prefix
        s.log(f"{p}/metrics/max_abs_error", rr.SeriesLines(names=_series_names(run, "e")), static=True)
        s.log(f"{p}/metrics/rms_error", rr.SeriesLines(names=_series_names(run, "e")), static=True)
        s.log(f"{p}/metrics/max_abs_input", rr.SeriesLines(names=_series_names(run, "u")), static=True)
        s.log(f"{p}/metrics/tolerance", rr.SeriesLines(names=["tolerance"], colors=[[0, 0, 0]]), static=True)
        s.log(f"{p}/scene", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        if self.geometry is not None:
            # The world body's geoms (a housing, a stand) do not move: log them once.
            _log_geoms(s, f"{p}/scene/world", self.geometry, 0)
        self._static_done = True

    def log_trial(self, run: Run, trial: int, poses: TrialPoses | None = None, faded: bool = False) -> None:
        """Logs trial ``trial`` (from 1) of ``run``: its series, metrics and scene
        (``faded``: its bodies drawn translucent, to set earlier trials off the last)."""
        self._log_static(run)
        s = self.stream
        k = trial - 1
        n = run.t.shape[0]
        stride = 1 if self.full_rate else series_stride(n, run.dt)
        t = run.t[::stride]
        m = t.shape[0]
        indexes = [
            rr.TimeColumn("iteration", sequence=np.full(m, trial, dtype=np.int64)),
            rr.TimeColumn("sim_time", duration=t),
        ]
        base = f"{self.prefix}/trials/{trial:03d}"
        series: dict[str, tuple[np.ndarray, list[str]]] = {
            "y_d": (run.y_d[k] * self.scale, _series_names(run, "e")),
            "y": (run.y[k] * self.scale, _series_names(run, "e")),
            "e": (run.e[k] * self.scale, _series_names(run, "e")),
            "u": (run.u[k], _series_names(run, "u")),
        }
        for name, data in run.signals.items():
            if data.shape[0] > k:
                width = data.shape[-1]
                series[name] = (data[k], [name] if width == 1 else [f"{name}[{c}]" for c in range(width)])
        for name, (data, labels) in series.items():
            path = f"{base}/{name}"
            s.log(path, rr.SeriesLines(names=labels), static=True)
            s.send_columns(
                path, indexes=indexes, columns=rr.Scalars.columns(scalars=np.asarray(data)[::stride])
            )
        self._log_metrics(run, trial)
        if poses is not None and self.geometry is not None:
            self._log_scene(trial, poses, faded)

    def _log_metrics(self, run: Run, trial: int) -> None:
        k = trial - 1
        index = [rr.TimeColumn("iteration", sequence=[trial])]
        p = f"{self.prefix}/metrics"
        values = {
            "max_abs_error": run.max_error[k : k + 1] * self.scale,
            "rms_error": run.rms_error[k : k + 1] * self.scale,
            "max_abs_input": run.max_input[k : k + 1],
        }
        if run.tolerance is not None:
            tol = run.tolerance * (180.0 / np.pi if all(run.angular) else 1.0)
            values["tolerance"] = np.array([[tol]])
        for name, data in values.items():
            self.stream.send_columns(f"{p}/{name}", indexes=index, columns=rr.Scalars.columns(scalars=data))

    def _log_scene(self, trial: int, poses: TrialPoses, faded: bool = False) -> None:
        g = self.geometry
        base = f"{self.prefix}/scene/trial_{trial:03d}"
        every = max(1, -(-poses.t.shape[0] // MAX_FRAMES))
        t = poses.t[::every]
        m = t.shape[0]
        indexes = [
            rr.TimeColumn("iteration", sequence=np.full(m, trial, dtype=np.int64)),
            rr.TimeColumn("sim_time", duration=t),
        ]
        for j, body in enumerate(g.bodies):
            path = f"{base}/{rr.escape_entity_path_part(g.body_names[body])}"
            self.stream.send_columns(
                path,
                indexes=indexes,
                columns=rr.Transform3D.columns(
                    translation=poses.xpos[::every, j], quaternion=_xyzw(poses.xquat[::every, j])
                ),
            )
            _log_geoms(self.stream, path, g, int(body), alpha=0.35 if faded else 1.0)

    def log_run(self, run: Run, scene: Scene | None = None) -> None:
        """Logs every trial of a finished run (the scene for the trials it has)."""
        for trial in range(1, run.iterations + 1):
            poses = None if scene is None else scene.trials.get(trial)
            self.log_trial(run, trial, poses, faded=trial < run.iterations)
        self.log_info(run)

    def log_info(self, run: Run) -> None:
        """Logs the run's summary as a markdown TextDocument at ``<prefix>/info``."""
        conv = run.converged_at
        scale = run.display_scale()
        lines = [
            f"## {run.task} · {run.controller} ({run.law})",
            "",
            f"status: {run.status}" + (f" ({run.message})" if run.message else ""),
            f"iterations: {run.iterations}",
            f"converged at: {conv if conv is not None else 'not converged'}",
        ]
        if run.iterations:
            lines.append(
                "final max |e|: "
                + ", ".join(
                    f"{o} {v:.4g}" for o, v in zip(run.outputs, run.max_error[-1] * scale, strict=True)
                )
            )
        self.stream.log(
            f"{self.prefix}/info",
            rr.TextDocument("\n".join(lines), media_type=rr.MediaType.MARKDOWN),
            static=True,
        )


def _log_geoms(
    stream: rr.RecordingStream, path: str, g: SceneGeometry, body: int, alpha: float = 1.0
) -> None:
    """Logs the static geoms of ``body`` under ``path`` (in the body frame); ``alpha``
    scales their opacity."""
    for j in np.flatnonzero(g.geom_body == body):
        name = rr.escape_entity_path_part(g.geom_names[j])
        gtype, size = int(g.geom_type[j]), g.geom_size[j]
        pos, quat = g.geom_pos[j], g.geom_quat[j]
        rgba = g.geom_rgba[j] * np.array([1.0, 1.0, 1.0, alpha])
        colour = np.clip(np.round(rgba * 255), 0, 255).astype(np.uint8)
        xyzw = _xyzw(quat)[None]
        if gtype == _GEOM_BOX:
            arch: Any = rr.Boxes3D(
                half_sizes=[size], centers=[pos], quaternions=xyzw, colors=[colour], fill_mode="solid"
            )
        elif gtype in (_GEOM_SPHERE, _GEOM_ELLIPSOID):
            half = [size[0]] * 3 if gtype == _GEOM_SPHERE else size
            arch = rr.Ellipsoids3D(
                half_sizes=[half], centers=[pos], quaternions=xyzw, colors=[colour], fill_mode="solid"
            )
        elif gtype == _GEOM_CAPSULE:
            # rerun's capsule runs from (0,0,0) to (0,0,length); MuJoCo's is centred.
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, np.asarray(quat, dtype=float))
            start = pos - rot.reshape(3, 3) @ np.array([0.0, 0.0, size[1]])
            arch = rr.Capsules3D(
                lengths=[2 * size[1]],
                radii=[size[0]],
                translations=[start],
                quaternions=xyzw,
                colors=[colour],
            )
        elif gtype == _GEOM_CYLINDER:
            arch = rr.Cylinders3D(
                lengths=[2 * size[1]], radii=[size[0]], centers=[pos], quaternions=xyzw, colors=[colour]
            )
        else:  # meshes, height fields: their bounding box
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, np.asarray(quat, dtype=float))
            centre = pos + rot.reshape(3, 3) @ g.geom_aabb[j, :3]
            arch = rr.Boxes3D(
                half_sizes=[g.geom_aabb[j, 3:]], centers=[centre], quaternions=xyzw, colors=[colour]
            )
        stream.log(f"{path}/{name}", arch, static=True)


# --- blueprints ------------------------------------------------------------------------------


def run_blueprint(
    task: str, controller: str, shown: Sequence[int], signals: Sequence[str] = (), scene: bool = True
) -> rrb.Container:
    """Returns the layout of one run: scene, per-iteration metrics and summary on the
    left; tracking, error, input (and controller signals) at trials ``shown`` on the
    right."""
    p = entity_prefix(task, controller)
    first = shown[0] if shown else 1

    def trials(name: str, with_ref: bool = False) -> list[str]:
        out = [f"+ $origin/trials/{i:03d}/{name}" for i in shown]
        return ([f"+ $origin/trials/{first:03d}/y_d"] if with_ref else []) + out

    right = [
        rrb.TimeSeriesView(origin=p, contents=trials("y", True), name="tracking y_d, y"),
        rrb.TimeSeriesView(origin=p, contents=trials("e"), name="error e"),
        rrb.TimeSeriesView(origin=p, contents=trials("u"), name="input u"),
    ]
    right += [rrb.TimeSeriesView(origin=p, contents=trials(name), name=f"signal {name}") for name in signals]
    left: list[Any] = []
    if scene:
        left.append(rrb.Spatial3DView(origin=f"{p}/scene", name="scene"))
    left.append(rrb.TimeSeriesView(origin=f"{p}/metrics", name="per iteration"))
    left.append(rrb.TextDocumentView(origin=f"{p}/info", name="summary"))
    shares = [3, 2, 1] if scene else [2, 1]
    return rrb.Horizontal(
        rrb.Vertical(*left, row_shares=shares),
        rrb.Vertical(*right),
        column_shares=[2, 3],
        name=f"{task} · {controller}",
    )


def blueprint(runs: Iterable[Run], scene: bool = True) -> rrb.Blueprint:
    """Returns the layout of a recording: one tab per run (trials 1, 2 and last shown),
    the ``sim_time`` timeline selected."""
    tabs = [
        run_blueprint(r.task, r.controller, scene_trials(r.iterations), tuple(r.signals), scene) for r in runs
    ]
    return _wrap(tabs)


def _wrap(tabs: Sequence[rrb.Container]) -> rrb.Blueprint:
    body = tabs[0] if len(tabs) == 1 else rrb.Tabs(*tabs)
    return rrb.Blueprint(body, rrb.TimePanel(timeline="sim_time"), collapse_panels=False)


class LiveRun:
    """Logs a run trial by trial while it runs (``ilc-mj run --rrd/--spawn/--connect``).

    Pass :attr:`env` (the task's environment wrapped in a :class:`SceneRecorder` that
    keeps every trial) and :meth:`on_trial` to ``run_controller``; :meth:`close` at the
    end (an ``.rrd`` is renamed into place only then).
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
    ):
        self.env = SceneRecorder(make(spec), trials=None)
        self.task, self.controller = spec.name, controller
        self.recording = Recording(
            recording_id or f"{spec.name}/{controller}", path=path, spawn=spawn, connect=connect
        )
        self.logger: RunLogger | None = None
        self.logged = 0

    def on_trial(self, run: Run) -> None:
        """Logs the trials of ``run`` not logged yet (called after every trial)."""
        if self.logger is None:
            self.logger = RunLogger(self.recording.stream, run, self.env.geometry)
        for trial in range(self.logged + 1, run.iterations + 1):
            self.logger.log_trial(run, trial, self.env.poses(trial))
            self.logged = trial
        shown = [i for i in (1, 2, run.iterations) if i <= run.iterations]
        self.recording.send_blueprint(
            _wrap([run_blueprint(self.task, self.controller, sorted(set(shown)), tuple(run.signals))])
        )

    def close(self, run: Run | None = None, keep: bool = True) -> Path | None:
        """Logs the run's summary and closes the recording; returns the ``.rrd`` path."""
        if run is not None:
            if self.logger is None:
                self.logger = RunLogger(self.recording.stream, run, self.env.geometry)
            self.logger.log_info(run)
        return self.recording.close(keep=keep)


def write_recording(path: str | Path, runs: Sequence[tuple[Run, Scene | None]], recording_id: str) -> Path:
    """Logs finished runs (with their scenes) into one ``.rrd`` file, atomically."""
    bp = blueprint([r for r, _ in runs], scene=any(s is not None for _, s in runs))
    with Recording(recording_id, path=path, blueprint=bp) as rec:
        for run, scene in runs:
            RunLogger(rec.stream, run, None if scene is None else scene.geometry).log_run(run, scene)
    return Path(path)


def recording_contents(path: str | Path) -> dict[str, list[str]]:
    """Reads an ``.rrd`` back with rerun's own reader: {"entities": [...], "timelines": [...]}
    of its (first) recording."""
    store = rr.chunk.RrdReader(str(path)).store()
    schema = store.schema()
    return {
        "entities": sorted(schema.entity_paths()),
        "timelines": sorted(c.name for c in schema.index_columns()),
    }
