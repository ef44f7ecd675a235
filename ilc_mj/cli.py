"""Command line: ``ilc-mj list | show | run | bench | compare | score | report``.

``main(argv) -> int`` never lets a user error escape as a traceback: an
:class:`~ilc_mj.errors.IlcError` (bad task file, unknown name, bad override) prints one
line on stderr and returns 2.
"""

from __future__ import annotations

import argparse
import difflib
import shutil
import signal
import sys
import textwrap
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from ilc_mj.bench import report
from ilc_mj.bench.execute import Outcome, execute
from ilc_mj.bench.layout import (
    FIGURES,
    FINISHED,
    RECORDING,
    SUMMARY,
    finished_runs,
    new_run_id,
    read_summary,
    write_recording,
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
from ilc_mj.config import controller_overrides, describe_task, load_task, parse_set, task_names
from ilc_mj.env import make
from ilc_mj.errors import ConfigError, IlcError
from ilc_mj.run.fast import PATHS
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
        time_step = env.step(action)
        if not np.all(np.isfinite(time_step.observation["output"])):
            raise IlcError(f"{spec.name}: simulation diverged at t = {t:.3f} s")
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
    spec = load_task(args.task, **controller_overrides(args.controller, sets))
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
    bar = progress_bar(iterations, f"{spec.name} {args.controller}", args.quiet)
    live = _live_recording(args, spec)  # None unless --rrd / --spawn / --connect

    def on_trial(r) -> None:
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
        )
    finally:
        bar.close()
        if live is not None:
            rrd = live.close(run, keep=run is not None)
            if rrd is not None and not args.quiet:
                print(f"recording {rrd}")
    if not args.quiet:
        print(f"{spec.name} · {args.controller} ({run.law}) · {run.iterations} iterations")
    print(format_iteration_table(run))
    if run.status != "complete":
        print(f"status: {run.status}: {run.message}")
    out = Path(args.out) if args.out else Path("results") / "runs"
    path = run.save(out)
    if not args.quiet:
        print(f"saved {path} and {path.with_suffix('.npz').name}")
    return 0 if run.status == "complete" else (130 if run.status == "interrupted" else 1)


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
            f"{entry['task']} · {entry['controller']}: {entry['status']}"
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
        jobs = [Job.from_dict(e) for e in summary["jobs"]]
        options = summary.get("options", {})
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
        directory = Path(args.out) if args.out else new_run_id(Path("results"))
        if (directory / SUMMARY).is_file():
            raise IlcError(
                f"{directory} already holds results; finish them with "
                f"--resume {directory} or choose another --out"
            )
        options = {
            "quick": bool(args.quick),
            "tasks": _split(args.tasks),
            "controllers": _split(args.controllers),
            "iterations": args.iterations,
            "set": list(args.set or []),
        }
    if not jobs:
        raise IlcError("no jobs: no task in the catalogue configures a controller")
    reporter = _Reporter("bench", args.quiet)
    outcome = execute(
        jobs,
        directory,
        workers=args.jobs,
        kind="bench",
        options=options,
        resume=bool(args.resume),
        path=args.path,
        on_start=reporter.start,
        on_done=reporter.done,
        on_trial=reporter.trial,
    )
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
    print(
        f"{len(outcome.summary['jobs'])} jobs: "
        + ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
        + f" in {outcome.summary.get('wall_time_s', 0):.1f} s"
    )
    for j in outcome.summary["jobs"]:
        if j["status"] not in ("complete",):
            print(f"  {j['task']} · {j['controller']}: {j['status']}: {j.get('message', '')}")


def _cmd_compare(args) -> int:
    """``ilc-mj compare TASK --controllers a,b``: one table, one figure, one recording."""
    sets = parse_set(args.set or [])
    jobs = plan([args.task], _split(args.controllers), args.iterations, sets, require_all=True)
    if not jobs:
        raise IlcError(f"{args.task}: the task configures no controller")
    if args.out:
        directory = Path(args.out)
        if (directory / SUMMARY).is_file():
            raise IlcError(f"{directory} already holds results; choose another --out")
    else:
        directory = new_run_id(Path("results"))
        directory = directory.with_name(f"compare-{args.task.replace('/', '_')}-{directory.name}")
    reporter = _Reporter("compare", args.quiet)
    options = {
        "task": args.task,
        "controllers": [j.controller for j in jobs],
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
    rrd = write_recording(directory, outcome.summary, **sink)
    path = report.build(directory)
    entries = outcome.summary["jobs"]
    loaded = {e["stem"]: run for e, run, _ in finished_runs(directory, outcome.summary)}
    header, rows = report.table_rows([(e, loaded.get(e["stem"])) for e in entries])
    if args.quiet:
        print(directory)
    else:
        print("\n".join(report.md_table(header, rows)))
        print(
            f"report {path}\nfigure {directory / FIGURES / 'comparison.png'}"
            + (f"\nrecording {rrd}" if rrd else "")
        )
    return outcome.exit_code


def _cmd_score(args) -> int:
    """``ilc-mj score LAW``: the law on every task of its plants beside the built-in
    controllers; a scorecard (:mod:`ilc_mj.bench.score`)."""
    sets = parse_set(args.set or [])
    scoring = plan_score(args.law, _split(args.tasks), args.iterations, sets, builtin=not args.alone)
    if args.out:
        directory = Path(args.out)
    else:
        stamp = new_run_id(Path("results"))
        directory = stamp.with_name(f"score-{scoring.controller}-{stamp.name}")
    clash = [directory / c / SUMMARY for c in scoring.jobs if (directory / c / SUMMARY).is_file()]
    if clash or (directory / SCORECARD_JSON).is_file():
        raise IlcError(f"{directory} already holds results; choose another --out")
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


def _cmd_report(args) -> int:
    """``ilc-mj report RESULTS_DIR``: rebuild report.md and every figure from saved files."""
    directory = Path(args.results)
    summary = read_summary(directory)
    rrd = None
    if args.recording or not (directory / RECORDING).is_file():
        rrd = write_recording(directory, summary)
    path = report.build(directory, run_figures=True)
    print(path if args.quiet else f"report {path}" + (f"\nrecording {rrd}" if rrd else ""))
    return 0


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


def _add_path(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--path",
        choices=PATHS,
        default="auto",
        help="how trials run: the fast path where it applies (auto), the fast path or an error "
        "(fast), or dm_control's env.step, the reference (dm_control); the run's JSON records it",
    )


def _last_max(run) -> str:
    scale = run.display_scale()
    return " ".join(f"{v:.3g}" for v in run.max_error[-1] * scale)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ilc-mj", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p_list = sub.add_parser("list", help="list the task catalogue")
    p_list.set_defaults(func=_cmd_list)

    p_show = sub.add_parser("show", help="a task's controllers: every resolved gain and where it came from")
    p_show.add_argument("task", help="catalogue name (qdrone/x) or a .toml path")
    p_show.add_argument(
        "--set", action="append", metavar="KEY=VALUE", help="override a task key (controllers.ilc.l_xy=2.0)"
    )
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
    p_run.set_defaults(func=_cmd_run)

    p_bench = sub.add_parser(
        "bench",
        help="the benchmark: every task and controller, headless, in parallel; results, recording and report",
    )
    p_bench.add_argument(
        "--quick", action="store_true", help="a first look: 3 iterations of a few tasks (< 30 s)"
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
    _add_path(p_bench)
    p_bench.set_defaults(func=_cmd_bench)

    p_cmp = sub.add_parser("compare", help="controllers of one task: one table, one figure, one recording")
    p_cmp.add_argument("task", help="catalogue name (srv02_rigid/sine)")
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
    p_score.add_argument("--jobs", "-j", type=int, metavar="N", help="worker processes")
    p_score.add_argument("--quiet", "-q", action="store_true", help="no progress; print only the directory")
    p_score.set_defaults(func=_cmd_score)

    p_rep = sub.add_parser("report", help="rebuild report.md and figures from saved results")
    p_rep.add_argument("results", metavar="RESULTS_DIR", help="a bench or compare directory")
    p_rep.add_argument("--recording", action="store_true", help="also rebuild recording.rrd")
    p_rep.add_argument("--quiet", "-q", action="store_true", help="print only the path")
    p_rep.set_defaults(func=_cmd_report)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the CLI; returns the exit code (2 for a user error, printed in one line)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "iterations", None) is not None and args.iterations < 1:
        print("ilc-mj: error: --iterations must be >= 1", file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except IlcError as err:
        print(f"ilc-mj: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ilc-mj: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
