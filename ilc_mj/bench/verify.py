"""``ilc-mj verify DIR``: re-run every finished run of a results directory and say, run by
run, whether the new run is bitwise identical to the saved one.

Each finished job (:data:`~ilc_mj.bench.layout.FINISHED`) is run again from its summary
entry (task, controller, iterations, overrides, ``stop_diverging``) on the task files as
they are now; its status, message, trial kinds and every array (``t``, ``y_d``, ``y``,
``e``, ``u``, each signal and probe) are compared byte for byte with the saved run (so
−0.0 ≠ 0.0). Beside the verdict a check notes what changed since the run was made: its
inputs digest (:func:`~ilc_mj.run.results.run_inputs`: task files, overrides,
iterations, law) or the project's revision. Jobs that did not finish are listed, not run.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ilc_mj.bench.layout import FINISHED, RUNS, read_summary
from ilc_mj.bench.plan import Job
from ilc_mj.config import load_task
from ilc_mj.errors import IlcError
from ilc_mj.run.results import DamagedRun, Run, project_revision, run_inputs
from ilc_mj.run.runner import run_controller

#: a check's verdicts: the same bytes; a difference; the saved run cannot be read or the
#: job cannot be run again; not finished, so not run
IDENTICAL, DIFFERS, BROKEN, SKIPPED = "identical", "differs", "cannot check", "skipped"


@dataclass(frozen=True)
class Check:
    """One job's verification: ``verdict`` (:data:`IDENTICAL`, :data:`DIFFERS`,
    :data:`BROKEN`, :data:`SKIPPED`), ``detail`` (what differs, or why it was not
    checked) and ``notes`` (what changed since the run was made)."""

    task: str
    controller: str
    stem: str
    verdict: str
    detail: str = ""
    notes: tuple[str, ...] = ()

    @property
    def identical(self) -> bool:
        """Returns whether the run was re-run and is bitwise identical."""
        return self.verdict == IDENTICAL


def _bitwise(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _arrays(run: Run) -> dict[str, np.ndarray]:
    out = {"t": run.t, "y_d": run.y_d, "y": run.y, "e": run.e, "u": run.u}
    out.update({f"signal {k}": v for k, v in run.signals.items()})
    out.update({f"probe {k}": v for k, v in run.probes.items()})
    return out


def differences(saved: Run, new: Run) -> list[str]:
    """Returns what differs between two runs of the same job (empty: bitwise identical):
    ``status``, ``message``, ``trial kinds``, then each array by name with its largest
    absolute difference where the shapes agree."""
    out = [
        f"{what} {a!r} ≠ {b!r}"
        for what, a, b in (
            ("status", saved.status, new.status),
            ("message", saved.message, new.message),
            ("trial kinds", saved.trial_kinds, new.trial_kinds),
        )
        if a != b
    ]
    old, now = _arrays(saved), _arrays(new)
    for name in sorted(set(old) | set(now)):
        if name not in old or name not in now:
            out.append(f"{name} only in the {'saved' if name in old else 'new'} run")
        elif not _bitwise(old[name], now[name]):
            a, b = np.asarray(old[name]), np.asarray(now[name])
            if a.shape != b.shape:
                out.append(f"{name} shape {a.shape} ≠ {b.shape}")
            else:
                out.append(f"{name} (max |Δ| {float(np.max(np.abs(a - b), initial=0.0)):.3g})")
    return out


def _trial_path(saved: Run) -> str:
    # a run made on the reference path is redone there; the fast path is bitwise the same
    return "dm_control" if saved.trial_path == "dm_control" else "auto"


def verify_entry(entry: dict[str, Any], directory: Path) -> Check:
    """Re-runs one summary entry of ``directory`` and compares it with its saved run."""
    try:
        job = Job.from_dict(entry)
    except (TypeError, KeyError, ValueError) as err:
        task, controller = str(entry.get("task", "?")), str(entry.get("controller", "?"))
        return Check(task, controller, str(entry.get("stem", "?")), BROKEN, f"not a job entry: {err}")
    stem = entry.get("stem", job.stem)
    base = {"task": job.task, "controller": job.controller, "stem": stem}
    if entry.get("status") not in FINISHED:
        return Check(**base, verdict=SKIPPED, detail=f"not finished ({entry.get('status')})")
    try:
        saved = Run.load(Path(directory) / RUNS / f"{stem}.json")
    except (DamagedRun, OSError, KeyError, ValueError) as err:
        return Check(**base, verdict=BROKEN, detail=f"saved run unreadable: {err}")
    notes = []
    recorded = saved.provenance.get("ilc_mj", {}).get("revision")
    now = project_revision()["revision"]
    if recorded != now:
        notes.append(f"made at revision {str(recorded)[:12]}, now {str(now)[:12]}")
    try:
        spec = load_task(job.task, **job.overrides)
        if saved.provenance.get("inputs") != run_inputs(spec, job.controller, job.iterations, job.overrides):
            notes.append("its inputs changed since (task files, overrides, iterations or law)")
        new = run_controller(
            spec,
            job.controller,
            job.iterations,
            path=_trial_path(saved),
            stop_diverging=job.stop_diverging,
            overrides=job.overrides,
        )
    except Exception as err:  # noqa: BLE001 - reported per run, as the bench reports a job
        why = str(err) if isinstance(err, IlcError) else f"{type(err).__name__}: {err}"
        return Check(**base, verdict=BROKEN, detail=f"cannot run it again: {why}", notes=tuple(notes))
    diff = differences(saved, new)
    return Check(**base, verdict=DIFFERS if diff else IDENTICAL, detail="; ".join(diff), notes=tuple(notes))


def _verify(args: tuple[dict[str, Any], str]) -> Check:
    return verify_entry(args[0], Path(args[1]))


def verify(directory: Path, workers: int = 1, on_check: Callable[[Check], None] | None = None) -> list[Check]:
    """Verifies every job of a results directory (in summary order); ``workers`` > 1 runs
    them in that many processes. ``on_check`` is called after each (progress)."""
    directory = Path(directory)
    summary = read_summary(directory)
    if summary.get("kind") == "sweep":  # its runs sample the plant per member: not jobs
        raise IlcError(f"{directory}: a sweep's results; verify re-runs those of bench, compare and score")
    entries = summary["jobs"]
    checks: list[Check] = []
    for check in _checks(entries, directory, workers):
        checks.append(check)
        if on_check is not None:
            on_check(check)
    return checks


def _checks(entries: list[dict[str, Any]], directory: Path, workers: int) -> Iterator[Check]:
    todo = [(e, str(directory)) for e in entries]
    if workers <= 1 or len(todo) <= 1:
        yield from map(_verify, todo)
        return
    ctx = multiprocessing.get_context("spawn")  # as the bench's workers (execute.py)
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        yield from pool.map(_verify, todo)
