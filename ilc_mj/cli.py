"""Command line: ``ilc-mj list | show | run | bench | compare | score | sweep | report | verify``.

``main(argv) -> int`` never lets a failure escape as a traceback (unless ``--debug``): it
prints one line on stderr naming what was wrong and where, and returns the exit code of
:data:`EXIT_CODES` — 2 for bad input (an :class:`~ilc_mj.errors.IlcError`: bad task file,
unknown name, bad override, an output that cannot be written), 1 for a run that failed or
diverged or results that could not be written, 130/143 when stopped by SIGINT/SIGTERM.
Outputs are checked before anything runs, and ``ilc-mj run`` saves the run after every
trial, so an interrupt or a failed write keeps every finished trial on disk.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import difflib
import logging
import shutil
import signal
import sys
import textwrap
import threading
import time
import traceback
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from dm_control.rl.control import PhysicsError
from tqdm import tqdm

from ilc_mj.bench import matrix as mx
from ilc_mj.bench import report
from ilc_mj.bench import sweep as sweeps
from ilc_mj.bench.execute import Outcome, execute
from ilc_mj.bench.layout import (
    FIGURES,
    FINISHED,
    RECORDING,
    SUMMARY,
    finished_runs,
    new_run_id,
    read_summary,
    select_runs,
    write_recording,
    write_run_recordings,
)
from ilc_mj.bench.plan import Job, plan, quick_plan
from ilc_mj.bench.rrlog import LiveRun, input_units, with_unit
from ilc_mj.bench.score import (
    SCORECARD_JSON,
    SCORECARD_MD,
    controller_name,
    plan_score,
    run_score,
    scored_failures,
    totals_table,
)
from ilc_mj.bench.verify import SKIPPED, verify
from ilc_mj.config import (
    NO_CONDITIONS,
    controller_overrides,
    describe_task,
    load_task,
    parse_set,
    task_names,
)
from ilc_mj.env import make
from ilc_mj.errors import ConfigError, DivergenceError, IlcError
from ilc_mj.run import metrics
from ilc_mj.run.fast import PATHS
from ilc_mj.run.results import DamagedRun, check_directory, check_file
from ilc_mj.run.runner import run_controller


def _terminal_width(width: int | None) -> int:
    """The width tables must fit: ``width``, else the terminal's (80 when not a terminal)."""
    return width if width is not None else shutil.get_terminal_size((80, 24)).columns


def render_table(
    header: Sequence[Sequence[str]], rows: Sequence[Sequence[str]], right: Sequence[bool], gap: int = 2
) -> list[str]:
    """Returns a plain-text table whose column widths come from its content, so no header
    or cell is ever cut. ``header``: one tuple of lines per column (a two-line header:
    ``("max|e|", "x [m]")``); ``right``: right-align that column (numbers)."""
    depth = max(len(h) for h in header)
    heads = [[""] * (depth - len(h)) + list(h) for h in header]
    widths = [max([len(s) for s in h] + [len(r[i]) for r in rows]) for i, h in enumerate(heads)]

    def line(cells: Sequence[str]) -> str:
        parts = [c.rjust(w) if r else c.ljust(w) for c, w, r in zip(cells, widths, right, strict=True)]
        return (" " * gap).join(parts).rstrip()

    return [line([h[d] for h in heads]) for d in range(depth)] + [line(r) for r in rows]


def format_iteration_row(run, k: int) -> list[str]:
    """Returns the cells of iteration k (0-based) of a run: the iteration, max |e| and RMS e
    per output (display units), max |u| per actuator, and the mark (``*`` converged and
    stays so, ``<`` within tolerance)."""
    scale = run.display_scale()
    tol = run.tolerance
    ok = tol is not None and bool(np.all(run.max_error[k] <= tol))
    mark = "*" if run.converged_at is not None and k + 1 >= run.converged_at else ("<" if ok else "")
    return [
        str(k + 1),
        *(f"{v:.4f}" for v in run.max_error[k] * scale),
        *(f"{v:.4f}" for v in run.rms_error[k] * scale),
        *(f"{v:.3f}" for v in run.max_input[k]),
        mark,
    ]


def format_iteration_table(run, width: int | None = None) -> str:
    """Returns the per-iteration table: max |e| and RMS e per output (deg for angles, m
    otherwise), max |u| per actuator (V, N), every column headed by its channel and unit.
    When one table is wider than ``width`` (default: the terminal's), one table per
    metric, each with the iteration and the mark."""
    outputs = [with_unit(o, u) for o, u in zip(run.outputs, run.display_units(), strict=True)]
    inputs = [with_unit(a, u) for a, u in zip(run.actuators, input_units(run.actuators), strict=True)]
    groups = [("max|e|", outputs), ("RMS e", outputs), ("max|u|", inputs)]
    header = [("iter",)] + [(m, name) for m, names in groups for name in names] + [("conv",)]
    rows = [format_iteration_row(run, k) for k in range(run.iterations)]
    lines = render_table(header, rows, [True] * (len(header) - 1) + [False])
    if max(map(len, lines)) > _terminal_width(width):
        lines, start = [], 1
        for _, names in groups:
            cols = [0, *range(start, start + len(names)), len(header) - 1]
            if lines:
                lines.append("")
            lines += render_table(
                [header[c] for c in cols],
                [[r[c] for c in cols] for r in rows],
                [True] * (len(cols) - 1) + [False],
            )
            start += len(names)
    conv = run.converged_at
    tol = run.tolerance
    tol_text = ""
    if tol is not None:
        scale_units = zip(run.display_scale(), run.display_units(), strict=True)
        values = dict.fromkeys(f"{tol * s:.3g} {u}" for s, u in scale_units)
        tol_text = f" (tolerance on max|e|: {', '.join(values)})"
    lines.append(f"converged at iteration {conv}{tol_text}" if conv else f"not converged{tol_text}")
    extra = getattr(run, "extra_experiments", 0)
    if extra:  # probe trials of a law that measures what a model would give (model_free)
        lines.append(f"{run.iterations} iterations + {extra} extra experiments (probe trials)")
    if run.status == "diverging":  # the learning makes the error grow (ilc_mj.run.metrics)
        lines.append(f"diverging: {run.message}")
    lines.append("* converged and stays so; < within tolerance")
    return "\n".join(lines)


def format_task_list(rows: Sequence[Sequence[str]], width: int | None = None) -> str:
    """Returns the ``ilc-mj list`` table (task, plant, horizon, thesis, controllers), its
    widths from the content. When a row is wider than ``width`` (default: the terminal's),
    the table keeps task, plant and horizon, and each task's thesis and controllers follow
    it on their own lines, wrapped to the width: nothing is cut."""
    width = _terminal_width(width)
    header = [("task",), ("plant",), ("horizon",), ("thesis",), ("controllers",)]
    lines = render_table(header, rows, [False] * 5)
    if max(map(len, lines)) <= width:
        return "\n".join(lines)
    out = []
    table = render_table(header[:3], [r[:3] for r in rows], [False] * 3)
    out.append(table[0])
    for line, r in zip(table[1:], rows, strict=True):
        out.append(line)
        for label, text in (("thesis", r[3]), ("controllers", r[4])):
            out += textwrap.wrap(
                text, width, initial_indent=f"    {label}: ", subsequent_indent=" " * (6 + len(label))
            )
    return "\n".join(out)


def _cmd_list(args) -> int:
    rows = []
    for name in task_names():
        spec = load_task(name)
        rows.append(
            (
                name,
                spec.plant,
                f"{spec.horizon_steps} × {spec.control_timestep:g} s = {spec.duration:g} s",
                spec.thesis,
                ", ".join(spec.controllers) or "-",
            )
        )
    print(format_task_list(rows))
    return 0


def _cmd_show(args) -> int:
    """``ilc-mj show TASK``: every controller, every resolved gain and where it came from."""
    print(describe_task(load_task(args.task, **parse_set(args.set or []))))
    return 0


def _open_loop_run(spec, quiet: bool) -> int:
    env = make(spec)
    names = tuple(env.physics.named.data.ctrl.axes.row.names)
    signals = [spec.open_loop[a] for a in names]
    time_step = env.reset()
    ys, us = [], []
    while not time_step.last():
        t = float(time_step.observation["time"][0])
        action = np.array([float(s.evaluate(t)) for s in signals])
        ys.append(time_step.observation["output"].copy())
        us.append(action)
        try:
            time_step = env.step(action)
        except PhysicsError as err:  # MuJoCo's warning of a runaway state
            raise DivergenceError(f"{spec.name}: open-loop trial diverged at t = {t:.3f} s: {err}") from None
        if not np.all(np.isfinite(time_step.observation["output"])):
            raise DivergenceError(
                f"{spec.name}: open-loop trial diverged at t = {t:.3f} s (non-finite output)"
            )
    y = np.asarray(ys)
    final = time_step.observation
    print(
        f"{spec.name}: one open-loop trial, {len(ys)} steps of {spec.control_timestep:g} s "
        f"({spec.duration:g} s)"
    )
    for c, name in enumerate(spec.outputs):
        scale = 180.0 / np.pi if spec.angular[c] else 1.0
        unit = "deg" if spec.angular[c] else ""
        print(
            f"  {name:<14} final {final['output'][c] * scale:10.4f} {unit:3}  "
            f"min {y[:, c].min() * scale:10.4f}  max {y[:, c].max() * scale:10.4f}  "
            f"final rate {final['output_rate'][c] * scale:10.4f} {unit}/s"
        )
    for a, name in enumerate(names):
        print(
            f"  {name:<14} input min {np.min(np.asarray(us)[:, a]):8.3f}  max "
            f"{np.max(np.asarray(us)[:, a]):8.3f}"
        )
    return 0


def _cmd_run(args) -> int:
    sets = parse_set(args.set or [])
    if args.law is not None:  # any law on this task, as a controller of its own name
        if args.controller is not None:
            raise IlcError("give --controller (one of the task's) or --law (any law), not both")
        args.controller = controller_name(args.law, list(load_task(args.task).controllers))
        sets = {f"controllers.{args.controller}.law": args.law, **sets}
    if args.controller is None:
        if args.rrd or args.spawn or args.connect is not None:
            raise IlcError("--rrd / --spawn / --connect record a controller's trials; give --controller")
        spec = load_task(args.task, **sets)
        return _open_loop_run(spec, args.quiet)
    overrides = controller_overrides(args.controller, sets)
    spec = load_task(args.task, **overrides)
    if args.controller not in spec.controllers:
        close = difflib.get_close_matches(args.controller, spec.controllers, n=3)
        raise ConfigError(
            spec.source,
            "controllers",
            f"no controller {args.controller!r} (configured: "
            f"{', '.join(spec.controllers) or 'none'}"
            + (f"; closest: {', '.join(close)}" if close else "")
            + ")",
        )
    iterations = args.iterations or spec.controllers[args.controller].iterations
    # outputs checked before anything runs: a run is never lost at save
    out = check_directory(Path(args.out) if args.out else Path("results") / "runs", "--out")
    if args.rrd:
        check_file(Path(args.rrd), "--rrd")
    signals: _Signals = args.signals
    saved: dict[str, Any] = {"trials": 0, "path": None}

    def save(r, checkpoint: bool = False) -> None:
        with signals.deferred():  # the .npz and .json of one save pair up
            saved["path"] = r.save(out, checkpoint=checkpoint)
            saved["trials"] = r.iterations

    bar = progress_bar(iterations, f"{spec.name} {args.controller}", args.quiet)
    live = _live_recording(args, spec)  # None unless --rrd / --spawn / --connect

    gains = dataclasses.asdict(spec.controllers[args.controller].gains)

    def on_trial(r) -> None:
        # every finished trial on disk at once; saved as it stands: if stopped here, it is this
        now = dataclasses.replace(r, gains=gains)
        if r.iterations < r.requested_iterations and r.status == "complete":
            stopped = f"stopped after trial {r.iterations}"
            now = dataclasses.replace(now, status="interrupted", message=stopped)
        save(now, checkpoint=True)  # fast; the final save compresses
        bar.set_postfix_str(f"max|e| {_last_max(r)}", refresh=False)
        bar.update()
        if live is not None:
            live.on_trial(r)

    run = None
    try:
        run = run_controller(
            spec,
            args.controller,
            iterations,
            on_trial=on_trial,
            env=None if live is None else live.env,
            path=args.path,
            stop_diverging=args.stop_diverging,
            overrides=overrides,
        )
        save(run)
    except KeyboardInterrupt:  # outside a trial (a learning update, a save): what is saved stays
        bar.close()
        kept = f"{_trials(saved['trials'])} kept in {saved['path']}" if saved["path"] else "no trial finished"
        print(f"ilc-mj: interrupted by {signals.name}: {kept}", file=sys.stderr)
        return signals.code
    finally:
        bar.close()
        if live is not None:
            rrd = live.close(run, keep=run is not None)
            if rrd is not None and not args.quiet:
                print(f"recording {rrd}")
    path = saved["path"]
    if not args.quiet:
        print(f"{spec.name} · {args.controller} ({run.law}) · {run.iterations} iterations")
    print(format_iteration_table(run))
    if run.status not in ("complete", "diverging"):  # the table says why it is diverging
        print(f"status: {run.status}: {run.message}")
    if not args.quiet:
        print(f"saved {path} and {path.with_suffix('.npz').name}")
    if run.status == "interrupted":
        print(
            f"ilc-mj: interrupted by {signals.name}: {_trials(run.iterations)} kept in {path}",
            file=sys.stderr,
        )
        return signals.code
    return EXIT_OK if run.status == "complete" else EXIT_FAILED


def _trials(n: int) -> str:
    return f"{n} finished trial{'s' if n != 1 else ''}"


def _live_recording(args, spec):
    """Returns an ``rrlog.LiveRun`` for ``--rrd FILE`` / ``--spawn`` / ``--connect``."""
    if not (args.rrd or args.spawn or args.connect is not None):
        return None
    return LiveRun(
        spec,
        args.controller,
        path=args.rrd,
        spawn=args.spawn,
        connect=None if args.connect is None else (args.connect or ""),
    )


def _split(items: Sequence[str] | None) -> list[str] | None:
    """``["a,b", "c"]`` -> ``["a", "b", "c"]``; None when nothing was given."""
    if not items:
        return None
    return [p.strip() for item in items for p in item.split(",") if p.strip()]


def progress_bar(total: int, label: str, quiet: bool) -> tqdm:
    """Returns a tqdm bar over ``total`` trials on stderr (with its ETA); disabled when quiet
    or when stderr is not a terminal."""
    return tqdm(
        total=total,
        desc=label,
        unit="trial",
        file=sys.stderr,
        dynamic_ncols=True,
        disable=quiet or not sys.stderr.isatty(),
    )


def _job_label(entry: dict[str, Any]) -> str:
    """``task · controller``, with ``[condition]`` for a job under a condition set."""
    cond = f" [{entry['condition']}]" if entry.get("condition") else ""
    return f"{entry['task']}{cond} · {entry['controller']}"


class _Reporter:
    """Progress: a bar over every trial of every job on a terminal (its note names the last
    finished job), one line per finished job otherwise; nothing when quiet."""

    def __init__(self, label: str, quiet: bool):
        self.label, self.quiet = label, quiet
        self.bar: tqdm | None = None
        self.trials: dict[str, int] = {}

    def start(self, pending: list[Job], workers: int, directory: Path) -> None:
        trials = sum(j.iterations for j in pending)
        if not self.quiet:
            print(
                f"{self.label}: {len(pending)} jobs, {trials} trials on {workers} "
                f"worker{'s' if workers != 1 else ''} -> {directory}",
                flush=True,
            )
        self.bar = progress_bar(trials, f"{self.label} trials", self.quiet)

    def trial(self, stem: str, finished: int) -> None:
        step = finished - self.trials.get(stem, 0)
        self.trials[stem] = finished
        if self.bar is not None and step > 0:
            self.bar.update(step)

    def done(self, entry: dict[str, Any], done: int, total: int) -> None:
        conv = entry.get("converged_at")
        note = (
            f"{_job_label(entry)}: {entry['status']}"
            + (f", converged at {conv}" if conv else "")
            + f" ({entry.get('wall_time_s') or 0:.1f} s)"
        )
        if self.bar is not None and not self.bar.disable:
            self.bar.set_postfix_str(f"jobs {done}/{total} · {note}")
            if done == total:
                self.bar.close()
        elif not self.quiet:
            print(f"  [{done}/{total}] {note}", flush=True)


def _finish(
    directory: Path, outcome: Outcome, quiet: bool, recording: bool = True, sink: dict[str, Any] | None = None
) -> None:
    if not quiet:
        print("writing report and recording ...", flush=True)
    t0 = time.perf_counter()
    rrd = write_recording(directory, outcome.summary, **(sink or {})) if recording else None
    path = report.build(directory)
    if not quiet:
        print(
            f"report {path}" + (f"\nrecording {rrd}" if rrd else "") + f" ({time.perf_counter() - t0:.1f} s)"
        )


def _report_phase_interrupted(signals: _Signals, directory: Path) -> int:
    """Says that the runs are saved but the report is not (stopped while writing it)."""
    print(
        f"ilc-mj: interrupted by {signals.name} while writing the report: every run is saved "
        f"in {directory}; write the report with `ilc-mj report {directory}`",
        file=sys.stderr,
    )
    return signals.code


def _report_interrupt(outcome: Outcome) -> None:
    jobs = outcome.summary["jobs"]
    n = sum(j["status"] in FINISHED for j in jobs)
    name = signal.Signals(outcome.interrupted_by).name if outcome.interrupted_by else "?"
    print(
        f"ilc-mj: stopped by {name}: {n} of {len(jobs)} jobs finished, the rest marked "
        f"incomplete in {outcome.directory / SUMMARY}; finish with "
        f"`ilc-mj bench --resume {outcome.directory}`",
        file=sys.stderr,
    )


def _cmd_bench(args) -> int:
    """``ilc-mj bench``: every (task, controller) pair (see :mod:`ilc_mj.bench`)."""
    if args.resume:
        clash = [f for f in ("quick", "tasks", "controllers", "iterations", "set", "out") if getattr(args, f)]
        if clash:
            raise IlcError(f"--resume takes its jobs from the results directory; drop --{clash[0]}")
        directory = Path(args.resume)
        summary = read_summary(directory)
        try:
            jobs = [Job.from_dict(e) for e in summary["jobs"]]
        except (TypeError, ValueError) as err:  # an entry without what a job needs
            raise IlcError(f"{directory / SUMMARY}: a job entry is damaged: {err}") from None
        if args.stop_diverging:  # for the jobs still to run
            jobs = [dataclasses.replace(j, stop_diverging=True) for j in jobs]
        options = summary.get("options", {})
        if args.run_figures:  # for the jobs still to run, and kept for a later --resume
            options = {**options, "run_figures": True}
        kind = summary.get("kind", "bench")  # a compare resumed stays a compare
        check_directory(directory, "--resume")
    else:
        if args.quick and (args.tasks or args.controllers):
            raise IlcError("--quick picks its own tasks; drop --tasks/--controllers")
        sets = parse_set(args.set or [])
        if args.quick:
            jobs = quick_plan()
            if args.iterations or sets:
                jobs = [
                    j2
                    for j in jobs
                    for j2 in plan([j.task], [j.controller], args.iterations or j.iterations, sets)
                ]
        else:
            jobs = plan(_split(args.tasks), _split(args.controllers), args.iterations, sets)
        # the report's "Robustness" section: the plants' default condition sets
        # (tasks/<plant>/conditions.toml), by default with the whole catalogue only
        robustness = args.robustness
        if robustness is None:
            robustness = not (args.quick or args.tasks or args.controllers)
        if robustness:
            jobs += mx.robustness_jobs(_split(args.tasks), _split(args.controllers), args.iterations, sets)
        if args.stop_diverging:
            jobs = [dataclasses.replace(j, stop_diverging=True) for j in jobs]
        directory = Path(args.out) if args.out else new_run_id(Path("results"))
        if (directory / SUMMARY).is_file():
            raise IlcError(
                f"{directory} already holds results; finish them with "
                f"--resume {directory} or choose another --out"
            )
        kind = "bench"
        options = {
            "quick": bool(args.quick),
            "tasks": _split(args.tasks),
            "controllers": _split(args.controllers),
            "iterations": args.iterations,
            "set": list(args.set or []),
            "stop_diverging": bool(args.stop_diverging),
            "robustness": bool(robustness),
            "run_figures": bool(args.run_figures),
        }
    if not jobs:
        raise IlcError("no jobs: no task in the catalogue configures a controller")
    if not args.resume:
        check_directory(directory, "--out")
    reporter = _Reporter(kind, args.quiet)
    outcome = execute(
        jobs,
        directory,
        workers=args.jobs,
        kind=kind,
        options=options,
        # per-run figures on demand (the report draws one figure per task); a resumed
        # bench keeps its choice; compare draws one comparison figure, in its report
        figures=kind != "compare" and bool(options.get("run_figures")),
        resume=bool(args.resume),
        path=args.path,
        on_start=reporter.start,
        on_done=reporter.done,
        on_trial=reporter.trial,
    )
    for note in outcome.notes:  # a stale lock taken over
        print(f"ilc-mj: note: {note}", file=sys.stderr)
    if outcome.interrupted_by is not None:
        _report_interrupt(outcome)
        return outcome.exit_code
    try:
        _finish(directory, outcome, args.quiet)
    except KeyboardInterrupt:
        return _report_phase_interrupted(args.signals, directory)
    if args.quiet:
        print(directory)
    else:
        _print_status(outcome)
    return outcome.exit_code


def _print_status(outcome: Outcome) -> None:
    counts = outcome.summary.get("counts", {})
    print(
        f"{len(outcome.summary['jobs'])} jobs: "
        + ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
        + f" in {outcome.summary.get('wall_time_s', 0):.1f} s"
    )
    for j in outcome.summary["jobs"]:
        if j["status"] not in ("complete",):
            print(f"  {_job_label(j)}: {j['status']}: {j.get('message', '')}")


def format_matrix(matrix: dict[str, Any], width: int | None = None) -> str:
    """Returns the comparison matrix as text: one table per metric, rows task [condition],
    columns controllers, widths from the content (:func:`render_table`, nothing cut); when a
    table is wider than ``width`` (default: the terminal's), its controller columns are
    split over several tables, each with the row labels."""
    width = _terminal_width(width)
    out: list[str] = []
    for metric in mx.METRICS:
        header, rows = mx.table(matrix, metric.key)

        def part(cols: Sequence[int], header=header, rows=rows) -> list[str]:
            chosen = [0, *cols]
            heads = [(header[c],) for c in chosen]
            return render_table(heads, [[r[c] for c in chosen] for r in rows], [False] + [True] * len(cols))

        out += ["", f"{metric.title}:"]
        cols = list(range(1, len(header)))
        while cols:
            take = 1
            while take < len(cols) and max(map(len, part(cols[: take + 1]))) <= width:
                take += 1
            out += part(cols[:take])
            cols = cols[take:]
    return "\n".join(out[1:])


def _cmd_compare(args) -> int:
    """``ilc-mj compare TASK --controllers a,b``: one table, one figure, one recording; with
    ``--tasks PATTERN`` and ``--conditions c1,c2`` every task × condition × controller, in
    parallel, and the matrix of them (:mod:`ilc_mj.bench.matrix`)."""
    t0 = time.perf_counter()
    sets = parse_set(args.set or [])
    if args.task and args.tasks:
        raise IlcError("give a TASK or --tasks PATTERN, not both")
    if not args.task and not args.tasks:
        raise IlcError("give a TASK or --tasks PATTERN (names or shell patterns: 'srv02_rigid/*')")
    conditions = _split(args.conditions) or [NO_CONDITIONS]
    tasks = mx.select_tasks([args.task] if args.task else _split(args.tasks))
    one_row = len(tasks) == 1 and conditions == [NO_CONDITIONS]
    if one_row:  # one task as it is: every named controller must be the task's
        jobs = plan(tasks, _split(args.controllers), args.iterations, sets, require_all=True)
    else:
        jobs = mx.condition_jobs(tasks, _split(args.controllers), conditions, args.iterations, sets)
    if not jobs:
        raise IlcError(f"{', '.join(tasks)}: no controller configured")
    if args.out:
        directory = Path(args.out)
        if (directory / SUMMARY).is_file():
            raise IlcError(f"{directory} already holds results; choose another --out")
    else:
        directory = new_run_id(Path("results"))
        label = tasks[0].replace("/", "_") if one_row else "matrix"
        directory = directory.with_name(f"compare-{label}-{directory.name}")
    check_directory(directory, "--out")
    if args.rrd:
        check_file(Path(args.rrd), "--rrd")
    reporter = _Reporter("compare", args.quiet)
    options = {
        "task": args.task,
        "tasks": _split(args.tasks),
        "controllers": list(dict.fromkeys(j.controller for j in jobs)),
        "conditions": conditions,
        "iterations": args.iterations,
        "set": list(args.set or []),
    }
    outcome = execute(
        jobs,
        directory,
        workers=args.jobs,
        kind="compare",
        options=options,
        figures=False,
        on_start=reporter.start,
        on_done=reporter.done,
        on_trial=reporter.trial,
    )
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
    try:
        rrd = write_recording(directory, outcome.summary, **sink)
        path = report.build(directory)  # also matrix.md, matrix.json and the heat maps
    except KeyboardInterrupt:
        return _report_phase_interrupted(args.signals, directory)
    entries = outcome.summary["jobs"]
    loaded = {e["stem"]: run for e, run, _ in finished_runs(directory, outcome.summary)}
    group = [(e, loaded.get(e["stem"])) for e in entries]
    if args.quiet:
        print(directory)
    else:
        if one_row:
            header, rows = report.table_rows(group)
            print("\n".join(report.md_table(header, rows)))
        else:
            print(format_matrix(mx.build(group)))
        figures = f"figure {directory / FIGURES / 'comparison.png'}" if one_row else ""
        heat = f"heat maps {directory / mx.HEATMAPS}/*.png"
        print(
            f"\nreport {path}\nmatrix {directory / mx.MATRIX_MD} and {mx.MATRIX_JSON}\n"
            + (f"{figures}\n" if figures else "")
            + heat
            + (f"\nrecording {rrd}" if rrd else "")
            + f"\n{len(jobs)} jobs in {time.perf_counter() - t0:.1f} s"
        )
    return outcome.exit_code


def _cmd_score(args) -> int:
    """``ilc-mj score LAW``: the law on every task of its plants beside the built-in
    controllers; a scorecard (:mod:`ilc_mj.bench.score`)."""
    sets = parse_set(args.set or [])
    scoring = plan_score(
        args.law,
        _split(args.tasks),
        args.iterations,
        sets,
        builtin=not args.alone,
        condition_names=_split(args.conditions),
        default_sets=True,
    )
    if args.out:
        directory = Path(args.out)
    else:
        stamp = new_run_id(Path("results"))
        directory = stamp.with_name(f"score-{scoring.controller}-{stamp.name}")
    clash = [directory / c / SUMMARY for c in scoring.jobs if (directory / c / SUMMARY).is_file()]
    if clash or (directory / SCORECARD_JSON).is_file():
        raise IlcError(f"{directory} already holds results; choose another --out")
    check_directory(directory, "--out")
    reporter = _Reporter("score", args.quiet)
    outcomes, card = run_score(
        scoring,
        directory,
        workers=args.jobs,
        on_start=reporter.start,
        on_done=reporter.done,
        on_trial=reporter.trial,
    )
    if card is None:
        _report_interrupt(next(o for o in outcomes.values() if o.interrupted_by is not None))
        return next(o.exit_code for o in outcomes.values() if o.interrupted_by is not None)
    if args.quiet:
        print(directory)
    else:
        for cond in card["conditions"]:
            print(f"\n{cond}:")
            print("\n".join(totals_table(card, cond)))
        print(f"\nscorecard {directory / SCORECARD_MD} and {SCORECARD_JSON}")
    return 1 if scored_failures(card) else 0


def _cmd_sweep(args) -> int:
    """``ilc-mj sweep TASK -c C``: a gain grid or a model-uncertainty Monte Carlo of one
    controller (:mod:`ilc_mj.bench.sweep`), into a results directory with its report."""
    if args.resume:
        given = [
            f
            for f in ("task", "controller", "grid", "perturb", "iterations", "set", "out")
            if getattr(args, f)
        ]
        if given:
            raise IlcError(f"--resume takes the sweep from the results directory; drop {given[0]}")
        directory = Path(args.resume)
        summary = read_summary(directory)
        if summary.get("kind") != "sweep":
            raise IlcError(f"{directory}: not the results of `ilc-mj sweep` (kind {summary.get('kind')!r})")
        sweep = sweeps.Sweep.from_dict(summary["sweep"])
    else:
        if not args.task or not args.controller:
            raise IlcError("sweep: give the task and the controller (ilc-mj sweep TASK -c NAME)")
        sweep = sweeps.Sweep(
            task=args.task,
            controller=args.controller,
            iterations=args.iterations,
            sets=parse_set(args.set or []),
            grid=tuple((n, tuple(v)) for n, v in sweeps.parse_grid(args.grid or [])),
            perturb=tuple(sweeps.parse_perturb(args.perturb or [])),
            samples=args.samples if args.perturb else 0,
            seed=args.seed,
        )
        directory = Path(args.out) if args.out else new_run_id(Path("results"))
        if (directory / SUMMARY).is_file():
            raise IlcError(f"{directory} already holds results; --resume {directory} or choose another --out")
        check_directory(directory, "--out")
    bar = None

    def start(pending: int, workers: int) -> None:
        nonlocal bar
        if not args.quiet:
            bar = tqdm(total=pending, unit="run", desc=f"sweep ({args.backend}, {workers} workers)")

    def done(entry, n, pending) -> None:
        if bar is not None:
            bar.update(1)

    try:
        outcome = sweeps.execute_sweep(
            sweep,
            directory,
            backend=args.backend,
            workers=args.workers,
            batch=args.batch,
            resume=bool(args.resume),
            address=args.address,
            on_start=start,
            on_done=done,
        )
    finally:
        if bar is not None:
            bar.close()
    path = report.build(directory)
    if args.quiet:
        print(directory)
    else:
        jobs = outcome.summary["jobs"]
        converged = sum(e.get("converged_at") is not None for e in jobs)
        print(f"{converged} of {len(jobs)} runs converged; report {path}")
        if outcome.interrupted:
            print(f"stopped: ilc-mj sweep --resume {directory} finishes it", file=sys.stderr)
    return outcome.exit_code


def _cmd_verify(args) -> int:
    """``ilc-mj verify RESULTS_DIR``: re-run every finished run; bitwise identical or not."""
    directory = Path(args.results)
    entries = read_summary(directory)["jobs"]
    bar = progress_bar(len(entries), "verify", args.quiet)
    checks = verify(directory, workers=args.jobs or 1, on_check=lambda c: bar.update())
    bar.close()
    rows = [
        (c.task, c.controller, c.verdict, "; ".join(x for x in (c.detail, *c.notes) if x)) for c in checks
    ]
    header = [("task",), ("controller",), ("run again",), ("detail",)]
    print("\n".join(render_table(header, rows, [False] * 4)))
    checked = [c for c in checks if c.verdict != SKIPPED]
    same = sum(c.identical for c in checked)
    print(
        f"{same} of {len(checked)} finished runs bitwise identical"
        + (f", {len(checks) - len(checked)} not finished" if len(checked) < len(checks) else "")
    )
    return EXIT_OK if checked and same == len(checked) else EXIT_FAILED


def _cmd_report(args) -> int:
    """``ilc-mj report RESULTS_DIR``: rebuild report.md and its figures from saved files (the
    runs' own figures with ``--run-figures``, their recordings with ``--run-recordings``)."""
    directory = Path(args.results)
    summary = read_summary(directory)
    check_directory(directory, "RESULTS_DIR")
    # --run: one selector of runs (layout.select_runs) for the per-run outputs
    chosen = select_runs(summary, args.run) if args.run else None
    if chosen is not None and not (args.run_figures or args.run_recordings):
        raise IlcError(
            "--run: give --run-figures and/or --run-recordings (what to write for the runs it names)"
        )
    if args.run_recordings:
        if chosen is None:
            raise IlcError("--run-recordings: give --run TASK/CONTROLLER (repeatable) to name the runs")
        for rrd in write_run_recordings(directory, args.run, summary):
            print(rrd if args.quiet else f"recording {rrd}")
        if not (args.run_figures or args.recording):  # the recordings alone: the report stays as it is
            return EXIT_OK
    rrd = None
    # a sweep's runs (often hundreds) get no recording unless asked for
    if args.recording or (summary.get("kind") != "sweep" and not (directory / RECORDING).is_file()):
        rrd = write_recording(directory, summary)
    drawn = [e["stem"] for e in chosen] if chosen is not None else bool(args.run_figures)
    path = report.build(directory, run_figures=drawn)
    print(path if args.quiet else f"report {path}" + (f"\nrecording {rrd}" if rrd else ""))
    damaged: list[DamagedRun] = []
    finished_runs(directory, summary, damaged)
    for err in damaged:  # left out of the report; --resume redoes them
        print(
            f"ilc-mj: error: {err}; left out of the report (`ilc-mj bench --resume {directory}` redoes it)",
            file=sys.stderr,
        )
    return EXIT_FAILED if damaged else EXIT_OK


def _add_sink(parser: argparse.ArgumentParser, what: str) -> None:
    sink = parser.add_mutually_exclusive_group()
    sink.add_argument("--rrd", metavar="FILE", help=f"write {what} to this .rrd file")
    sink.add_argument("--spawn", action="store_true", help=f"stream {what} to a new viewer")
    sink.add_argument(
        "--connect",
        nargs="?",
        const="",
        metavar="ADDR",
        help=f"stream {what} to a running viewer (default rerun+http://127.0.0.1:9876/proxy)",
    )


def _condition_item(text: str) -> str:
    """Returns a ``--condition KEY=VALUE`` item as the ``--set`` item it is."""
    return f"conditions.{text}"


def _add_condition(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--condition",
        action="append",
        dest="set",
        type=_condition_item,
        metavar="KEY=VALUE",
        help="a trial-varying condition, the same as --set conditions.KEY=VALUE "
        "(noise.servo_angle=0.002; docs/conventions.md, Trial-varying conditions)",
    )


def _add_path(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--path",
        choices=PATHS,
        default="auto",
        help="how trials run: the fast path where it applies (auto), the fast path or an error "
        "(fast), or dm_control's env.step, the reference (dm_control); the run's JSON records it",
    )


def _add_stop_diverging(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--stop-diverging",
        action="store_true",
        help="stop a learning run at the first trial after which its max |e| is diverging (status "
        f"diverging: above {metrics.GROWTH_FACTOR:g} × trial 1's in the last {metrics.GROWTH_TRIALS} "
        f"trials, or rising for {metrics.RISING_TRIALS} with the input saturated)",
    )


def _last_max(run) -> str:
    scale = run.display_scale()
    return " ".join(f"{v:.3g}" for v in run.max_error[-1] * scale)


class _Parser(argparse.ArgumentParser):
    """argparse, its usage errors in one line (``ilc-mj run: error: ...``), exit 2."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="ilc-mj",
        description=__doc__.splitlines()[0],
        epilog=_exit_codes_text(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    debug_help = "on a failure, show the Python traceback too"
    parser.add_argument("--debug", action="store_true", help=debug_help)
    sub = parser.add_subparsers(dest="command", required=True)

    p_list = sub.add_parser("list", help="list the task catalogue")
    p_list.set_defaults(func=_cmd_list)

    p_show = sub.add_parser("show", help="a task's controllers: every resolved gain and where it came from")
    p_show.add_argument("task", help="catalogue name (qdrone/x) or a .toml path")
    p_show.add_argument(
        "--set", action="append", metavar="KEY=VALUE", help="override a task key (controllers.ilc.l_xy=2.0)"
    )
    _add_condition(p_show)
    p_show.set_defaults(func=_cmd_show)

    p_run = sub.add_parser("run", help="run one task: open loop, or K trials of a controller")
    p_run.add_argument("task", help="catalogue name (srv02_rigid/sine) or a .toml path")
    p_run.add_argument("--controller", "-c", help="a controller configured in the task file")
    p_run.add_argument(
        "--law",
        metavar="LAW",
        help="run this law instead, with its default gains: a built-in law, an ilc_mj.laws "
        "entry point or package.module:Name",
    )
    p_run.add_argument("--iterations", "-k", type=int, help="number of trials (default: task's)")
    p_run.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a gain (gamma=0.5) or a task key (deadzone.b_r=0.3)",
    )
    p_run.add_argument("--out", help="directory for the saved run (default results/runs)")
    p_run.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    _add_sink(p_run, "a rerun recording of the run, trial by trial")
    _add_path(p_run)
    _add_stop_diverging(p_run)
    _add_condition(p_run)
    p_run.set_defaults(func=_cmd_run)

    p_bench = sub.add_parser(
        "bench",
        help="the benchmark: every task and controller, headless, in parallel; results, recording and report",
    )
    p_bench.add_argument(
        "--quick", action="store_true", help="a first look: 3 iterations of a few tasks (< 30 s)"
    )
    p_bench.add_argument(
        "--robustness",
        action=argparse.BooleanOptionalAction,
        help="also run the plants' default condition sets (report section Robustness; "
        "default: with the whole catalogue, not with --tasks/--controllers/--quick)",
    )
    p_bench.add_argument("--out", metavar="DIR", help="results directory (default results/<YYYYmmdd-HHMMSS>)")
    p_bench.add_argument("--resume", metavar="DIR", help="finish the jobs of an interrupted bench in DIR")
    p_bench.add_argument(
        "--tasks", action="append", metavar="A,B", help="only these tasks (names or patterns: qdrone/*)"
    )
    p_bench.add_argument(
        "--controllers", action="append", metavar="A,B", help="only these controllers (names or patterns)"
    )
    p_bench.add_argument("--iterations", "-k", type=int, help="trials per run (default: each controller's)")
    p_bench.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a task key (horizon_steps=200) or a gain, every task",
    )
    p_bench.add_argument(
        "--jobs", "-j", type=int, metavar="N", help="worker processes (default: the number of cores)"
    )
    p_bench.add_argument(
        "--quiet", "-q", action="store_true", help="no progress; print only the results directory"
    )
    p_bench.add_argument(
        "--run-figures",
        action="store_true",
        help="also draw every run's own figures (tracking, error, input at trials 1, 2, last; "
        "signals): ~4 PNGs a run; by default the report draws one figure per task",
    )
    _add_path(p_bench)
    _add_stop_diverging(p_bench)
    _add_condition(p_bench)
    p_bench.set_defaults(func=_cmd_bench)

    p_cmp = sub.add_parser(
        "compare",
        help="controllers of one task (one table, figure, recording), or a matrix of tasks × conditions",
    )
    p_cmp.add_argument("task", nargs="?", help="catalogue name (srv02_rigid/sine)")
    p_cmp.add_argument(
        "--tasks",
        action="append",
        metavar="A,B",
        help="tasks instead of TASK (names or patterns: 'srv02_rigid/*')",
    )
    p_cmp.add_argument(
        "--conditions",
        action="append",
        metavar="C1,C2",
        help="condition sets of tasks/<plant>/conditions.toml (default none: the tasks as they are)",
    )
    p_cmp.add_argument(
        "--controllers",
        "-c",
        action="append",
        metavar="A,B",
        help="controllers to compare (default: all of the task's)",
    )
    p_cmp.add_argument("--iterations", "-k", type=int, help="trials per run")
    p_cmp.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a task key or a gain of every compared controller",
    )
    p_cmp.add_argument(
        "--out", metavar="DIR", help="results directory (default results/compare-<task>-<time>)"
    )
    p_cmp.add_argument("--jobs", "-j", type=int, metavar="N", help="worker processes")
    p_cmp.add_argument("--quiet", "-q", action="store_true", help="no progress")
    _add_sink(p_cmp, "the recording")
    _add_condition(p_cmp)
    p_cmp.set_defaults(func=_cmd_compare)

    p_score = sub.add_parser(
        "score",
        help="a law (yours) on every task of its plants beside the built-in controllers: a scorecard",
    )
    p_score.add_argument(
        "law", metavar="LAW", help="a built-in law, an ilc_mj.laws entry point or package.module:Name"
    )
    p_score.add_argument(
        "--tasks", action="append", metavar="A,B", help="only these tasks of its plants (names or patterns)"
    )
    p_score.add_argument(
        "--iterations", "-k", type=int, help="trials per run (default: each task's most, for every law)"
    )
    p_score.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="a gain of the scored law (gamma=2.0) or a task key for every run (horizon_steps=200)",
    )
    p_score.add_argument(
        "--out", metavar="DIR", help="results directory (default results/score-<law>-<time>)"
    )
    p_score.add_argument(
        "--alone", action="store_true", help="run the scored law only, not the built-in ones"
    )
    p_score.add_argument(
        "--conditions",
        action="append",
        metavar="A,B",
        help="condition sets of tasks/<plant>/conditions.toml, each on every task "
        "(default: none on every task, and the plants' [robustness] sets on their tasks)",
    )
    p_score.add_argument("--jobs", "-j", type=int, metavar="N", help="worker processes")
    p_score.add_argument("--quiet", "-q", action="store_true", help="no progress; print only the directory")
    _add_condition(p_score)
    p_score.set_defaults(func=_cmd_score)

    p_sweep = sub.add_parser(
        "sweep", help="one controller over a gain grid or a model-uncertainty Monte Carlo: map, histograms"
    )
    p_sweep.add_argument("task", nargs="?", help="catalogue name (srv02_rigid/sine)")
    p_sweep.add_argument("--controller", "-c", help="a controller configured in the task file")
    p_sweep.add_argument(
        "--grid",
        action="append",
        metavar="GAIN=START:STOP:N",
        help="a gain of the controller over N values, ends included (gamma=0.2:1.2:6), or a list (r=-0.1,0)",
    )
    p_sweep.add_argument(
        "--perturb",
        action="append",
        metavar="NAME=P%",
        help="scale a plant parameter by U(1 ± P) per sample (mass=10%%; names per plant: mass, "
        "inertia, gain, damping)",
    )
    p_sweep.add_argument("--samples", type=int, default=64, help="Monte Carlo samples (default 64)")
    p_sweep.add_argument("--seed", type=int, default=0, help="the samples' random seed (default 0)")
    p_sweep.add_argument("--iterations", "-k", type=int, help="trials per run (default: the controller's)")
    p_sweep.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a task key or gain")
    p_sweep.add_argument("--out", metavar="DIR", help="results directory (default results/<YYYYmmdd-HHMMSS>)")
    p_sweep.add_argument("--resume", metavar="DIR", help="finish the points of an interrupted sweep in DIR")
    p_sweep.add_argument(
        "--backend", choices=sweeps.BACKENDS, default="local", help="local processes and batching, or Ray"
    )
    p_sweep.add_argument("--address", metavar="ADDR", help="the Ray cluster (default: start a local one)")
    p_sweep.add_argument(
        "--workers",
        "-j",
        type=int,
        metavar="N",
        help="threads or processes of the local backend (default: cores)",
    )
    p_sweep.add_argument(
        "--batch", type=int, default=sweeps.DEFAULT_BATCH, help="runs stepped in lockstep, and per Ray task"
    )
    p_sweep.add_argument("--quiet", "-q", action="store_true", help="no progress; print only the directory")
    p_sweep.set_defaults(func=_cmd_sweep)

    p_rep = sub.add_parser("report", help="rebuild report.md and figures from saved results")
    p_rep.add_argument("results", metavar="RESULTS_DIR", help="a bench or compare directory")
    p_rep.add_argument(
        "--recording", action="store_true", help="also rebuild recording.rrd (the overview: a tab per task)"
    )
    p_rep.add_argument(
        "--run-figures",
        action="store_true",
        help="also draw the per-run figures that are missing (of every run, or of those --run names)",
    )
    p_rep.add_argument(
        "--run-recordings",
        action="store_true",
        help="write the own rerun recording of each run --run names (trials 1, 2 and the last, signals, "
        "metrics per iteration) to RESULTS_DIR/recordings/<stem>.rrd (alone: nothing else is rewritten)",
    )
    p_rep.add_argument(
        "--run",
        action="append",
        metavar="TASK/CONTROLLER",
        help="a run of the directory (srv02_rigid/sine/pd; under a condition set "
        "srv02_rigid/sine/pd@noise), repeatable",
    )
    p_rep.add_argument("--quiet", "-q", action="store_true", help="print only the path")
    p_rep.set_defaults(func=_cmd_report)

    p_ver = sub.add_parser(
        "verify", help="re-run a results directory's runs: is each bitwise identical to the saved one?"
    )
    p_ver.add_argument("results", metavar="RESULTS_DIR", help="a bench or compare directory")
    p_ver.add_argument("--jobs", "-j", type=int, metavar="N", help="worker processes (default 1)")
    p_ver.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    p_ver.set_defaults(func=_cmd_verify)
    for command in sub.choices.values():  # --debug after the sub-command too
        command.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=debug_help)
    return parser


#: the exit codes, the one place they are decided (:func:`main`; README "Exit codes")
EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
EXIT_CODES = {
    EXIT_OK: "done: every run complete",
    EXIT_FAILED: "a run failed, diverged or did not converge as required, or results could not be "
    "written or read back (what was finished is kept)",
    EXIT_USAGE: "bad input: an unknown name, an invalid task file, option or override, an output "
    "path that cannot be written; nothing was run",
    128 + signal.SIGINT: "interrupted by Ctrl-C (SIGINT); every finished trial is kept",
    128 + signal.SIGTERM: "stopped by SIGTERM; every finished trial is kept",
}


def _exit_codes_text() -> str:
    return "exit codes:\n" + "\n".join(f"  {code:<4} {text}" for code, text in EXIT_CODES.items())


class _Signals:
    """SIGTERM (and SIGINT) as KeyboardInterrupt while a command runs, remembering which
    signal came (:attr:`signum`); :meth:`deferred` holds one off while a file is saved, so
    that a run's ``.npz`` and ``.json`` always pair up."""

    def __init__(self):
        self.signum: int | None = None
        self._defer = 0
        self._pending = False
        self._old: dict[int, Any] = {}

    def _handler(self, signum, frame) -> None:
        if self.signum is None:
            self.signum = signum
        if self._defer:
            self._pending = True
            return
        raise KeyboardInterrupt

    def __enter__(self) -> _Signals:
        if threading.current_thread() is threading.main_thread():
            self._old = {s: signal.signal(s, self._handler) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)

    @contextlib.contextmanager
    def deferred(self) -> Iterator[None]:
        self._defer += 1
        try:
            yield
        finally:
            self._defer -= 1
            if not self._defer and self._pending:
                self._pending = False
                raise KeyboardInterrupt

    @property
    def code(self) -> int:
        """Returns the exit code of an interrupt: 128 + the signal (130 for Ctrl-C)."""
        return 128 + (self.signum or signal.SIGINT)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum or signal.SIGINT).name


def _failure(err: BaseException) -> tuple[int, str]:
    """Returns the exit code and the one-line message of a failure (the only mapping)."""
    if isinstance(err, DivergenceError | DamagedRun):
        return EXIT_FAILED, str(err)
    if isinstance(err, IlcError):
        return EXIT_USAGE, str(err)
    if isinstance(err, OSError):  # a write (or read) of results that failed mid-way
        name = err.filename2 or err.filename or ""  # a rename: its target is what was written
        return EXIT_FAILED, f"{name}: {err.strerror or err}" if name else f"{err.strerror or err}"
    if isinstance(err, RecursionError | MemoryError):
        return EXIT_FAILED, f"{type(err).__name__}: {err}"
    where = traceback.extract_tb(err.__traceback__)[-1] if err.__traceback__ else None
    loc = f" at {Path(where.filename).name}:{where.lineno}" if where else ""
    return EXIT_FAILED, f"internal error{loc}: {type(err).__name__}: {err} (--debug shows the traceback)"


def _check_counts(args) -> None:
    """Rejects counts below 1 (``-k 0``, ``-j 0``) and empty selectors (``--tasks ''``)."""
    for flag in ("iterations", "jobs", "workers", "samples", "batch"):
        value = getattr(args, flag, None)
        if value is not None and value < 1:
            raise ConfigError(f"--{flag}", str(value), "must be an integer >= 1")
    for flag in ("tasks", "controllers"):
        items = getattr(args, flag, None)
        if items is not None and not _split(items):
            raise ConfigError(f"--{flag}", repr(",".join(items)), "selects nothing: give names or patterns")


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the CLI; returns the exit code (:data:`EXIT_CODES`). Every failure is one line
    on stderr, ``ilc-mj: error: ...``, with no traceback unless ``--debug``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not args.debug:  # MuJoCo's instability warning: the run's own message says it, in one line
        logging.getLogger("absl").setLevel(logging.ERROR)
    with _Signals() as signals:
        args.signals = signals
        try:
            _check_counts(args)
            return args.func(args)
        except KeyboardInterrupt:
            print(f"ilc-mj: interrupted by {signals.name}", file=sys.stderr)
            return signals.code
        except Exception as err:
            if args.debug:
                raise
            code, message = _failure(err)
            print(f"ilc-mj: error: {message}", file=sys.stderr)
            return code


if __name__ == "__main__":
    sys.exit(main())
