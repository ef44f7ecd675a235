"""Runs benchmark jobs in a process pool (one worker per core, the ``spawn`` start method,
one BLAS thread each) into a results directory (:mod:`ilc_mj.bench.layout`).

Job status: ``complete``, ``diverged`` (finished: the simulation left the valid range),
``diverging`` (finished, or stopped by ``Job.stop_diverging``: its learning makes the error grow),
``failed`` (an exception; ``message`` says which) or ``incomplete`` (not run yet, or
stopped). ``--resume`` reruns every job that is not finished. Ctrl-C or SIGTERM stops the
workers, keeps every finished run and writes the summary with the rest marked incomplete.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import gc
import json
import logging
import multiprocessing
import os
import platform
import queue as queue_module
import signal
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ilc_mj.bench import figures as figs
from ilc_mj.bench import rrlog
from ilc_mj.bench.layout import (
    FIGURES,
    FINISHED,
    FORMAT,
    RUNS,
    SUMMARY,
    DirectoryLock,
    clean_temporaries,
    read_summary,
    run_finished,
    versions,
    write_summary,
)
from ilc_mj.bench.plan import Job
from ilc_mj.config import load_task
from ilc_mj.env import make
from ilc_mj.errors import IlcError
from ilc_mj.run.results import project_revision, run_inputs
from ilc_mj.run.runner import run_controller

#: thread pools of numpy's BLAS: one per worker (the arrays here are small)
_THREAD_VARS = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)


_PROGRESS = None  # the worker's queue of (stem, finished trials) to the parent


def _init_worker(progress=None) -> None:
    # The parent decides when to stop (Ctrl-C reaches the whole process group).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    # MuJoCo's instability warning on stderr: a diverged job's status and message say it
    logging.getLogger("absl").setLevel(logging.ERROR)
    global _PROGRESS
    _PROGRESS = progress
    # The modules imported so far (~150,000 objects) live as long as the worker: left out of
    # the cyclic collector's passes, which the jobs' many small lists trigger (~4 % of a job)
    gc.freeze()


def run_job(
    job: Job, directory: Path, figures: bool = False, on_trial: Callable | None = None, path: str = "auto"
) -> dict[str, Any]:
    """Runs one job and saves it under ``directory``; returns its summary entry.

    Files appear in this order, each atomically: the scene, the per-run figures (with
    ``figures``: :func:`~ilc_mj.bench.figures.run_figures`; else any of an earlier run of
    the job are removed), the run's ``.npz`` and last its ``.json`` — a run's JSON on disk
    means it is all there.
    Exceptions become status ``failed`` (nothing is saved).
    """
    start = time.perf_counter()
    directory = Path(directory)
    try:
        spec = load_task(job.task, **job.overrides)
        env = rrlog.SceneRecorder(make(spec), trials=rrlog.scene_trials(job.iterations))
        run = run_controller(
            spec,
            job.controller,
            job.iterations,
            on_trial=on_trial,
            env=env,
            path=path,
            stop_diverging=job.stop_diverging,
            overrides=job.overrides,
        )
        runs_dir = directory / RUNS
        if run.iterations:
            env.scene().save(runs_dir / f"{job.stem}.scene.npz")
        if figures:  # the per-run figures, on demand (bench --run-figures)
            figs.run_figures(run, directory / FIGURES, job.stem)
        else:  # a run redone without them: none of the run it replaces stays to be linked
            figs.remove_run_figures(run, directory / FIGURES, job.stem)
        run.save(runs_dir, job.stem)
        status = run.status if run.status in FINISHED else "incomplete"
        return _entry(job, status, run.message, time.perf_counter() - start, run)
    except Exception as err:  # noqa: BLE001 - every failure is reported per job
        where = traceback.extract_tb(err.__traceback__)[-1] if err.__traceback__ else None
        loc = f" ({Path(where.filename).name}:{where.lineno})" if where else ""
        return _entry(job, "failed", f"{type(err).__name__}: {err}{loc}", time.perf_counter() - start, None)


def _worker(job_data: dict[str, Any], directory: str, figures: bool, path: str) -> dict[str, Any]:
    job = Job.from_dict(job_data)
    queue = _PROGRESS
    on_trial = None if queue is None else (lambda run: queue.put((job.stem, run.iterations)))
    return run_job(job, Path(directory), figures, on_trial=on_trial, path=path)


def _entry(job: Job, status: str, message: str, wall: float, run) -> dict[str, Any]:
    entry: dict[str, Any] = {
        **job.to_dict(),
        "stem": job.stem,
        "status": status,
        "message": message,
        "wall_time_s": round(wall, 3),
    }
    if run is not None:
        scale = run.display_scale()
        entry.update(
            {
                "file": f"{RUNS}/{job.stem}.json",
                "finished_iterations": run.iterations,
                "converged_at": run.converged_at,
                "inputs": run.provenance.get("inputs"),
                "final_max_abs_error_display": (run.max_error[-1] * scale).tolist()
                if run.iterations
                else None,
            }
        )
    return entry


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
    interrupted_by: int | None = None  # the signal number, if stopped
    notes: list[str] = field(default_factory=list)  # what the user should know (a lock taken over)

    @property
    def exit_code(self) -> int:
        """Returns 0 if every job is complete or diverging, 130/143 if stopped by
        SIGINT/SIGTERM, 1 if a job diverged or failed. A diverging job (its learning makes
        the error grow: the catalogue's P-type on an angle) is a result the summary and the
        report name, not a failure of the bench."""
        if self.interrupted_by is not None:
            return 128 + self.interrupted_by
        return 0 if all(j["status"] in ("complete", "diverging") for j in self.summary["jobs"]) else 1


def _saved_entry(job_data: dict[str, Any], saved: dict[str, Any]) -> dict[str, Any]:
    """Returns the summary entry of a job whose run is finished on disk (``saved`` is its
    run JSON, from :func:`~ilc_mj.bench.layout.run_finished`)."""
    stem = job_data["stem"] if "stem" in job_data else Job.from_dict(job_data).stem
    return {
        **job_data,
        "stem": stem,
        "status": saved["status"],
        "message": saved.get("message", ""),
        "file": f"{RUNS}/{stem}.json",
        "converged_at": saved.get("converged_at"),
        "wall_time_s": saved.get("wall_time_s"),
        "inputs": (saved.get("provenance") or {}).get("inputs"),
    }


def execute(
    jobs: Sequence[Job],
    directory: Path,
    *,
    workers: int | None = None,
    kind: str = "bench",
    options: dict[str, Any] | None = None,
    figures: bool = False,
    resume: bool = False,
    path: str = "auto",
    on_start: Callable[[list[Job], int, Path], None] | None = None,
    on_done: Callable[[dict[str, Any], int, int], None] | None = None,
    on_trial: Callable[[str, int], None] | None = None,
) -> Outcome:
    """Runs ``jobs`` (those not finished yet when ``resume``) into ``directory``.

    ``workers`` defaults to ``os.cpu_count()``; with one worker or one job the work runs
    in this process. ``on_start(pending jobs, workers, directory)`` is called once before the
    first job, ``on_done(entry, done, pending)`` after every job and
    ``on_trial(stem, finished trials)`` after every trial (for progress bars). ``path`` is
    the runner's trial path (``auto``, ``fast``, ``dm_control``: :mod:`ilc_mj.run.fast`).
    ``figures``: every job also draws its per-run figures (``bench --run-figures``; the
    report draws the per-task ones). ``summary.json`` is written before the first job
    (every job ``incomplete``), after every job, and at the end — also when stopped by
    Ctrl-C or SIGTERM.

    The directory is locked while it runs (:class:`~ilc_mj.bench.layout.DirectoryLock`: an
    IlcError when another bench is writing it). With ``resume``, a finished run whose
    inputs changed since (:func:`~ilc_mj.run.results.run_inputs`: the task files, the
    overrides, the iterations, the law) is redone.
    """
    directory = Path(directory)
    (directory / RUNS).mkdir(parents=True, exist_ok=True)
    lock = DirectoryLock(directory)
    try:
        outcome = _execute(
            jobs, directory, workers, kind, options, figures, resume, path, on_start, on_done, on_trial
        )
    finally:
        lock.release()
    if lock.note:
        outcome.notes.append(lock.note)
    return outcome


def _changed_inputs(job: Job, saved: dict[str, Any], specs: dict[str, Any]) -> str:
    """Returns why a finished run's inputs are not the job's now ("" when they are):
    ``saved`` is its run JSON; ``specs`` caches the tasks loaded."""
    recorded = (saved.get("provenance") or {}).get("inputs")
    if recorded is None:
        return "its run records no inputs digest"
    key = json.dumps([job.task, job.overrides], sort_keys=True, default=str)
    try:
        if key not in specs:
            specs[key] = load_task(job.task, **job.overrides)
        now = run_inputs(specs[key], job.controller, job.iterations, job.overrides)
    except IlcError as err:
        return f"its task no longer loads ({err})"
    return "" if now == recorded else "its inputs changed (task files, overrides, iterations or law)"


def _execute(
    jobs, directory, workers, kind, options, figures, resume, path, on_start, on_done, on_trial
) -> Outcome:
    """:func:`execute` in the locked directory."""
    clean_temporaries(directory)
    old = read_summary(directory) if resume and (directory / SUMMARY).is_file() else {}
    summary: dict[str, Any] = {
        "format": FORMAT,
        "kind": kind,
        "run_id": directory.name,
        "created": old.get("created", _dt.datetime.now().isoformat(timespec="seconds")),
        "options": options or old.get("options", {}),
        "host": {"cpus": os.cpu_count()},
        "versions": versions(),
        "provenance": {"ilc_mj": project_revision(), "platform": platform.platform()},
    }
    entries: dict[str, dict[str, Any]] = {}
    previous = {e.get("stem"): e for e in old.get("jobs", [])}
    pending: list[Job] = []
    specs: dict[str, Any] = {}
    for job in jobs:
        saved = run_finished(directory, job.stem) if resume else None
        changed = _changed_inputs(job, saved, specs) if saved is not None else ""
        if changed:  # its JSON goes: a run's JSON on disk is finished, and current
            (directory / RUNS / f"{job.stem}.json").unlink()
            saved = None
        if saved is not None and previous.get(job.stem, {}).get("status") in FINISHED:
            entries[job.stem] = previous[job.stem]
        elif saved is not None:
            entries[job.stem] = _saved_entry(job.to_dict(), saved)
        else:
            entries[job.stem] = {
                **job.to_dict(),
                "stem": job.stem,
                "status": "incomplete",
                "message": f"to redo: {changed}" if changed else "not run yet",
            }
            pending.append(job)
    pending.sort(key=lambda j: -j.cost)  # longest first: the best finish on few cores
    n_workers = max(1, min(workers or os.cpu_count() or 1, len(pending) or 1))
    summary["workers"] = n_workers
    start = time.perf_counter()
    write_summary(directory, summary, entries)
    if on_start is not None:
        on_start(list(pending), n_workers, directory)
    interrupted: int | None = None
    done = 0

    def record(entry: dict[str, Any]) -> None:
        nonlocal done
        entries[entry["stem"]] = entry
        done += 1
        write_summary(directory, summary, entries)
        if on_done is not None:
            on_done(entry, done, len(pending))

    with _signals_as_interrupt() as received:
        try:
            if n_workers == 1 or len(pending) <= 1:
                for job in pending:
                    trial_cb = (
                        None
                        if on_trial is None
                        else (lambda run, stem=job.stem: on_trial(stem, run.iterations))
                    )
                    record(run_job(job, directory, figures, on_trial=trial_cb, path=path))
                    if "signum" in received:  # the runner stopped at the signal
                        raise KeyboardInterrupt
            else:
                with single_threaded_workers():
                    _pool_run(pending, directory, n_workers, figures, record, on_trial, path)
        except KeyboardInterrupt:
            interrupted = received.get("signum", signal.SIGINT)
    with _signals_ignored():
        if interrupted is not None:
            clean_temporaries(directory)
            for stem, e in entries.items():
                if e["status"] != "incomplete":
                    continue
                # a worker may have saved its run just before the signal, before its
                # result reached this process: what is on disk is finished, keep it
                saved = run_finished(directory, stem)
                entries[stem] = (
                    _saved_entry(e, saved)
                    if saved is not None
                    else {**e, "message": "stopped before it finished"}
                )
        summary["wall_time_s"] = round(time.perf_counter() - start, 2)
        summary["finished"] = (
            None if interrupted is not None else _dt.datetime.now().isoformat(timespec="seconds")
        )
        summary["interrupted"] = interrupted is not None
        write_summary(directory, summary, entries)
    return Outcome(directory, summary, interrupted)


def _drain(queue, on_trial: Callable[[str, int], None] | None) -> None:
    while True:
        try:
            stem, trials = queue.get_nowait()
        except (queue_module.Empty, OSError, ValueError, EOFError):
            return
        if on_trial is not None:
            on_trial(stem, trials)


@contextlib.contextmanager
def single_threaded_workers() -> Iterator[None]:
    """Sets the numeric libraries' thread counts (:data:`_THREAD_VARS`) to 1 for the worker
    processes spawned inside — each runs one job, so N workers use N cores, not N × their
    threads — and restores the caller's environment after."""
    saved = {v: os.environ.get(v) for v in _THREAD_VARS}
    for v in _THREAD_VARS:  # inherited by the spawned workers
        os.environ[v] = "1"
    try:
        yield
    finally:
        for v, value in saved.items():
            if value is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = value


def _pool_run(
    pending: Sequence[Job],
    directory: Path,
    n_workers: int,
    figures: bool,
    record: Callable[[dict[str, Any]], None],
    on_trial: Callable[[str, int], None] | None,
    path: str = "auto",
) -> None:
    ctx = multiprocessing.get_context("spawn")
    progress = ctx.Queue() if on_trial is not None else None
    executor = ProcessPoolExecutor(
        max_workers=n_workers, mp_context=ctx, initializer=_init_worker, initargs=(progress,)
    )
    try:
        futures = {
            executor.submit(_worker, job.to_dict(), str(directory), figures, path): job for job in pending
        }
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
