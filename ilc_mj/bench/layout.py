"""The results directory of ``ilc-mj bench`` and ``ilc-mj compare``::

    results/<run-id>/
      summary.json            status of every job, rewritten (atomically) after each one
      runs/<stem>.json|.npz   each run's summary and arrays (ilc_mj.run.results.Run.save)
      runs/<stem>.scene.npz   body poses of trials 1, 2 and last, for the 3D scene
      figures/*.png           per-task figures; per-run ones on demand (ilc_mj.bench.figures)
      recording.rrd           the rerun overview: a tab per task, its runs' last trials (ilc_mj.bench.rrlog)
      recordings/<stem>.rrd   a run's own recording, on demand (report DIR --run-recordings --run T/C)
      report.md               thesis tables with our numbers beside them (ilc_mj.bench.report)
      .lock                   while a bench writes it: its pid (DirectoryLock)

A job is finished when its ``runs/<stem>.json`` (and ``.npz``) exist with status complete,
diverged or diverging and both read back (a truncated ``.npz`` is a damaged run: not finished).
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import difflib
import json
import os
import re
import socket
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ilc_mj.bench import rrlog
from ilc_mj.errors import ConfigError, IlcError
from ilc_mj.run.results import DamagedRun, Run, write_json
from ilc_mj.run.results import versions as versions  # the summary's, as each run's

FORMAT = 1
SUMMARY = "summary.json"
RUNS = "runs"
FIGURES = "figures"
RECORDING = "recording.rrd"
RECORDINGS = "recordings"  # a run's own recording, written on demand (write_run_recordings)
OTHER = "Other runs"  # the report table of the jobs whose task file names none
REPORT = "report.md"
#: the lock file of the bench writing a results directory (:class:`DirectoryLock`)
LOCK = ".lock"
FINISHED = ("complete", "diverged", "diverging")


def new_run_id(root: Path) -> Path:
    """Returns a fresh ``root/<YYYYmmdd-HHMMSS>`` directory path (suffixed if taken)."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    path = root / stamp
    n = 2
    while path.exists():
        path = root / f"{stamp}-{n}"
        n += 1
    return path


_ENTRY_KEYS = ("task", "controller", "stem", "status")  # every summary entry has them


def read_summary(directory: Path) -> dict[str, Any]:
    """Reads ``directory/summary.json``; a missing or broken one is an IlcError."""
    path = Path(directory) / SUMMARY
    if not path.is_file():
        raise IlcError(
            f"{directory}: no {SUMMARY} (not a results directory of `ilc-mj bench` or `ilc-mj compare`)"
        )
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as err:  # ValueError: JSON, or bytes that are not UTF-8
        raise IlcError(f"{path}: cannot read: {err}") from None
    if not isinstance(data, dict) or not isinstance(data.get("jobs"), list):
        raise IlcError(f"{path}: not a bench summary (no 'jobs' list)")
    for k, entry in enumerate(data["jobs"]):  # what every reader of an entry relies on
        bad = [
            key for key in _ENTRY_KEYS if not isinstance(entry, dict) or not isinstance(entry.get(key), str)
        ]
        if bad:
            raise IlcError(f"{path}: jobs[{k}]: damaged entry (no string {bad[0]!r}): {str(entry)[:80]}")
    return data


def run_finished(directory: Path, stem: str) -> dict[str, Any] | None:
    """Returns the saved summary of run ``stem`` if it is finished (complete or diverged)
    and intact: a run whose ``.npz`` or ``.json`` cannot be read back counts as not
    finished (``--resume`` redoes it)."""
    path = Path(directory) / RUNS / f"{stem}.json"
    if not (path.is_file() and path.with_suffix(".npz").is_file()):
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    if not isinstance(data, dict) or data.get("status") not in FINISHED:
        return None
    try:
        Run.load(path)
    except DamagedRun:
        return None
    return data


def clean_temporaries(directory: Path) -> None:
    """Deletes what a worker stopped mid-write leaves: temporary files (``.<name>.*.tmp``)
    and, in ``runs/``, arrays without their run JSON (``<stem>.npz``, ``<stem>.scene.npz``:
    the JSON is written last, so such a run never finished)."""
    directory = Path(directory)
    for sub in (directory / RUNS, directory / FIGURES, directory):
        if sub.is_dir():
            for tmp in sub.glob(".*.tmp"):
                with contextlib.suppress(OSError):
                    tmp.unlink()
    if (directory / RUNS).is_dir():
        for npz in (directory / RUNS).glob("*.npz"):
            stem = npz.name.removesuffix(".npz").removesuffix(".scene")
            if not (directory / RUNS / f"{stem}.json").exists():
                with contextlib.suppress(OSError):
                    npz.unlink()


class DirectoryLock:
    """``<results>/.lock``: the pid (and host) of the bench writing a results directory, so
    that a second bench (``--resume``) on it is refused. Made atomically with its content
    (written beside it, then hard-linked into place); a lock whose pid no longer runs on
    this host is stale and taken over, :attr:`note` saying so. :meth:`release` removes it."""

    _held: set[Path] = set()  # the directories this process holds

    def __init__(self, directory: Path):
        self.path = Path(directory) / LOCK
        self.note = ""
        self._take()

    def _take(self) -> None:
        me = {"pid": os.getpid(), "host": socket.gethostname()}
        me["started"] = _dt.datetime.now().isoformat(timespec="seconds")
        for _ in range(3):  # a racing take-over: the loser sees the winner's live pid
            if self._link(me):
                DirectoryLock._held.add(self.path.resolve())
                return
            holder = self._holder()
            if holder is not None and self._alive(holder):
                raise IlcError(
                    f"{self.path.parent}: another bench is writing it (pid {holder.get('pid')} on "
                    f"{holder.get('host')}, since {holder.get('started', '?')}); wait for it to finish, "
                    f"or delete {self.path} if no bench runs there"
                )
            self.note = (
                f"{self.path.parent}: took over the lock of pid {holder.get('pid')} (no longer running)"
                if holder
                else f"{self.path.parent}: replaced an unreadable lock file"
            )
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()
        raise IlcError(f"{self.path}: cannot take the lock (other benches keep taking it)")

    def _link(self, content: dict[str, Any]) -> bool:
        tmp = self.path.with_name(f".lock.{os.getpid()}.new")  # not a .tmp: cleaning spares it
        tmp.write_text(json.dumps(content))
        try:
            os.link(tmp, self.path)
            return True
        except FileExistsError:
            return False
        finally:
            tmp.unlink()

    def _holder(self) -> dict[str, Any] | None:
        try:
            data = json.loads(self.path.read_text())
        except (OSError, ValueError):
            return None
        return data if isinstance(data, dict) and isinstance(data.get("pid"), int) else None

    def _alive(self, holder: dict[str, Any]) -> bool:
        """Whether the holder may still be writing: a live pid on this host (this process
        only while it holds the lock: an earlier bench of it that failed left it), or any
        pid on another host (it cannot be checked from here)."""
        if holder.get("host") != socket.gethostname():
            return True
        pid = holder["pid"]
        if pid == os.getpid():
            return self.path.resolve() in DirectoryLock._held
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:  # it runs, as another user
            return True
        return True

    def release(self) -> None:
        """Removes the lock (if it is still this process's)."""
        DirectoryLock._held.discard(self.path.resolve())
        holder = self._holder()
        if holder is not None and holder.get("pid") == os.getpid():
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()


def write_summary(directory: Path, summary: dict[str, Any], entries: dict[str, dict]) -> None:
    summary["jobs"] = list(entries.values())
    counts: dict[str, int] = {}
    for e in entries.values():
        counts[e["status"]] = counts.get(e["status"], 0) + 1
    summary["counts"] = counts
    summary["status"] = (
        "complete"
        if all(e["status"] in FINISHED or e["status"] == "failed" for e in entries.values())
        else "incomplete"
    )
    write_json(directory / SUMMARY, summary)


def finished_runs(
    directory: Path, summary: dict[str, Any] | None = None, damaged: list[DamagedRun] | None = None
):
    """Returns [(job entry, Run, Scene | None)] for every finished job of a results dir.
    A run that cannot be read back is left out (and appended to ``damaged`` if given);
    a damaged scene is left out (None)."""
    directory = Path(directory)
    summary = summary or read_summary(directory)
    out = []
    for entry in summary["jobs"]:
        if entry.get("status") not in FINISHED:
            continue
        path = directory / RUNS / f"{entry['stem']}.json"
        if not path.is_file():
            continue
        try:
            run = Run.load(path)
        except DamagedRun as err:
            if damaged is not None:
                damaged.append(err)
            continue
        scene_path = directory / RUNS / f"{entry['stem']}.scene.npz"
        scene = None
        if scene_path.is_file():
            with contextlib.suppress(OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile):
                scene = rrlog.Scene.load(scene_path)
        out.append((entry, run, scene))
    return out


def run_name(entry: dict[str, Any]) -> str:
    """Returns the name a user gives a run of a results directory (``report --run``):
    ``<task>/<controller>``, under a condition set ``<task>/<controller>@<condition>``."""
    cond = entry.get("condition")
    return f"{entry['task']}/{entry['controller']}" + (f"@{cond}" if cond else "")


def select_runs(summary: dict[str, Any], names: Sequence[str], option: str = "--run") -> list[dict[str, Any]]:
    """Returns the job entries ``names`` name (:func:`run_name`, or a run's file stem), in
    the summary's order; a name that is no run's is a ConfigError listing the runs."""
    entries = summary["jobs"]
    by_name = {run_name(e): e for e in entries} | {e["stem"]: e for e in entries}
    unknown = [n for n in names if n not in by_name]
    if unknown:
        close = difflib.get_close_matches(unknown[0], [run_name(e) for e in entries], n=3)
        listing = ", ".join(run_name(e) for e in entries)
        hint = f"closest: {', '.join(close)}; " if close else ""
        raise ConfigError(option, unknown[0], f"no such run ({hint}runs: {listing or 'none'})")
    chosen = {by_name[n]["stem"] for n in names}
    return [e for e in entries if e["stem"] in chosen]


def table_key(name: str) -> tuple:
    """Sorts thesis tables by their first number (Table 3.2 < Figs 3.19 < Table 4.1),
    tables without one after them, :data:`OTHER` last: the report's order."""
    if name == OTHER:
        return (1, ())
    m = re.search(r"(\d+)(?:\.(\d+))?", name)
    nums = tuple(int(g) for g in m.groups() if g is not None) if m else (999,)
    return (0, nums, name)


def report_order(entry: dict[str, Any]) -> tuple:
    """Where the report shows a job: its table (:func:`table_key`; none: :data:`OTHER`),
    the runs under condition sets (its Robustness section) after every table."""
    return (bool(entry.get("condition")), table_key(entry.get("table") or OTHER))


def labelled(entry: dict[str, Any], run: Run) -> Run:
    """Returns the run as a recording shows it: under a condition set (the job's
    ``condition``) its task reads ``<task> [<condition>]``, so that the runs of one task
    and controller under several conditions get a tab each."""
    cond = entry.get("condition")
    return dataclasses.replace(run, task=f"{run.task} [{cond}]") if cond else run


def write_recording(
    directory: Path, summary: dict[str, Any] | None = None, path: Path | None = None, **sink
) -> Path | None:
    """Logs every finished run of a results directory into one overview recording (a tab
    per task, its controllers' last trials side by side: ``rrlog.write_overview``):
    ``directory/recording.rrd`` by default, or ``spawn=True`` / ``connect=ADDR``."""
    summary = summary or read_summary(directory)
    # in the report's order (stable): the overview opens on the first thesis table's task,
    # and a task's controllers sit in the order its tables list them
    finished = sorted(finished_runs(directory, summary), key=lambda found: report_order(found[0]))
    runs = [(labelled(entry, run), scene) for entry, run, scene in finished]
    if not runs:
        return None
    target = None if sink else (path or Path(directory) / RECORDING)
    rid = summary.get("run_id", Path(directory).name)
    names = [run_name(entry) for entry, _, _ in finished]
    return rrlog.write_overview(target, runs, rid, directory=directory, names=names, **sink)


def write_run_recordings(
    directory: Path, names: Sequence[str], summary: dict[str, Any] | None = None
) -> list[Path]:
    """Writes the own recording of each run named in ``names`` (:func:`select_runs`:
    ``TASK/CONTROLLER``, ``TASK/CONTROLLER@CONDITION``, or a file stem) to
    ``directory/recordings/<stem>.rrd``: trials 1, 2 and the last, signals, metrics per
    iteration, earlier trials as ghosts (``rrlog.write_recording``). A name that is no
    run's, or a run not finished: ConfigError, before anything is written."""
    summary = summary or read_summary(directory)
    chosen = select_runs(summary, names)
    # only the chosen runs are read (a bench's are hundreds)
    found = {e["stem"]: (e, r, s) for e, r, s in finished_runs(directory, {**summary, "jobs": chosen})}
    for entry in chosen:
        if entry["stem"] not in found:
            raise ConfigError(
                "--run", run_name(entry), f"not finished ({entry.get('status')}): no arrays to record"
            )
    out = []
    for entry in chosen:
        _, run, scene = found[entry["stem"]]
        run = labelled(entry, run)
        target = Path(directory) / RECORDINGS / f"{entry['stem']}.rrd"
        out.append(rrlog.write_recording(target, [(run, scene)], run_name(entry)))
    return out
