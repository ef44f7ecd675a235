"""Sweeps of one task and controller: a grid of gains, or a Monte Carlo over the plant's
parameters (``ilc-mj sweep``).

* ``--grid gamma=0.2:1.2:6 --grid r=-0.3:0:4``: every combination of the controller's gains
  (``start:stop:count``, both ends included, or a list ``0.2,0.5,0.8``), each a field of
  the controller's gains dataclass, validated as ``--set`` validates it. The result is a
  converged-at / final-error map (a heat map with two axes, a line plot with one).
* ``--perturb mass=10% --samples 64 --seed 0``: each sample scales the named plant
  parameters by factors drawn uniformly in [1 − p, 1 + p] (one generator seeded by
  ``--seed``: sample i has the same factors whatever the batching or the backend). The
  change is made to the plant after the controller is built (:data:`PARAMETERS`): the
  controller, and a model-based law's copy of the model, keep the nominal values, which
  are read from the MuJoCo model. The result: histograms of converged-at and of the final
  error, and the fraction of samples that converge.

Results are the bench's (:mod:`ilc_mj.bench.layout`): ``runs/<stem>.json|.npz`` per point
(stem ``<task>__<controller>__g0003`` or ``__s0007``), ``summary.json`` (kind ``sweep``,
the sweep's definition under ``sweep``, one job entry per point with its gains or factors,
status, converged-at and final max |e|), ``figures/sweep_*.png`` and ``report.md`` (its
Sweep section, :func:`report_lines`). ``--resume DIR`` runs the points not finished yet.

Backends: ``local`` (the default, no server) runs feed-forward controllers in batches in
this process (:mod:`ilc_mj.run.batch`): a batch is dealt to ``--workers`` lockstep groups,
each trial of a group one rollout call across its runs' models, the groups' calls side by
side on the cores (one group's Python runs while another's call is in MuJoCo); feedback
controllers run one point per process (``--workers`` processes). ``ray`` (optional extra ``ilc_mj[ray]``,
imported only here) sends each batch (a feedback controller's: each point) to a Ray task
of one CPU on the cluster at ``--address`` (default: a local Ray instance started for the
sweep) and saves what comes back. Every point is the same run whatever the backend and
batch (bitwise): the table is the same.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import importlib
import itertools
import math
import multiprocessing
import os
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ilc_mj.bench.execute import (
    _init_worker,
    _signals_as_interrupt,
    _signals_ignored,
    _stop_pool,
    single_threaded_workers,
)
from ilc_mj.bench.figures import save_figure
from ilc_mj.bench.layout import (
    FIGURES,
    FINISHED,
    FORMAT,
    RUNS,
    SUMMARY,
    clean_temporaries,
    read_summary,
    run_finished,
    versions,
    write_summary,
)
from ilc_mj.config import controller_overrides, load_task
from ilc_mj.env import make
from ilc_mj.errors import ConfigError, IlcError
from ilc_mj.run.batch import Member, feedforward, run_batch
from ilc_mj.run.results import Run, run_stem

BACKENDS = ("local", "ray")
#: statuses whose last trial is a tracking result (a diverged run's trials end at the failure)
_WITH_FINAL = ("complete", "diverging")
#: points per batch (a Ray task; a lockstep batch of the local backend): a batch is saved
#: when it ends, so it is also what --resume may have to redo
DEFAULT_BATCH = 16
#: the Ray version the ``ray`` extra pins (pyproject.toml); named in the missing-Ray error
RAY_EXTRA = "ilc_mj[ray]"


@dataclass(frozen=True)
class Parameter:
    """A plant parameter a Monte Carlo may scale: ``kind`` is ``mass`` (bodies' mass and
    inertia together: the same shape, heavier), ``inertia`` (bodies' inertia), ``gain``
    (actuators' output: gain and bias, as the ``actuator_gain`` disturbance) or
    ``damping`` (joints' viscous damping); ``targets`` are the MJCF names."""

    kind: str
    targets: tuple[str, ...]
    doc: str
    unit: str = ""  # of the nominal value (nominal_values)


#: per plant, the names ``--perturb`` takes and what each scales
PARAMETERS: dict[str, dict[str, Parameter]] = {
    "srv02_rigid": {
        "mass": Parameter("mass", ("bar",), "the bar load's mass (its inertia with it)", "kg"),
        "inertia": Parameter("inertia", ("bar",), "the bar load's inertia", "kg·m²"),
        "gain": Parameter("gain", ("servo_voltage",), "the motor's torque per volt and back-EMF", "N·m/V"),
        "damping": Parameter("damping", ("servo",), "the load shaft's viscous friction Beq", "N·m·s/rad"),
    },
    "srv02_flex": {
        "mass": Parameter("mass", ("tip_mass",), "the link's tip mass (its inertia with it)", "kg"),
        "gain": Parameter("gain", ("servo_voltage",), "the motor's torque per volt and back-EMF", "N·m/V"),
        "damping": Parameter("damping", ("servo",), "the hub's viscous friction Beq", "N·m·s/rad"),
    },
    "qdrone": {
        "mass": Parameter("mass", ("qdrone",), "the drone's mass (its inertia with it)", "kg"),
        "inertia": Parameter("inertia", ("qdrone",), "the drone's inertia", "kg·m²"),
        "gain": Parameter(
            "gain", ("rotor_1", "rotor_2", "rotor_3", "rotor_4"), "every rotor's thrust", "N/N"
        ),
    },
    "gimbal": {
        "mass": Parameter("mass", ("qdrone",), "the carried drone's mass (its inertia with it)", "kg"),
        "gain": Parameter(
            "gain", ("rotor_1", "rotor_2", "rotor_3", "rotor_4"), "every rotor's thrust", "N/N"
        ),
        "damping": Parameter("damping", ("roll", "yaw"), "the roll and yaw bearings' damping", "N·m·s/rad"),
    },
}

_OBJECTS = {
    "mass": mujoco.mjtObj.mjOBJ_BODY,
    "inertia": mujoco.mjtObj.mjOBJ_BODY,
    "gain": mujoco.mjtObj.mjOBJ_ACTUATOR,
    "damping": mujoco.mjtObj.mjOBJ_JOINT,
}


# --- the sweep's definition --------------------------------------------------------------


def _number(text: str, where: str, item: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(where, item, f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise ConfigError(where, item, f"{text!r} is not finite")
    return value


def parse_grid(items: Sequence[str]) -> list[tuple[str, list[float]]]:
    """Parses ``--grid NAME=START:STOP:COUNT`` (both ends included) or ``NAME=A,B,C``
    items into [(gain name, values)], in the order given."""
    out: list[tuple[str, list[float]]] = []
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name or not text:
            raise ConfigError("--grid", item, "expected NAME=START:STOP:COUNT or NAME=A,B,…")
        if any(n == name for n, _ in out):
            raise ConfigError("--grid", item, f"{name!r} is gridded twice")
        if ":" in text:
            parts = text.split(":")
            if len(parts) != 3:
                raise ConfigError("--grid", item, "expected START:STOP:COUNT")
            start, stop = _number(parts[0], "--grid", item), _number(parts[1], "--grid", item)
            try:
                count = int(parts[2])
            except ValueError:
                raise ConfigError("--grid", item, f"COUNT {parts[2]!r} is not an integer") from None
            if count < 1 or (count == 1 and start != stop):
                raise ConfigError("--grid", item, f"COUNT {count} (need ≥ 2, or 1 with START = STOP)")
            values = np.linspace(start, stop, count).tolist()
        else:
            values = [_number(v, "--grid", item) for v in text.split(",")]
        out.append((name, values))
    return out


def parse_perturb(items: Sequence[str]) -> list[tuple[str, float]]:
    """Parses ``--perturb NAME=P%`` (or ``NAME=0.1``) items into [(name, relative half
    width)]: the factor is drawn in [1 − p, 1 + p], 0 < p < 1."""
    out: list[tuple[str, float]] = []
    for item in items:
        name, sep, text = item.partition("=")
        name, text = name.strip(), text.strip()
        if not sep or not name or not text:
            raise ConfigError("--perturb", item, "expected NAME=P% (mass=10%)")
        p = _number(text[:-1], "--perturb", item) / 100 if text.endswith("%") else None
        if p is None:
            p = _number(text, "--perturb", item)
        if not 0 < p < 1:
            raise ConfigError("--perturb", item, f"{text} is not a spread in (0, 100 %)")
        if any(n == name for n, _ in out):
            raise ConfigError("--perturb", item, f"{name!r} is perturbed twice")
        out.append((name, p))
    return out


@dataclass(frozen=True)
class Sweep:
    """What to sweep: the task and controller, the trials of each run (None: the
    controller's), task-key or gain overrides of every run (``--set``), and either the
    grid [(gain, values)] or the perturbation [(parameter, spread)] with its samples and
    seed."""

    task: str
    controller: str
    iterations: int | None = None
    sets: dict[str, Any] = field(default_factory=dict)
    grid: tuple[tuple[str, tuple[float, ...]], ...] = ()
    perturb: tuple[tuple[str, float], ...] = ()
    samples: int = 0
    seed: int = 0

    @property
    def kind(self) -> str:
        return "grid" if self.grid else "perturb"

    def to_dict(self) -> dict[str, Any]:
        return {
            "task": self.task,
            "controller": self.controller,
            "iterations": self.iterations,
            "sets": dict(self.sets),
            "grid": [[n, list(v)] for n, v in self.grid],
            "perturb": [[n, p] for n, p in self.perturb],
            "samples": self.samples,
            "seed": self.seed,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Sweep:
        return cls(
            task=data["task"],
            controller=data["controller"],
            iterations=data.get("iterations"),
            sets=dict(data.get("sets", {})),
            grid=tuple((n, tuple(v)) for n, v in data.get("grid", ())),
            perturb=tuple((n, float(p)) for n, p in data.get("perturb", ())),
            samples=int(data.get("samples", 0)),
            seed=int(data.get("seed", 0)),
        )

    def base_overrides(self) -> dict[str, Any]:
        """Returns the task-key overrides every point shares (``--set``)."""
        return controller_overrides(self.controller, self.sets)

    def spec(self, gains: dict[str, Any] | None = None):
        """Returns the task loaded with the shared overrides and a point's ``gains``."""
        overrides = {**self.base_overrides(), **controller_overrides(self.controller, gains or {})}
        return load_task(self.task, **overrides)


@dataclass(frozen=True)
class Point:
    """One run of a sweep: its index, file stem, gains (grid) or factors (Monte Carlo)."""

    index: int
    stem: str
    gains: dict[str, Any] = field(default_factory=dict)
    factors: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Point:
        return cls(data["index"], data["stem"], dict(data["gains"]), dict(data["factors"]))


def _gain_value(gains, name: str, value: float, item: str):
    """Returns ``value`` as the type of gain ``name`` (an int gain takes whole numbers)."""
    default = getattr(gains, name)
    if isinstance(default, bool):
        raise ConfigError("--grid", item, f"{name!r} is a switch, not a gain to grid")
    if isinstance(default, int):
        if value != round(value):
            raise ConfigError("--grid", item, f"{name!r} is an integer; {value!r} is not")
        return int(round(value))
    return float(value)


def plan_points(sweep: Sweep) -> list[Point]:
    """Returns the sweep's points, validated: a grid point's gains are loaded as ``--set``
    loads them (bounds, types); a perturbed parameter must be one of the plant's
    (:data:`PARAMETERS`)."""
    if bool(sweep.grid) == bool(sweep.perturb):
        raise ConfigError(
            "sweep", sweep.task, "give either --grid or --perturb (one kind of sweep at a time)"
        )
    spec = sweep.spec()
    if sweep.controller not in spec.controllers:
        raise ConfigError(
            spec.source,
            "controllers",
            f"no controller {sweep.controller!r} (configured: {', '.join(spec.controllers) or 'none'})",
        )
    stem = run_stem(spec.name, sweep.controller)
    if sweep.grid:
        gains = spec.controllers[sweep.controller].gains
        names = [f.name for f in dataclasses.fields(gains)]
        axes = []
        for name, values in sweep.grid:
            item = f"{name}={','.join(map(str, values))}"
            if name not in names:
                raise ConfigError(
                    "--grid", item, f"no gain {name!r} in {type(gains).__name__} (gains: {', '.join(names)})"
                )
            axes.append([(name, _gain_value(gains, name, v, item)) for v in values])
        points = [
            Point(i, f"{stem}__g{i:04d}", gains=dict(combo))
            for i, combo in enumerate(itertools.product(*axes))
        ]
        for p in points:  # bounds and types, one-line errors naming the key and value
            sweep.spec(p.gains)
        return points
    known = PARAMETERS.get(spec.plant, {})
    for name, _ in sweep.perturb:
        if name not in known:
            raise ConfigError(
                "--perturb", name, f"not a parameter of {spec.plant} (known: {', '.join(known) or 'none'})"
            )
    if sweep.samples < 1:
        raise ConfigError("--samples", str(sweep.samples), "need at least 1 sample")
    rng = np.random.default_rng(sweep.seed)
    spread = np.array([p for _, p in sweep.perturb])
    draws = 1.0 + spread * rng.uniform(-1.0, 1.0, size=(sweep.samples, len(spread)))
    return [
        Point(
            i,
            f"{stem}__s{i:04d}",
            factors={n: float(f) for (n, _), f in zip(sweep.perturb, row, strict=True)},
        )
        for i, row in enumerate(draws)
    ]


# --- the plant change --------------------------------------------------------------------


def _ids(model, param: Parameter) -> list[int]:
    ids = [mujoco.mj_name2id(model, _OBJECTS[param.kind], n) for n in param.targets]
    missing = [n for n, i in zip(param.targets, ids, strict=True) if i < 0]
    if missing:
        raise IlcError(f"the model has no {param.kind} target {missing[0]!r}")
    return ids


def nominal_values(model, plant: str, names: Sequence[str]) -> dict[str, float]:
    """Returns each parameter's nominal value read from the MuJoCo model (its first
    target's): mass (kg), inertia (kg·m², the largest principal moment), gain (the
    actuator's gain), damping (N·m·s/rad)."""
    out = {}
    for name in names:
        param = PARAMETERS[plant][name]
        i = _ids(model, param)[0]
        if param.kind == "mass":
            value = model.body_mass[i]
        elif param.kind == "inertia":
            value = np.max(model.body_inertia[i])
        elif param.kind == "gain":
            value = model.actuator_gainprm[i, 0]
        else:
            value = model.dof_damping[model.jnt_dofadr[i]]
        out[name] = float(value)
    return out


def scale_plant(model, data, plant: str, factors: dict[str, float]) -> None:
    """Scales the plant parameters ``factors`` names (:data:`PARAMETERS`) in ``model``, in
    place, and recomputes the model's derived constants (``mj_setConst``)."""
    for name, factor in factors.items():
        param = PARAMETERS[plant][name]
        for i in _ids(model, param):
            if param.kind == "mass":
                model.body_mass[i] *= factor
                model.body_inertia[i] *= factor
            elif param.kind == "inertia":
                model.body_inertia[i] *= factor
            elif param.kind == "gain":
                model.actuator_gainprm[i, 0] *= factor
                model.actuator_biasprm[i, :] *= factor
            else:
                model.dof_damping[model.jnt_dofadr[i]] *= factor
    mujoco.mj_setConst(model, data)


@dataclass(frozen=True)
class _PlantChange:
    """``plant_change(env)`` of a Monte Carlo sample (a picklable callable)."""

    plant: str
    factors: dict[str, float]

    def __call__(self, env) -> None:
        physics = env.physics
        scale_plant(physics.model.ptr, physics.data.ptr, self.plant, self.factors)


# --- running points ----------------------------------------------------------------------


def run_points(
    sweep_data: dict[str, Any],
    point_data: Sequence[dict[str, Any]],
    threads: int = 1,
    on_run: Callable[[int, Run | BaseException], None] | None = None,
    groups: int = 1,
) -> list[tuple[int, Run | str]]:
    """Runs points of a sweep as a lockstep batch (:func:`ilc_mj.run.batch.run_batch`, with
    its ``threads`` and ``groups``); returns [(point index, Run or the error message)] in
    the order given. Arguments are plain data (``Sweep.to_dict``, ``Point.to_dict``) so that
    a process or a Ray task can run it."""
    sweep = Sweep.from_dict(sweep_data)
    points = [Point.from_dict(p) for p in point_data]
    shared = sweep.spec() if not sweep.grid else None
    members = [
        Member(
            shared if shared is not None else sweep.spec(p.gains),
            sweep.controller,
            sweep.iterations,
            _PlantChange(shared.plant, p.factors) if p.factors and shared is not None else None,
        )
        for p in points
    ]
    callback = None if on_run is None else (lambda i, r: on_run(points[i].index, r))
    results = run_batch(members, threads=threads, groups=groups, on_run=callback)
    return [
        (p.index, r if isinstance(r, Run) else f"{type(r).__name__}: {r}")
        for p, r in zip(points, results, strict=True)
    ]


def _entry(sweep: Sweep, point: Point, run: Run | str | None, nominal: dict[str, float]) -> dict[str, Any]:
    """Returns the summary entry of a point: what it is, how it ended."""
    entry: dict[str, Any] = {
        "task": sweep.task,
        "controller": sweep.controller,
        "stem": point.stem,
        "index": point.index,
        "gains": point.gains,
        "factors": point.factors,
        "values": {n: nominal[n] * f for n, f in point.factors.items()},
    }
    if run is None:
        return {**entry, "status": "incomplete", "message": "not run yet"}
    if isinstance(run, str):
        return {**entry, "status": "failed", "message": run}
    status = run.status if run.status in FINISHED else "incomplete"  # complete, diverged, diverging
    entry.update(
        {
            "status": status,
            "message": run.message,
            "law": run.law,
            "file": f"{RUNS}/{point.stem}.json",
            "finished_iterations": run.iterations,
            "tolerance": run.tolerance,
            "angular": list(run.angular),
            "converged_at": run.converged_at,
            "final_max_abs_error": run.max_error[-1].tolist() if run.iterations else None,
            "final_max_abs_error_display": (run.max_error[-1] * run.display_scale()).tolist()
            if run.iterations
            else None,
            "wall_time_s": round(run.wall_time, 3),
            "trial_path": run.trial_path,
        }
    )
    return entry


@dataclass
class SweepOutcome:
    """What :func:`execute_sweep` did: the summary written and whether it was stopped."""

    directory: Path
    summary: dict[str, Any]
    interrupted: bool = False
    signum: int | None = None  # the signal that stopped it (None: Ctrl-C or not stopped)

    @property
    def exit_code(self) -> int:
        """0 when every point finished (converged or not: a sweep maps both), 130/143 when
        stopped by SIGINT/SIGTERM, 1 when a point failed."""
        if self.interrupted:
            return 128 + (self.signum or 2)
        return 1 if any(e["status"] == "failed" for e in self.summary["jobs"]) else 0


def execute_sweep(
    sweep: Sweep,
    directory: Path,
    *,
    backend: str = "local",
    workers: int | None = None,
    batch: int = DEFAULT_BATCH,
    resume: bool = False,
    address: str | None = None,
    on_start: Callable[[int, int], None] | None = None,
    on_done: Callable[[dict[str, Any], int, int], None] | None = None,
) -> SweepOutcome:
    """Runs the sweep's points (those not finished when ``resume``) into ``directory``.

    ``workers``: lockstep groups of a batch (feed-forward controllers) or processes
    (feedback controllers) of the local backend, default the number of cores;
    ``batch``: points per batch; ``address``: the Ray cluster (``ray`` backend).
    ``on_start(pending, workers)`` before the first point, ``on_done(entry, done,
    pending)`` after each. ``summary.json`` is written before, after every point and at
    the end."""
    if backend not in BACKENDS:
        raise ConfigError("--backend", backend, f"expected one of {', '.join(BACKENDS)}")
    if batch < 1:
        raise ConfigError("--batch", str(batch), "need at least 1 point per batch")
    points = plan_points(sweep)
    spec = sweep.spec(points[0].gains)
    directory = Path(directory)
    (directory / RUNS).mkdir(parents=True, exist_ok=True)
    clean_temporaries(directory)
    old = read_summary(directory) if resume and (directory / SUMMARY).is_file() else {}
    if old and Sweep.from_dict(old.get("sweep", {})) != sweep:
        raise IlcError(f"{directory}: holds another sweep; resume it with its own definition")
    names = [n for n, _ in sweep.perturb]
    nominal = nominal_values(make(spec).physics.model.ptr, spec.plant, names) if names else {}
    n_workers = max(1, workers or os.cpu_count() or 1)
    summary: dict[str, Any] = {
        "format": FORMAT,
        "kind": "sweep",
        "run_id": directory.name,
        "created": old.get("created", _dt.datetime.now().isoformat(timespec="seconds")),
        "options": {"backend": backend, "batch": batch, **({"address": address} if address else {})},
        "host": {"cpus": os.cpu_count()},
        "versions": versions(),
        "sweep": {**sweep.to_dict(), "kind": sweep.kind, "plant": spec.plant, "nominal": nominal},
        "workers": n_workers,
    }
    entries: dict[str, dict[str, Any]] = {}
    previous = {e.get("stem"): e for e in old.get("jobs", [])}
    pending: list[Point] = []
    for p in points:
        if (
            resume
            and run_finished(directory, p.stem) is not None
            and previous.get(p.stem, {}).get("status") in FINISHED
        ):
            entries[p.stem] = previous[p.stem]
        else:
            entries[p.stem] = _entry(sweep, p, None, nominal)
            pending.append(p)
    write_summary(directory, summary, entries)
    if on_start is not None:
        on_start(len(pending), n_workers)
    lock = threading.Lock()
    by_index = {p.index: p for p in points}
    done = 0

    def record(index: int, result: Run | str | BaseException) -> None:
        nonlocal done
        point = by_index[index]
        if isinstance(result, BaseException):
            result = f"{type(result).__name__}: {result}"
        if isinstance(result, Run) and result.status in FINISHED:
            result.save(directory / RUNS, point.stem)
        entry = _entry(sweep, point, result, nominal)
        with lock:
            entries[point.stem] = entry
            done += 1
            write_summary(directory, summary, entries)
        if on_done is not None:
            on_done(entry, done, len(pending))

    lockstep = feedforward(spec, sweep.controller)
    size = batch if lockstep else 1  # a feedback law gains nothing from a batch: one run per task
    chunks = [pending[i : i + size] for i in range(0, len(pending), size)]
    sweep_data = sweep.to_dict()
    start = time.perf_counter()
    interrupted = False
    with _signals_as_interrupt() as received:  # SIGTERM too: stop, keep what is finished
        try:
            if not pending:
                pass
            elif backend == "ray":
                _run_ray(sweep_data, chunks, address, record)
            elif lockstep:
                for chunk in chunks:
                    run_points(sweep_data, [p.to_dict() for p in chunk], groups=n_workers, on_run=record)
                    if any(entries[p.stem]["status"] == "incomplete" for p in chunk):
                        raise KeyboardInterrupt  # a member was interrupted: stop here
            else:
                _run_processes(sweep_data, pending, n_workers, record)
        except KeyboardInterrupt:
            interrupted = True
    with _signals_ignored():  # the summary says how it ended, whatever comes now
        for stem, e in entries.items():
            if e["status"] == "incomplete" and interrupted:
                entries[stem] = {**e, "message": "stopped before it finished"}
        summary["wall_time_s"] = round(time.perf_counter() - start, 2)
        summary["finished"] = None if interrupted else _dt.datetime.now().isoformat(timespec="seconds")
        summary["interrupted"] = interrupted
        write_summary(directory, summary, entries)
    if not interrupted:
        write_figures(summary, directory)
    return SweepOutcome(directory, summary, interrupted, received.get("signum") if interrupted else None)


def _run_processes(sweep_data, pending: Sequence[Point], n_workers: int, record) -> None:
    """Feedback controllers: one point per task in a pool of processes (the lean loop is
    Python: threads would take turns)."""
    if n_workers == 1:
        for p in pending:
            for index, result in run_points(sweep_data, [p.to_dict()]):
                record(index, result)
        return
    with single_threaded_workers():
        ctx = multiprocessing.get_context("spawn")
        executor = ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx, initializer=_init_worker)
        try:
            waiting = {executor.submit(run_points, sweep_data, [p.to_dict()]) for p in pending}
            while waiting:
                finished, waiting = wait(waiting, timeout=0.25, return_when=FIRST_COMPLETED)
                for future in finished:
                    for index, result in future.result():
                        record(index, result)
        except BaseException:
            _stop_pool(executor)
            raise
        else:
            executor.shutdown(wait=True)


def import_ray():
    """Returns the ``ray`` module; an IlcError in one line when it is not installed."""
    try:
        return importlib.import_module("ray")
    except ImportError:
        raise IlcError(f"--backend ray needs Ray: pip install '{RAY_EXTRA}'") from None


def _run_ray(sweep_data, chunks: Sequence[Sequence[Point]], address: str | None, record) -> None:
    """Each batch is a Ray task of one CPU (its rollout on the task's own thread); what it
    returns is saved here, so the cluster needs no shared file system."""
    ray = import_ray()
    started = False
    if not ray.is_initialized():
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as err:
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise IlcError(f"--address {address or '(local)'}: cannot start or reach Ray: {first}") from None
        started = True
    try:
        task = ray.remote(num_cpus=1)(run_points)
        waiting = [task.remote(sweep_data, [p.to_dict() for p in chunk]) for chunk in chunks]
        try:
            while waiting:
                ready, waiting = ray.wait(waiting, num_returns=1)
                try:
                    results = ray.get(ready[0])
                except ray.exceptions.RayError as err:  # the task itself died (not a run's failure)
                    first = str(err).strip().splitlines()[0]
                    raise IlcError(f"a Ray task of the sweep failed: {first}") from None
                for index, result in results:
                    record(index, result)
        except BaseException:
            for ref in waiting:
                ray.cancel(ref, force=True)
            raise
    finally:
        if started:
            ray.shutdown()


# --- the table, figures and report ---------------------------------------------------------


def table(summary: dict[str, Any]) -> list[dict[str, Any]]:
    """Returns the sweep's table, one row per point in index order: index, gains,
    factors, status, converged-at and final max |e| per channel (output units)."""
    rows = [
        {
            "index": e["index"],
            "gains": e["gains"],
            "factors": e["factors"],
            "status": e["status"],
            "converged_at": e.get("converged_at"),
            "final_max_abs_error": e.get("final_max_abs_error"),
        }
        for e in summary["jobs"]
    ]
    return sorted(rows, key=lambda r: r["index"])


def _final(e: dict[str, Any]) -> float:
    """Returns a point's final max |e|, worst channel, NaN when it has none: in the display
    unit when its outputs share one (° or m), else over the tolerance (the drone's m and
    rad: one number per point either way)."""
    if e["status"] not in _WITH_FINAL or not e.get("final_max_abs_error"):
        return math.nan
    angular = e.get("angular") or []
    if angular and len(set(angular)) > 1:
        return float(max(e["final_max_abs_error"])) / float(e["tolerance"])
    return float(max(e["final_max_abs_error_display"]))


def _unit(summary: dict[str, Any]) -> str:
    angular = next((e.get("angular") for e in summary["jobs"] if e.get("angular")), [])
    if not angular:
        return ""
    return "°" if all(angular) else "m" if not any(angular) else "× tolerance"


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def write_figures(summary: dict[str, Any], directory: Path) -> list[Path]:
    """Draws the sweep's figures into ``directory/figures``: ``sweep_map.png`` (grid: final
    error as colour, converged-at written in each cell; one axis: both against the gain)
    or ``sweep_histograms.png`` (Monte Carlo); returns their paths."""
    info = summary["sweep"]
    jobs = sorted(summary["jobs"], key=lambda e: e["index"])
    if not any(e["status"] in FINISHED for e in jobs):
        return []
    unit = _unit(summary)
    fig_dir = Path(directory) / FIGURES
    title = f"{info['task']} · {info['controller']}"
    if info["grid"]:
        names = [n for n, _ in info["grid"]]
        shape = [len(v) for _, v in info["grid"]]
        final = np.array([_final(e) for e in jobs]).reshape(shape)
        conv = [e.get("converged_at") for e in jobs]
        if len(names) == 2:
            fig = _figure(6.5, 5.0)
            ax = fig.add_subplot()
            shown = np.log10(np.where(final > 0, final, np.nan))
            image = ax.imshow(shown.T, origin="lower", aspect="auto", cmap="viridis")
            ax.set_xticks(range(shape[0]), [f"{v:.3g}" for v in info["grid"][0][1]])
            ax.set_yticks(range(shape[1]), [f"{v:.3g}" for v in info["grid"][1][1]])
            ax.set_xlabel(names[0])
            ax.set_ylabel(names[1])
            for k, c in enumerate(conv):
                i, j = divmod(k, shape[1])
                ax.text(i, j, "–" if c is None else str(c), ha="center", va="center", color="w", fontsize=9)
            fig.colorbar(image, ax=ax, label=f"log10 final max |e| ({unit})")
            ax.set_title(f"{title}: converged at (numbers), final error (colour)", fontsize=9)
        else:
            values = info["grid"][0][1]
            fig = _figure(6.5, 5.0)
            ax1, ax2 = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2)
            ax1.semilogy(values, final.ravel(), "o-")
            ax1.set_ylabel(f"final max |e| ({unit})")
            ax1.set_title(title, fontsize=9)
            ax2.plot(values, [np.nan if c is None else c for c in conv], "s-")
            ax2.set_ylabel("converged at")
            ax2.set_xlabel(", ".join(names))
        return [save_figure(fig, fig_dir / "sweep_map.png")]
    fig = _figure(9.0, 3.6)
    ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    fig.subplots_adjust(bottom=0.16, wspace=0.3)
    k = max([e.get("finished_iterations") or 0 for e in jobs] + [1])
    conv = [e.get("converged_at") for e in jobs if e["status"] in _WITH_FINAL]
    counts = [sum(c == i for c in conv) for i in range(1, k + 1)] + [sum(c is None for c in conv)]
    ax1.bar([str(i) for i in range(1, k + 1)] + ["no"], counts)
    ax1.set_xlabel("converged at")
    ax1.set_ylabel("samples")
    frac = fraction_converged(summary)
    ax1.set_title(f"{title}: {frac:.0%} converge", fontsize=9)
    finals = np.array([_final(e) for e in jobs])
    finals = finals[np.isfinite(finals) & (finals > 0)]
    if finals.size:
        lo, hi = np.log10(finals.min()), np.log10(finals.max())
        ax2.hist(finals, bins=np.logspace(lo - 0.05, hi + 0.05, 16))
        ax2.set_xscale("log")
    ax2.set_xlabel(f"final max |e| ({unit})")
    ax2.set_title(
        ", ".join(f"{n} ±{p:.0%}" for n, p in info["perturb"]) + f", {len(jobs)} samples", fontsize=9
    )
    return [save_figure(fig, fig_dir / "sweep_histograms.png")]


def _units(info: dict[str, Any], name: str) -> str:
    """Returns the unit of a perturbed parameter's nominal value ("" when unknown)."""
    param = PARAMETERS.get(info.get("plant", ""), {}).get(name)
    return param.unit if param is not None else ""


def fraction_converged(summary: dict[str, Any]) -> float:
    """Returns the fraction of the sweep's points that converged (of all its points)."""
    jobs = summary["jobs"]
    return sum(e.get("converged_at") is not None for e in jobs) / len(jobs) if jobs else 0.0


def report_lines(summary: dict[str, Any], directory: Path, figures: bool = True) -> list[str]:
    """Returns the report's Sweep section: what was swept, the fraction that converged,
    the figure, and one row per point."""
    info = summary["sweep"]
    jobs = sorted(summary["jobs"], key=lambda e: e["index"])
    unit = _unit(summary)
    lines = ["", "## Sweep", ""]
    what = (
        "grid " + " × ".join(f"{n} ∈ {{{', '.join(f'{v:.4g}' for v in vals)}}}" for n, vals in info["grid"])
        if info["grid"]
        else f"Monte Carlo, {info['samples']} samples (seed {info['seed']}): "
        + ", ".join(
            f"{n} × U(1 ± {p:g}), nominal {info['nominal'][n]:.6g} {_units(info, n)}".rstrip()
            for n, p in info["perturb"]
        )
    )
    k = info.get("iterations") or max([e.get("finished_iterations") or 0 for e in jobs] + [0])
    lines += [
        f"`{info['task']}` · `{info['controller']}`, {k} trials per run; {what}.",
        "",
        f"Converged: {sum(e.get('converged_at') is not None for e in jobs)} of {len(jobs)} "
        f"({fraction_converged(summary):.0%}); diverged: {sum(e['status'] == 'diverged' for e in jobs)}; "
        f"diverging (the error grows): {sum(e['status'] == 'diverging' for e in jobs)}; "
        f"failed: {sum(e['status'] == 'failed' for e in jobs)}.",
    ]
    if figures:
        name = "sweep_map.png" if info["grid"] else "sweep_histograms.png"
        if (Path(directory) / FIGURES / name).is_file():
            lines += ["", f"![sweep]({FIGURES}/{name})"]
    params = [n for n, _ in info["grid"]] or [n for n, _ in info["perturb"]]
    header = ["point", *params, "status", "converged at", f"final max \\|e\\| ({unit})"]
    lines += ["", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for e in jobs:
        source = e["gains"] if info["grid"] else e["factors"]
        final = _final(e)
        cells = [
            str(e["index"]),
            *(f"{source.get(n, math.nan):.4g}" for n in params),
            e["status"],
            "–" if e.get("converged_at") is None else str(e["converged_at"]),
            "–" if math.isnan(final) else f"{final:.4g}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return lines
