"""The one result type, :class:`Run`, and how it is saved and loaded.

A run is K trials of one controller on one task. Arrays are (trial, time, channel):
``y_d``, ``y``, ``e`` (K, N, n_outputs), ``u`` (K, N, n_actions), each controller
signal (K, N, c); ``t`` is (N,) — sample k at t_k = k·Δ (see ``ilc_mj.env.tracking``).

On disk a run is ``<stem>.json`` (summary: identity, metrics, status; readable and
diffable) beside ``<stem>.npz`` (compressed arrays). Both are written atomically
(a temporary file renamed into place), so no half-written file is ever left.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.metadata as md
import json
import os
import platform
import subprocess
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ilc_mj.config import OVERRIDE
from ilc_mj.env import references
from ilc_mj.errors import IlcError
from ilc_mj.resources import tasks_dir
from ilc_mj.run import metrics

FORMAT = 1


def savez_fast(file, **arrays: np.ndarray) -> None:
    """Writes ``arrays`` to ``file`` as ``np.savez_compressed`` does (a zip of ``.npy``
    members, deflated; ``np.load`` reads it), at zlib level 1 instead of 6: on the bench's
    runs the files come out the same size within ~1 % for a third less CPU."""
    with zipfile.ZipFile(file, mode="w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        for name, value in arrays.items():
            with zf.open(f"{name}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()  # what open() would give; mkstemp's files are 0600


def atomic_write(path: Path, write, sync: bool = True) -> None:
    """Calls ``write(file)`` on a temporary file beside ``path``, then renames it there.
    ``sync=False`` skips the fsync: still atomic when the process is killed, not on a
    power cut (a checkpoint that the next one replaces)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            if sync:
                os.fsync(f.fileno())
        os.chmod(tmp, _FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json(path: Path, data: Any, sync: bool = True) -> None:
    """Writes ``data`` as indented JSON, atomically. A non-finite number is written as
    ``null``: JSON has no NaN, and a NaN is never reported as a number."""
    text = json.dumps(finite_json(data), indent=2, sort_keys=False, allow_nan=False, default=_json_default)
    atomic_write(path, lambda f: f.write((text + "\n").encode()), sync)


def finite_json(data: Any) -> Any:
    """Returns ``data`` with every non-finite float (NaN, ±inf; also in numpy scalars and
    arrays) replaced by None, containers copied."""
    if isinstance(data, dict):
        return {k: finite_json(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [finite_json(v) for v in data]
    if isinstance(data, np.ndarray):
        return finite_json(data.tolist())
    if isinstance(data, (float, np.floating)):
        return float(data) if np.isfinite(data) else None
    return data


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, tuple):
        return list(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


@dataclass
class Run:
    """K trials of one controller on one task, with their time series and status.

    ``status`` is ``"complete"``, ``"interrupted"`` (stopped by the user; the finished
    trials are kept), ``"diverged"`` (the simulation or the controls left the finite
    range; ``message`` says where) or ``"diverging"`` (a learning run whose max |e| grows,
    :func:`ilc_mj.run.metrics.diverging`; ``message`` says which rule and values); arrays
    hold only the finished trials. ``tolerance`` (output units) defines ``converged_at``. ``trial_path``
    says how the trials ran (:mod:`ilc_mj.run.fast`): ``dm_control`` (the environment's
    ``step``), ``fast:rollout`` (one ``mujoco.rollout`` per trial), ``fast:lean`` (the lean
    loop) or ``fast:lean+rollout`` (both ran).

    ``trial_kinds`` lists every experiment in the order it ran: ``"learn"`` (an iteration:
    the arrays and every metric hold these only) or ``"probe"`` (an extra experiment a law
    needs for its update, the model-free gradient's; ``probes`` holds their ``y``, ``e``,
    ``u``, (P, N, channel)). ``theory`` is what the controller's model predicted
    (:meth:`~ilc_mj.control.policies.variants.VariantPolicy.theory`: scalars, and
    ``predicted_error`` (N, p), the error expected at iteration 2).
    """

    task: str
    controller: str
    law: str
    dt: float
    outputs: tuple[str, ...]
    actuators: tuple[str, ...]
    angular: tuple[bool, ...]
    tolerance: float | None
    t: np.ndarray
    y_d: np.ndarray
    y: np.ndarray
    e: np.ndarray
    u: np.ndarray
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    status: str = "complete"
    message: str = ""
    requested_iterations: int = 0
    wall_time: float = 0.0
    gains: dict[str, Any] = field(default_factory=dict)
    trial_path: str = ""
    trial_kinds: tuple[str, ...] = ()
    probes: dict[str, np.ndarray] = field(default_factory=dict)
    theory: dict[str, Any] = field(default_factory=dict)
    #: the trial-varying conditions it ran under (``ilc_mj.env.conditions.describe``); {}:
    #: identically reset, noise-free trials
    conditions: dict[str, Any] = field(default_factory=dict)
    #: what made it (:func:`provenance`): project version and revision, the task files'
    #: sha256, the overrides, the inputs digest ``--resume`` compares, versions, platform
    provenance: dict[str, Any] = field(default_factory=dict)

    @property
    def iterations(self) -> int:
        """Returns the number of finished trials K."""
        return int(self.u.shape[0])

    @property
    def extra_experiments(self) -> int:
        """Returns the number of extra (probe) experiments run beside the iterations."""
        return sum(k == "probe" for k in self.trial_kinds)

    @property
    def max_error(self) -> np.ndarray:
        """Returns max |e| per trial and channel, (K, n_outputs), output units."""
        return metrics.max_abs(self.e)

    @property
    def rms_error(self) -> np.ndarray:
        """Returns RMS e per trial and channel, (K, n_outputs)."""
        return metrics.rms(self.e)

    @property
    def max_input(self) -> np.ndarray:
        """Returns max |u| per trial and channel, (K, n_actions)."""
        return metrics.max_abs(self.u)

    @property
    def converged_at(self) -> int | None:
        """Returns the converged-at iteration (docs/conventions.md §6) or None."""
        if self.tolerance is None or self.status == "diverged":
            return None
        return metrics.converged_at(self.max_error, self.tolerance)

    def display_scale(self) -> np.ndarray:
        """Returns per-output factors to the display unit (deg for angles, else 1)."""
        return np.where(np.asarray(self.angular, dtype=bool), 180.0 / np.pi, 1.0)

    def display_units(self) -> list[str]:
        """Returns each output's display unit: ``deg`` for angles, else ``m``
        (docs/conventions.md §4: every other tracked output is a position, in m)."""
        return ["deg" if a else "m" for a in self.angular]

    def summary(self) -> dict[str, Any]:
        """Returns the JSON-ready summary: identity, status and per-trial metrics."""
        scale = self.display_scale()
        return {
            "format": FORMAT,
            "task": self.task,
            "controller": self.controller,
            "law": self.law,
            "gains": self.gains,
            "status": self.status,
            "message": self.message,
            "iterations": self.iterations,
            "requested_iterations": self.requested_iterations,
            "dt": self.dt,
            "horizon_steps": int(self.t.shape[0]),
            "outputs": list(self.outputs),
            "actuators": list(self.actuators),
            "angular": list(self.angular),
            "tolerance": self.tolerance,
            "converged_at": self.converged_at,
            "wall_time_s": round(self.wall_time, 3),
            "trial_path": self.trial_path,
            "trial_kinds": list(self.trial_kinds),
            "extra_experiments": self.extra_experiments,
            "theory": self.theory_summary(),
            "conditions": self.conditions,
            "provenance": self.provenance,
            "metrics": {
                "max_abs_error": self.max_error.tolist(),
                "rms_error": self.rms_error.tolist(),
                "max_abs_error_display": (self.max_error * scale).tolist(),
                "rms_error_display": (self.rms_error * scale).tolist(),
                "max_abs_input": self.max_input.tolist(),
            },
        }

    def theory_summary(self) -> dict[str, Any]:
        """Returns the JSON-ready theory: the controller's scalars and, where it predicted
        iteration 2 and the run has it, ``first_update``: max |e| predicted and observed
        per channel (output and display units), their relative difference (predicted −
        observed)/observed, ‖e_pred − e₂‖/‖e₂‖ and the observed contraction ‖e₂‖/‖e₁‖."""
        if not self.theory:
            return {}
        out = {k: v for k, v in self.theory.items() if not isinstance(v, np.ndarray)}
        pred = self.theory.get("predicted_error")
        if isinstance(pred, np.ndarray) and self.iterations >= 2 and pred.shape == self.e[1].shape:
            obs, scale = self.e[1], self.display_scale()
            p_max, o_max = np.max(np.abs(pred), axis=0), np.max(np.abs(obs), axis=0)
            o_norm, e1_norm = np.linalg.norm(obs, axis=0), np.linalg.norm(self.e[0], axis=0)

            def ratio(a, b):
                return [float(x / y) if y > 0 else None for x, y in zip(a, b, strict=True)]

            out["first_update"] = {
                "predicted_max_abs_error": p_max.tolist(),
                "observed_max_abs_error": o_max.tolist(),
                "predicted_max_abs_error_display": (p_max * scale).tolist(),
                "observed_max_abs_error_display": (o_max * scale).tolist(),
                "relative_difference": ratio(p_max - o_max, o_max),
                "signal_relative_difference": ratio(np.linalg.norm(pred - obs, axis=0), o_norm),
                "observed_contraction": ratio(o_norm, e1_norm),
            }
        return out

    def save(self, directory: Path, stem: str | None = None, checkpoint: bool = False) -> Path:
        """Writes ``<stem>.npz`` then ``<stem>.json`` into ``directory``; returns the JSON path.

        ``stem`` defaults to ``<task with / as _>__<controller>``. The JSON is written
        last, so a summary on disk always has its arrays. ``checkpoint=True`` (the save
        after every trial of ``ilc-mj run``) writes the arrays uncompressed (30× faster,
        ~15 % larger) and skips the fsync; :meth:`load` reads either.
        """
        directory = Path(directory)
        stem = stem or run_stem(self.task, self.controller)
        arrays = {"t": self.t, "y_d": self.y_d, "y": self.y, "e": self.e, "u": self.u}
        arrays.update({f"signal__{k}": v for k, v in self.signals.items()})
        arrays.update({f"probe__{k}": v for k, v in self.probes.items()})
        arrays.update({f"theory__{k}": v for k, v in self.theory.items() if isinstance(v, np.ndarray)})
        savez = np.savez if checkpoint else savez_fast
        atomic_write(directory / f"{stem}.npz", lambda f: savez(f, **arrays), sync=not checkpoint)
        path = directory / f"{stem}.json"
        write_json(path, self.summary(), sync=not checkpoint)
        return path

    @classmethod
    def load(cls, path: Path) -> Run:
        """Loads a run saved by :meth:`save` from its JSON (or NPZ) path; a missing,
        truncated or otherwise unreadable file raises :class:`DamagedRun`."""
        path = Path(path).with_suffix(".json")
        try:
            return cls._load(path)
        except (OSError, EOFError, ValueError, KeyError, TypeError, zipfile.BadZipFile) as err:
            what = getattr(err, "strerror", None) or str(err) or type(err).__name__
            raise DamagedRun(path, what) from None

    @classmethod
    def _load(cls, path: Path) -> Run:
        summary = json.loads(path.read_text())
        with np.load(path.with_suffix(".npz")) as data:
            arrays = {k: data[k] for k in data.files}
        signals = {k.removeprefix("signal__"): v for k, v in arrays.items() if k.startswith("signal__")}
        probes = {k.removeprefix("probe__"): v for k, v in arrays.items() if k.startswith("probe__")}
        theory = {k: v for k, v in summary.get("theory", {}).items() if k != "first_update"}
        theory.update({k.removeprefix("theory__"): v for k, v in arrays.items() if k.startswith("theory__")})
        return cls(
            task=summary["task"],
            controller=summary["controller"],
            law=summary["law"],
            dt=summary["dt"],
            outputs=tuple(summary["outputs"]),
            actuators=tuple(summary["actuators"]),
            angular=tuple(summary["angular"]),
            tolerance=summary["tolerance"],
            t=arrays["t"],
            y_d=arrays["y_d"],
            y=arrays["y"],
            e=arrays["e"],
            u=arrays["u"],
            signals=signals,
            status=summary["status"],
            message=summary["message"],
            requested_iterations=summary["requested_iterations"],
            wall_time=summary["wall_time_s"],
            gains=summary["gains"],
            trial_path=summary.get("trial_path", ""),
            trial_kinds=tuple(summary.get("trial_kinds", ())),
            probes=probes,
            theory=theory,
            conditions=summary.get("conditions", {}),
            provenance=summary.get("provenance", {}),
        )


class DamagedRun(IlcError):
    """A saved run that cannot be read back (a truncated ``.npz``, a broken ``.json``)."""

    def __init__(self, path: Path, what: str):
        self.path = Path(path)
        super().__init__(f"{self.path.with_suffix('')}.json/.npz: damaged run, cannot be read: {what}")


def check_directory(directory: Path, what: str = "--out") -> Path:
    """Returns ``directory`` once it exists (made if need be) and a file can be written in
    it; else an IlcError naming it (checked before a run, so that no run is lost at save)."""
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise IlcError(f"{what} {directory}: is a file, not a directory")
    try:
        directory.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=directory, prefix=".write-check.", suffix=".tmp")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise IlcError(f"{what} {directory}: cannot write there: {err.strerror or err}") from None
    return directory


def check_file(path: Path, what: str) -> Path:
    """Returns ``path`` if a file can be written there (its directory is checked as
    :func:`check_directory` does); else an IlcError naming it."""
    path = Path(path)
    if path.is_dir():
        raise IlcError(f"{what} {path}: is a directory, not a file")
    check_directory(path.parent, what)
    return path


def run_stem(task: str, controller: str) -> str:
    """Returns the file stem of a run: ``srv02_rigid_sine__pd``."""
    return f"{task.replace('/', '_')}__{controller}"


# --- provenance -------------------------------------------------------------------------
#: the distributions whose versions a run records (beside Python's)
VERSIONED = ("mujoco", "dm-control", "numpy", "scipy", "rerun-sdk")
_PACKAGE = Path(__file__).resolve().parents[1]  # the ilc_mj package directory


def versions() -> dict[str, str]:
    """Returns the versions of Python and of the distributions results depend on."""
    return dict(_versions())


@functools.lru_cache(maxsize=1)
def _versions() -> dict[str, str]:  # read once per process (a metadata scan of sys.path)
    out = {"python": platform.python_version()}
    for dist in VERSIONED:
        with contextlib.suppress(md.PackageNotFoundError):
            out[dist] = md.version(dist)
    return out


def _git(*args: str) -> str:
    done = subprocess.run(
        ["git", "-C", str(_PACKAGE), *args], capture_output=True, text=True, timeout=30, check=True
    )
    return done.stdout.strip()


@functools.lru_cache(maxsize=1)
def project_revision() -> dict[str, Any]:
    """Returns ``{"version", "revision", "dirty"}``: the package's version and, when it runs
    from its own git checkout, the commit (``git rev-parse HEAD``) and whether tracked files
    differ from it; ``revision`` and ``dirty`` are None without git (a wheel, no git
    binary, another repository). Read once per process."""
    try:
        version = md.version("ilc_mj")
    except md.PackageNotFoundError:
        version = "unknown"
    try:
        top = Path(_git("rev-parse", "--show-toplevel")).resolve()
        if top / "ilc_mj" != _PACKAGE:  # a checkout that holds ilc_mj installed, not ours
            raise ValueError(top)
        revision = _git("rev-parse", "HEAD")
        dirty = bool(_git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, ValueError, subprocess.SubprocessError):
        return {"version": version, "revision": None, "dirty": None}
    return {"version": version, "revision": revision, "dirty": dirty}


def file_digest(path: Path) -> str:
    """Returns the sha256 of a file's bytes (hex)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _file_label(path: Path) -> str:
    try:
        return path.resolve().relative_to(tasks_dir().parent.resolve()).as_posix()
    except ValueError:
        return str(path)


def task_files(spec) -> dict[str, str | None]:
    """Returns {file: sha256} of every file a task was read from: its layers
    (``spec.layers``: the plant's defaults.toml, the task file; not the ``--set`` layer)
    and the data files its references read (``samples``). Files are named as
    ``spec.layers`` names them (relative to the catalogue's root when inside it); one
    removed since the task was loaded is None."""
    out: dict[str, str | None] = {}
    for label in spec.layers:
        if label == OVERRIDE:
            continue
        path = next((p for p in (tasks_dir().parent / label, Path(label)) if p.is_file()), None)
        out[label] = None if path is None else file_digest(path)
    for table in (spec.reference, spec.open_loop):
        for trajectory in table.values():
            if isinstance(trajectory, references.Samples):
                path = Path(trajectory.source.rsplit(":", 1)[0])
                out[_file_label(path)] = file_digest(path) if path.is_file() else None
    return out


def run_inputs(spec, controller: str, iterations: int, overrides: dict[str, Any] | None) -> str | None:
    """Returns the sha256 (hex) of what a run of ``controller`` on ``spec`` follows from
    besides the code: the task files' content (:func:`task_files`), the overrides, the
    number of iterations and the law. None when ``spec`` was loaded with overrides that are
    not given (``--set`` in its layers): then they are not known."""
    if overrides is None and OVERRIDE in spec.layers:
        return None
    return _inputs_digest(task_files(spec), spec, controller, iterations, overrides)


def _inputs_digest(files: dict[str, str | None], spec, controller: str, iterations: int, overrides) -> str:
    data = {
        "files": files,
        "overrides": finite_json(dict(overrides or {})),
        "iterations": int(iterations),
        "controller": controller,
        "law": spec.controllers[controller].law,
    }
    text = json.dumps(data, sort_keys=True, default=_json_default)
    return hashlib.sha256(text.encode()).hexdigest()


def provenance(spec, controller: str, iterations: int, overrides: dict[str, Any] | None = None) -> dict:
    """Returns what a run records of how it was made: ``ilc_mj`` (version, git revision,
    dirty: :func:`project_revision`), ``task_files`` ({file: sha256}), ``overrides`` (the
    task keys and gains set on top; None when unknown), ``inputs`` (:func:`run_inputs`),
    ``versions``, ``platform`` and ``seed`` (of the trial-varying conditions; None: the
    trials draw no random numbers). The resolved gains and conditions are the run's own
    fields."""
    conditions = getattr(spec, "conditions", None)
    known = overrides is not None or OVERRIDE not in spec.layers
    files = task_files(spec)
    return {
        "ilc_mj": project_revision(),
        "task_files": files,
        "overrides": finite_json(dict(overrides or {})) if known else None,
        "inputs": _inputs_digest(files, spec, controller, iterations, overrides) if known else None,
        "versions": versions(),
        "platform": platform.platform(),
        "seed": getattr(conditions, "seed", None),
    }
