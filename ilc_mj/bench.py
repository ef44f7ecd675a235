"""The benchmark job: every (task, controller) pair of the catalogue, headless, in parallel.

:func:`plan` lists the jobs from the task files (each controller's ``table``, ``thesis``,
``baseline`` and ``expect`` travel with its job, so a report needs no task file);
:func:`execute` runs them in a process pool (one worker per core, the ``spawn`` start
method, one BLAS thread each) and writes a results directory::

    results/<run-id>/
      summary.json            status of every job, rewritten (atomically) after each one
      runs/<stem>.json|.npz   each run's summary and arrays (ilc_mj.results.Run.save)
      runs/<stem>.scene.npz   body poses of trials 1, 2 and last, for the 3D scene
      figures/*.png           per-run and per-table figures (ilc_mj.figures)
      recording.rrd           one rerun recording of every finished run (ilc_mj.rrlog)
      report.md               thesis tables with our numbers beside them (ilc_mj.report)

Job status: ``complete``, ``diverged`` (finished: the simulation left the valid range),
``failed`` (an exception; ``message`` says which) or ``incomplete`` (not run yet, or
stopped). A job is finished when its ``runs/<stem>.json`` exists with status complete or
diverged; ``--resume`` reruns every other job. Ctrl-C or SIGTERM stops the workers, keeps
every finished run and writes the summary with the rest marked incomplete.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import fnmatch
import json
import multiprocessing
import os
import queue as queue_module
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ilc_mj.errors import ConfigError, IlcError
from ilc_mj.results import run_stem, write_json

FORMAT = 1
SUMMARY = "summary.json"
RUNS = "runs"
FIGURES = "figures"
RECORDING = "recording.rrd"
REPORT = "report.md"
FINISHED = ("complete", "diverged")
#: --quick: (plant, number of controllers) — the rigid arm's first two thesis controllers
#: and one controller of the shortest gimbal and drone tasks, 3 iterations each
QUICK_PLANTS = (("srv02_rigid", 2), ("gimbal", 1), ("qdrone", 1))
QUICK_ITERATIONS = 3
#: thread pools of numpy's BLAS: one per worker (the arrays here are small)
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


@dataclass(frozen=True)
class Job:
    """One (task, controller) run to do, with what the report needs to know about it."""

    task: str
    controller: str
    law: str
    iterations: int
    horizon_steps: int
    control_timestep: float
    table: str = ""
    baseline: bool = False
    thesis: dict[str, Any] = field(default_factory=dict)
    expect: dict[str, Any] | None = None
    tolerance: float | None = None
    angular: tuple[bool, ...] = ()
    overrides: dict[str, Any] = field(default_factory=dict)

    @property
    def stem(self) -> str:
        """Returns the file stem of the job's run (``srv02_rigid_sine__pd``)."""
        return run_stem(self.task, self.controller)

    @property
    def cost(self) -> int:
        """Returns the number of control steps the job simulates (to schedule long first)."""
        return self.iterations * self.horizon_steps

    def to_dict(self) -> dict[str, Any]:
        """Returns the job as JSON-ready data."""
        out = asdict(self)
        out["angular"] = list(self.angular)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Job:
        """Inverse of :meth:`to_dict` (unknown keys, e.g. a job's status, are ignored)."""
        known = {f for f in cls.__dataclass_fields__}
        kwargs = {k: v for k, v in data.items() if k in known}
        kwargs["angular"] = tuple(kwargs.get("angular", ()))
        return cls(**kwargs)


def _select(names: Sequence[str], patterns: Sequence[str] | None, what: str) -> list[str]:
    if not patterns:
        return list(names)
    out: list[str] = []
    for pattern in patterns:
        hits = [n for n in names if fnmatch.fnmatchcase(n, pattern)]
        if not hits:
            raise ConfigError(f"--{what}", pattern, f"matches no {what[:-1]} "
                              f"(known: {', '.join(names) or 'none'})")
        out += [h for h in hits if h not in out]
    return out


def plan(tasks: Sequence[str] | None = None, controllers: Sequence[str] | None = None,
         iterations: int | None = None, sets: dict[str, Any] | None = None,
         require_all: bool = False) -> list[Job]:
    """Returns the jobs: every controller of every catalogue task, in catalogue order.

    ``tasks`` and ``controllers`` filter by name (shell patterns: ``qdrone/*``).
    ``iterations`` replaces every controller's own; ``sets`` are ``--set`` overrides
    (task keys, or gains of each controller). With ``require_all``, every name in
    ``controllers`` must exist in every task (``compare``).
    """
    from ilc_mj.config import controller_overrides, load_task, task_names, task_path

    for name in tasks or ():
        if not any(ch in name for ch in "*?["):
            task_path(name)  # an unknown name: UnknownTaskError with the closest names
    jobs: list[Job] = []
    names = _select(task_names(), tasks, "tasks") if tasks else task_names()
    for task in names:
        spec = load_task(task)
        wanted = list(spec.controllers)
        if controllers:
            if require_all:
                missing = [c for c in controllers if c not in spec.controllers]
                if missing:
                    raise ConfigError(spec.source, "controllers",
                                      f"no controller {missing[0]!r} (configured: "
                                      f"{', '.join(spec.controllers) or 'none'})")
                wanted = list(controllers)
            else:
                wanted = [c for c in wanted
                          if any(fnmatch.fnmatchcase(c, p) for p in controllers)]
        for name in wanted:
            overrides = controller_overrides(name, dict(sets or {}))
            job_spec = load_task(task, **overrides) if overrides else spec
            ctrl = job_spec.controllers[name]
            expect = None if ctrl.expect is None else asdict(ctrl.expect)
            jobs.append(Job(task=task, controller=name, law=ctrl.law,
                            iterations=iterations or ctrl.iterations,
                            horizon_steps=job_spec.horizon_steps,
                            control_timestep=job_spec.control_timestep, table=ctrl.table,
                            baseline=ctrl.baseline, thesis=dict(ctrl.thesis), expect=expect,
                            tolerance=ctrl.tolerance, angular=tuple(job_spec.angular),
                            overrides=overrides))
    if controllers and not jobs:
        raise ConfigError("--controllers", ",".join(controllers), "matches no controller")
    return jobs


def quick_plan() -> list[Job]:
    """Returns the ``--quick`` jobs: a first look in well under 30 s (``QUICK_PLANTS``)."""
    from ilc_mj.config import load_task, task_names

    jobs: list[Job] = []
    specs = [load_task(n) for n in task_names()]
    for plant, count in QUICK_PLANTS:
        candidates = sorted((s for s in specs if s.plant == plant and s.controllers),
                            key=lambda s: (s.horizon_steps * s.control_timestep, s.name))
        # the shortest task of the plant that has thesis controllers
        for spec in candidates:
            thesis = [c for c, ctrl in spec.controllers.items()
                      if ctrl.table and not ctrl.baseline]
            if thesis:
                for name in thesis[:count]:
                    jobs += plan([spec.name], [name], QUICK_ITERATIONS)
                break
    return jobs


# --- worker side -----------------------------------------------------------------------------

_PROGRESS = None  # the worker's queue of (stem, finished trials) to the parent


def _init_worker(progress=None) -> None:
    # The parent decides when to stop (Ctrl-C reaches the whole process group).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    global _PROGRESS
    _PROGRESS = progress


def run_job(job: Job, directory: Path, figures: bool = True,
            on_trial: Callable | None = None) -> dict[str, Any]:
    """Runs one job and saves it under ``directory``; returns its summary entry.

    Files appear in this order, each atomically: the scene, the figures, the run's
    ``.npz`` and last its ``.json`` — a run's JSON on disk means it is all there.
    Exceptions become status ``failed`` (nothing is saved).
    """
    import ilc_mj
    from ilc_mj import rrlog
    from ilc_mj.config import load_task
    from ilc_mj.runner import run_controller

    start = time.perf_counter()
    directory = Path(directory)
    try:
        spec = load_task(job.task, **job.overrides)
        env = rrlog.SceneRecorder(ilc_mj.make(spec), trials=rrlog.scene_trials(job.iterations))
        run = run_controller(spec, job.controller, job.iterations, on_trial=on_trial, env=env)
        runs_dir = directory / RUNS
        if run.iterations:
            env.scene().save(runs_dir / f"{job.stem}.scene.npz")
            if figures:
                from ilc_mj import figures as figs

                figs.run_figures(run, directory / FIGURES, job.stem)
        run.save(runs_dir, job.stem)
        status = {"complete": "complete", "diverged": "diverged"}.get(run.status, "incomplete")
        return _entry(job, status, run.message, time.perf_counter() - start, run)
    except Exception as err:  # noqa: BLE001 - every failure is reported per job
        where = traceback.extract_tb(err.__traceback__)[-1] if err.__traceback__ else None
        loc = f" ({Path(where.filename).name}:{where.lineno})" if where else ""
        return _entry(job, "failed", f"{type(err).__name__}: {err}{loc}",
                      time.perf_counter() - start, None)


def _worker(job_data: dict[str, Any], directory: str, figures: bool) -> dict[str, Any]:
    job = Job.from_dict(job_data)
    queue = _PROGRESS
    on_trial = None if queue is None else (lambda run: queue.put((job.stem, run.iterations)))
    return run_job(job, Path(directory), figures, on_trial=on_trial)


def _entry(job: Job, status: str, message: str, wall: float, run) -> dict[str, Any]:
    entry: dict[str, Any] = {**job.to_dict(), "stem": job.stem, "status": status,
                             "message": message, "wall_time_s": round(wall, 3)}
    if run is not None:
        scale = run.display_scale()
        entry.update({
            "file": f"{RUNS}/{job.stem}.json",
            "finished_iterations": run.iterations,
            "converged_at": run.converged_at,
            "final_max_abs_error_display": (run.max_error[-1] * scale).tolist()
            if run.iterations else None,
        })
    return entry


# --- parent side -----------------------------------------------------------------------------

def new_run_id(root: Path) -> Path:
    """Returns a fresh ``root/<YYYYmmdd-HHMMSS>`` directory path (suffixed if taken)."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    path = root / stamp
    n = 2
    while path.exists():
        path = root / f"{stamp}-{n}"
        n += 1
    return path


def read_summary(directory: Path) -> dict[str, Any]:
    """Reads ``directory/summary.json``; a missing or broken one is an IlcError."""
    path = Path(directory) / SUMMARY
    if not path.is_file():
        raise IlcError(f"{directory}: no {SUMMARY} (not a results directory of "
                       f"`ilc-mj bench` or `ilc-mj compare`)")
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise IlcError(f"{path}: cannot read: {err}") from None
    if not isinstance(data, dict) or not isinstance(data.get("jobs"), list):
        raise IlcError(f"{path}: not a bench summary (no 'jobs' list)")
    return data


def run_finished(directory: Path, stem: str) -> dict[str, Any] | None:
    """Returns the saved summary of run ``stem`` if it is finished (complete or diverged)."""
    path = Path(directory) / RUNS / f"{stem}.json"
    if not (path.is_file() and path.with_suffix(".npz").is_file()):
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return data if data.get("status") in FINISHED else None


def _clean_temporaries(directory: Path) -> None:
    """Deletes temporary files left by a worker stopped mid-write (``.<name>.*.tmp``)."""
    for sub in (directory / RUNS, directory / FIGURES, directory):
        if sub.is_dir():
            for tmp in sub.glob(".*.tmp"):
                with contextlib.suppress(OSError):
                    tmp.unlink()


@contextlib.contextmanager
def _signals_as_interrupt() -> Iterator[dict[str, int]]:
    """Turns SIGTERM (and SIGINT) into KeyboardInterrupt; yields {"signum": n} once one
    arrives. A no-op outside the main thread."""
    received: dict[str, int] = {}
    if threading.current_thread() is not threading.main_thread():
        yield received
        return

    def handler(signum, frame):
        received.setdefault("signum", signum)
        raise KeyboardInterrupt

    old = {s: signal.signal(s, handler) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield received
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@contextlib.contextmanager
def _signals_ignored() -> Iterator[None]:
    """Holds off SIGINT/SIGTERM while the final summary is written."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _stop_pool(executor: ProcessPoolExecutor) -> None:
    """Cancels pending jobs and terminates the workers (Python 3.11 has no public call)."""
    processes = list(getattr(executor, "_processes", {}).values())
    executor.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.terminate()
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()
                proc.join(timeout=5)
    with contextlib.suppress(Exception):
        executor.shutdown(wait=True)


@dataclass
class Outcome:
    """What :func:`execute` did: the summary written, and how it ended."""

    directory: Path
    summary: dict[str, Any]
    interrupted_by: int | None = None   # the signal number, if stopped

    @property
    def exit_code(self) -> int:
        """Returns 0 if every job is complete, 130/143 if stopped by SIGINT/SIGTERM,
        1 if a job diverged or failed."""
        if self.interrupted_by is not None:
            return 128 + self.interrupted_by
        return 0 if all(j["status"] == "complete" for j in self.summary["jobs"]) else 1


def _versions() -> dict[str, str]:
    import importlib.metadata as md

    out = {"python": sys.version.split()[0]}
    for dist in ("mujoco", "dm-control", "rerun-sdk", "numpy"):
        with contextlib.suppress(md.PackageNotFoundError):
            out[dist] = md.version(dist)
    return out


def _write(directory: Path, summary: dict[str, Any], entries: dict[str, dict]) -> None:
    summary["jobs"] = list(entries.values())
    counts: dict[str, int] = {}
    for e in entries.values():
        counts[e["status"]] = counts.get(e["status"], 0) + 1
    summary["counts"] = counts
    summary["status"] = "complete" if all(e["status"] in FINISHED or e["status"] == "failed"
                                          for e in entries.values()) else "incomplete"
    write_json(directory / SUMMARY, summary)


def execute(jobs: Sequence[Job], directory: Path, *, workers: int | None = None,
            kind: str = "bench", options: dict[str, Any] | None = None,
            figures: bool = True, resume: bool = False,
            on_start: Callable[[list[Job], int, Path], None] | None = None,
            on_done: Callable[[dict[str, Any], int, int], None] | None = None,
            on_trial: Callable[[str, int], None] | None = None) -> Outcome:
    """Runs ``jobs`` (those not finished yet when ``resume``) into ``directory``.

    ``workers`` defaults to ``os.cpu_count()``; with one worker or one job the work runs
    in this process. ``on_start(pending jobs, workers, directory)`` is called once before the
    first job, ``on_done(entry, done, pending)`` after every job and
    ``on_trial(stem, finished trials)`` after every trial (for progress bars).
    ``summary.json`` is written before the first job (every job ``incomplete``), after
    every job, and at the end — also when stopped by Ctrl-C or SIGTERM.
    """
    directory = Path(directory)
    (directory / RUNS).mkdir(parents=True, exist_ok=True)
    _clean_temporaries(directory)
    old = read_summary(directory) if resume and (directory / SUMMARY).is_file() else {}
    summary: dict[str, Any] = {
        "format": FORMAT, "kind": kind, "run_id": directory.name,
        "created": old.get("created", _dt.datetime.now().isoformat(timespec="seconds")),
        "options": options or old.get("options", {}),
        "host": {"cpus": os.cpu_count()}, "versions": _versions(),
    }
    entries: dict[str, dict[str, Any]] = {}
    previous = {e.get("stem"): e for e in old.get("jobs", [])}
    pending: list[Job] = []
    for job in jobs:
        saved = run_finished(directory, job.stem) if resume else None
        if saved is not None and previous.get(job.stem, {}).get("status") in FINISHED:
            entries[job.stem] = previous[job.stem]
        elif saved is not None:
            entries[job.stem] = {**job.to_dict(), "stem": job.stem, "status": saved["status"],
                                 "message": saved.get("message", ""),
                                 "file": f"{RUNS}/{job.stem}.json",
                                 "converged_at": saved.get("converged_at"),
                                 "wall_time_s": saved.get("wall_time_s")}
        else:
            entries[job.stem] = {**job.to_dict(), "stem": job.stem, "status": "incomplete",
                                 "message": "not run yet"}
            pending.append(job)
    pending.sort(key=lambda j: -j.cost)  # longest first: the best finish on few cores
    n_workers = max(1, min(workers or os.cpu_count() or 1, len(pending) or 1))
    summary["workers"] = n_workers
    start = time.perf_counter()
    _write(directory, summary, entries)
    if on_start is not None:
        on_start(list(pending), n_workers, directory)
    interrupted: int | None = None
    done = 0

    def record(entry: dict[str, Any]) -> None:
        nonlocal done
        entries[entry["stem"]] = entry
        done += 1
        _write(directory, summary, entries)
        if on_done is not None:
            on_done(entry, done, len(pending))

    with _signals_as_interrupt() as received:
        try:
            if n_workers == 1 or len(pending) <= 1:
                for job in pending:
                    trial_cb = None if on_trial is None else (
                        lambda run, stem=job.stem: on_trial(stem, run.iterations))
                    record(run_job(job, directory, figures, on_trial=trial_cb))
                    if "signum" in received:  # the runner stopped at the signal
                        raise KeyboardInterrupt
            else:
                _pool_run(pending, directory, n_workers, figures, record, on_trial)
        except KeyboardInterrupt:
            interrupted = received.get("signum", signal.SIGINT)
    with _signals_ignored():
        if interrupted is not None:
            _clean_temporaries(directory)
            for stem, e in entries.items():
                if e["status"] == "incomplete":
                    entries[stem] = {**e, "message": "stopped before it finished"}
        summary["wall_time_s"] = round(time.perf_counter() - start, 2)
        summary["finished"] = None if interrupted is not None else \
            _dt.datetime.now().isoformat(timespec="seconds")
        summary["interrupted"] = interrupted is not None
        _write(directory, summary, entries)
    return Outcome(directory, summary, interrupted)


def _drain(queue, on_trial: Callable[[str, int], None] | None) -> None:
    while True:
        try:
            stem, trials = queue.get_nowait()
        except (queue_module.Empty, OSError, ValueError, EOFError):
            return
        if on_trial is not None:
            on_trial(stem, trials)


def _pool_run(pending: Sequence[Job], directory: Path, n_workers: int, figures: bool,
              record: Callable[[dict[str, Any]], None],
              on_trial: Callable[[str, int], None] | None) -> None:
    saved = {v: os.environ.get(v) for v in _THREAD_VARS}
    for v in _THREAD_VARS:  # inherited by the spawned workers
        os.environ[v] = "1"
    ctx = multiprocessing.get_context("spawn")
    progress = ctx.Queue() if on_trial is not None else None
    executor = ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx,
                                   initializer=_init_worker, initargs=(progress,))
    try:
        futures = {executor.submit(_worker, job.to_dict(), str(directory), figures): job
                   for job in pending}
        waiting = set(futures)
        while waiting:
            finished, waiting = wait(waiting, timeout=0.25, return_when=FIRST_COMPLETED)
            if progress is not None:
                _drain(progress, on_trial)
            for future in finished:
                job = futures[future]
                try:
                    entry = future.result()
                except BrokenProcessPool as err:
                    entry = _entry(job, "failed", f"worker process died: {err}", 0.0, None)
                record(entry)
    except BaseException:
        with _signals_ignored():  # a second Ctrl-C must not leave workers running
            _stop_pool(executor)
        raise
    else:
        executor.shutdown(wait=True)
    finally:
        for v, value in saved.items():
            if value is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = value


def finished_runs(directory: Path, summary: dict[str, Any] | None = None):
    """Returns [(job entry, Run, Scene | None)] for every finished job of a results dir."""
    from ilc_mj import rrlog
    from ilc_mj.results import Run

    directory = Path(directory)
    summary = summary or read_summary(directory)
    out = []
    for entry in summary["jobs"]:
        if entry.get("status") not in FINISHED:
            continue
        path = directory / RUNS / f"{entry['stem']}.json"
        if not path.is_file():
            continue
        run = Run.load(path)
        scene_path = directory / RUNS / f"{entry['stem']}.scene.npz"
        scene = rrlog.Scene.load(scene_path) if scene_path.is_file() else None
        out.append((entry, run, scene))
    return out


def write_recording(directory: Path, summary: dict[str, Any] | None = None,
                    path: Path | None = None, **sink) -> Path | None:
    """Logs every finished run of a results directory into one recording:
    ``directory/recording.rrd`` by default, or ``spawn=True`` / ``connect=ADDR``."""
    from ilc_mj import rrlog

    summary = summary or read_summary(directory)
    runs = [(run, scene) for _, run, scene in finished_runs(directory, summary)]
    if not runs:
        return None
    bp = rrlog.blueprint([r for r, _ in runs], scene=any(s is not None for _, s in runs))
    target = None if sink else (path or Path(directory) / RECORDING)
    with rrlog.Recording(summary.get("run_id", Path(directory).name), path=target,
                         blueprint=bp, **sink) as rec:
        for run, scene in runs:
            rrlog.RunLogger(rec.stream, run, None if scene is None else scene.geometry) \
                .log_run(run, scene)
    return target


# --- commands (ilc-mj bench | compare | report) ----------------------------------------------

def _split(items: Sequence[str] | None) -> list[str] | None:
    """``["a,b", "c"]`` -> ``["a", "b", "c"]``; None when nothing was given."""
    if not items:
        return None
    return [p.strip() for item in items for p in item.split(",") if p.strip()]


class _Reporter:
    """Progress: a bar over every trial of every job on a terminal (the note names the
    last finished job), one line per finished job otherwise; nothing when quiet."""

    def __init__(self, label: str, quiet: bool):
        self.label, self.quiet = label, quiet
        self.bar = None
        self.trials: dict[str, int] = {}
        self.jobs = (0, 0)
        self.note = ""

    def start(self, pending: list[Job], workers: int, directory: Path) -> None:
        from ilc_mj.cli import Progress

        if not self.quiet:
            print(f"{self.label}: {len(pending)} jobs, {sum(j.iterations for j in pending)} "
                  f"trials on {workers} worker{'s' if workers != 1 else ''} -> {directory}",
                  flush=True)
        self.bar = Progress(sum(j.iterations for j in pending), f"{self.label} trials",
                            self.quiet)
        self.jobs = (0, len(pending))

    def trial(self, stem: str, finished: int) -> None:
        step = finished - self.trials.get(stem, 0)
        self.trials[stem] = finished
        if self.bar is not None and self.bar.enabled and step > 0:
            self.bar.update(step, note=f"· jobs {self.jobs[0]}/{self.jobs[1]} {self.note}")

    def done(self, entry: dict[str, Any], done: int, total: int) -> None:
        conv = entry.get("converged_at")
        note = (f"{entry['task']} · {entry['controller']}: {entry['status']}"
                + (f", converged at {conv}" if conv else "")
                + f" ({entry.get('wall_time_s') or 0:.1f} s)")
        self.jobs = (done, total)
        self.note = f"· {note}"[:56].ljust(56)
        if self.bar is not None and self.bar.enabled:
            if self.bar.done < self.bar.total:
                self.bar.update(0, note=f"· jobs {done}/{total} {self.note}")
        elif not self.quiet:
            print(f"  [{done}/{total}] {note}", flush=True)


def _finish(directory: Path, outcome: Outcome, quiet: bool, recording: bool = True,
            sink: dict[str, Any] | None = None) -> None:
    from ilc_mj import report

    if not quiet:
        print("writing report and recording ...", flush=True)
    t0 = time.perf_counter()
    rrd = write_recording(directory, outcome.summary, **(sink or {})) if recording else None
    path = report.build(directory)
    if not quiet:
        print(f"report {path}" + (f"\nrecording {rrd}" if rrd else "")
              + f" ({time.perf_counter() - t0:.1f} s)")


def _report_interrupt(outcome: Outcome) -> None:
    jobs = outcome.summary["jobs"]
    n = sum(j["status"] in FINISHED for j in jobs)
    name = signal.Signals(outcome.interrupted_by).name if outcome.interrupted_by else "?"
    print(f"ilc-mj: stopped by {name}: {n} of {len(jobs)} jobs finished, the rest marked "
          f"incomplete in {outcome.directory / SUMMARY}; finish with "
          f"`ilc-mj bench --resume {outcome.directory}`", file=sys.stderr)


def cmd_bench(args) -> int:
    """``ilc-mj bench``: see the module docstring."""
    from ilc_mj.cli import parse_set

    if args.resume:
        clash = [f for f in ("quick", "tasks", "controllers", "iterations", "set", "out")
                 if getattr(args, f)]
        if clash:
            raise IlcError(f"--resume takes its jobs from the results directory; drop "
                           f"--{clash[0]}")
        directory = Path(args.resume)
        summary = read_summary(directory)
        jobs = [Job.from_dict(e) for e in summary["jobs"]]
        options = summary.get("options", {})
    else:
        if args.quick and (args.tasks or args.controllers):
            raise IlcError("--quick picks its own tasks; drop --tasks/--controllers")
        sets = parse_set(args.set or [])
        if args.quick:
            jobs = quick_plan()
            if args.iterations or sets:
                jobs = [j2 for j in jobs for j2 in plan([j.task], [j.controller],
                                                        args.iterations or j.iterations, sets)]
        else:
            jobs = plan(_split(args.tasks), _split(args.controllers), args.iterations, sets)
        directory = Path(args.out) if args.out else new_run_id(Path("results"))
        if (directory / SUMMARY).is_file():
            raise IlcError(f"{directory} already holds results; finish them with "
                           f"--resume {directory} or choose another --out")
        options = {"quick": bool(args.quick), "tasks": _split(args.tasks),
                   "controllers": _split(args.controllers), "iterations": args.iterations,
                   "set": list(args.set or [])}
    if not jobs:
        raise IlcError("no jobs: no task in the catalogue configures a controller")
    reporter = _Reporter("bench", args.quiet)
    outcome = execute(jobs, directory, workers=args.jobs, kind="bench", options=options,
                      resume=bool(args.resume), on_start=reporter.start,
                      on_done=reporter.done, on_trial=reporter.trial)
    if outcome.interrupted_by is not None:
        _report_interrupt(outcome)
        return outcome.exit_code
    _finish(directory, outcome, args.quiet)
    if args.quiet:
        print(directory)
    else:
        _print_status(outcome)
    return outcome.exit_code


def _print_status(outcome: Outcome) -> None:
    counts = outcome.summary.get("counts", {})
    print(f"{len(outcome.summary['jobs'])} jobs: "
          + ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
          + f" in {outcome.summary.get('wall_time_s', 0):.1f} s")
    for j in outcome.summary["jobs"]:
        if j["status"] not in ("complete",):
            print(f"  {j['task']} · {j['controller']}: {j['status']}: {j.get('message', '')}")


def cmd_compare(args) -> int:
    """``ilc-mj compare TASK --controllers a,b``: one table, one figure, one recording."""
    from ilc_mj import report
    from ilc_mj.cli import parse_set

    sets = parse_set(args.set or [])
    jobs = plan([args.task], _split(args.controllers), args.iterations, sets,
                require_all=True)
    if not jobs:
        raise IlcError(f"{args.task}: the task configures no controller")
    if args.out:
        directory = Path(args.out)
        if (directory / SUMMARY).is_file():
            raise IlcError(f"{directory} already holds results; choose another --out")
    else:
        directory = new_run_id(Path("results"))
        directory = directory.with_name(f"compare-{args.task.replace('/', '_')}-"
                                        f"{directory.name}")
    reporter = _Reporter("compare", args.quiet)
    options = {"task": args.task, "controllers": [j.controller for j in jobs],
               "iterations": args.iterations, "set": list(args.set or [])}
    outcome = execute(jobs, directory, workers=args.jobs, kind="compare", options=options,
                      figures=False, on_start=reporter.start, on_done=reporter.done,
                      on_trial=reporter.trial)
    if outcome.interrupted_by is not None:
        _report_interrupt(outcome)
        return outcome.exit_code
    sink: dict[str, Any] = {}
    if args.rrd:
        sink = {"path": Path(args.rrd)}
    elif args.spawn:
        sink = {"spawn": True}
    elif args.connect is not None:
        sink = {"connect": args.connect}
    rrd = write_recording(directory, outcome.summary, **sink)
    path = report.build(directory)
    entries = outcome.summary["jobs"]
    loaded = {e["stem"]: run for e, run, _ in finished_runs(directory, outcome.summary)}
    header, rows = report.table_rows([(e, loaded.get(e["stem"])) for e in entries])
    if args.quiet:
        print(directory)
    else:
        print("\n".join(report._md_table(header, rows)))
        print(f"report {path}\nfigure {directory / FIGURES / 'comparison.png'}"
              + (f"\nrecording {rrd}" if rrd else ""))
    return outcome.exit_code


def cmd_report(args) -> int:
    """``ilc-mj report RESULTS_DIR``: rebuild report.md and every figure from saved files."""
    from ilc_mj import report

    directory = Path(args.results)
    summary = read_summary(directory)
    rrd = None
    if args.recording or not (directory / RECORDING).is_file():
        rrd = write_recording(directory, summary)
    path = report.build(directory, run_figures=True)
    print(path if args.quiet else f"report {path}" + (f"\nrecording {rrd}" if rrd else ""))
    return 0
