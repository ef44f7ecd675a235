"""The results directory of ``ilc-mj bench`` and ``ilc-mj compare``::

    results/<run-id>/
      summary.json            status of every job, rewritten (atomically) after each one
      runs/<stem>.json|.npz   each run's summary and arrays (ilc_mj.run.results.Run.save)
      runs/<stem>.scene.npz   body poses of trials 1, 2 and last, for the 3D scene
      figures/*.png           per-run and per-table figures (ilc_mj.bench.figures)
      recording.rrd           one rerun recording of every finished run (ilc_mj.bench.rrlog)
      report.md               thesis tables with our numbers beside them (ilc_mj.bench.report)

A job is finished when its ``runs/<stem>.json`` (and ``.npz``) exist with status complete or
diverged.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import sys
from pathlib import Path
from typing import Any

from ilc_mj.bench import rrlog
from ilc_mj.errors import IlcError
from ilc_mj.run.results import Run, write_json

FORMAT = 1
SUMMARY = "summary.json"
RUNS = "runs"
FIGURES = "figures"
RECORDING = "recording.rrd"
REPORT = "report.md"
FINISHED = ("complete", "diverged")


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
        raise IlcError(
            f"{directory}: no {SUMMARY} (not a results directory of `ilc-mj bench` or `ilc-mj compare`)"
        )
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


def clean_temporaries(directory: Path) -> None:
    """Deletes temporary files left by a worker stopped mid-write (``.<name>.*.tmp``)."""
    for sub in (directory / RUNS, directory / FIGURES, directory):
        if sub.is_dir():
            for tmp in sub.glob(".*.tmp"):
                with contextlib.suppress(OSError):
                    tmp.unlink()


def versions() -> dict[str, str]:
    import importlib.metadata as md

    out = {"python": sys.version.split()[0]}
    for dist in ("mujoco", "dm-control", "rerun-sdk", "numpy"):
        with contextlib.suppress(md.PackageNotFoundError):
            out[dist] = md.version(dist)
    return out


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


def finished_runs(directory: Path, summary: dict[str, Any] | None = None):
    """Returns [(job entry, Run, Scene | None)] for every finished job of a results dir."""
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


def write_recording(
    directory: Path, summary: dict[str, Any] | None = None, path: Path | None = None, **sink
) -> Path | None:
    """Logs every finished run of a results directory into one recording:
    ``directory/recording.rrd`` by default, or ``spawn=True`` / ``connect=ADDR``."""
    summary = summary or read_summary(directory)
    runs = [(run, scene) for _, run, scene in finished_runs(directory, summary)]
    if not runs:
        return None
    bp = rrlog.blueprint([r for r, _ in runs], scene=any(s is not None for _, s in runs))
    target = None if sink else (path or Path(directory) / RECORDING)
    with rrlog.Recording(
        summary.get("run_id", Path(directory).name), path=target, blueprint=bp, **sink
    ) as rec:
        for run, scene in runs:
            rrlog.RunLogger(rec.stream, run, None if scene is None else scene.geometry).log_run(run, scene)
    return target
