"""The whole ``ilc-mj bench`` against the raw physics of its trials: CPU time, one run.

    python benchmarks/bench_whole.py [--tasks PATTERN ...] [--controllers PATTERN ...]
                                     [-k K] [--jobs N] [--run-figures] [--reference] [--keep DIR]

1. ``ilc-mj bench --out DIR -q`` (with the selection given; none: the whole catalogue, as
   ``make bench`` runs it) as a child process: its wall time and its CPU time, the child's
   and its workers' together (``RUSAGE_CHILDREN``, user + system).
2. ``raw``: every finished run's inputs — each trial's and probe trial's u, with the task's
   dead-zone, input disturbances and wind forces (``benchmarks/bench_step.py``'s
   ``_applied_inputs``) — replayed on its task's model as a plain ``mujoco.mj_step`` loop
   (``bench_step._raw``), CPU seconds of this process.
3. The ratio bench CPU / raw CPU (target 3×, issue 12); of it, the start-up of the bench's
   processes, the report's figures (one per task, the thesis figures, the heat maps:
   ``report.build`` redone in this process with and without them, CPU), with
   ``--run-figures`` (passed to the bench) every run's per-run figures, every run's saving
   (each redone in this process, CPU), and the rest (the trials, the laws' updates, the
   scene, the report's tables); and the jobs with the largest ratio of their wall time to
   their raw physics.

``--reference`` also runs the same bench with ``--path dm_control`` and compares the two run
by run (``benchmarks/compare_results.py``): identical results, and the reference's CPU.
The lead runs the whole catalogue (4–5 minutes on 2 cores); a selection (``--tasks
'srv02_rigid/*'``) gives the same ratio for its part.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "disable")
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402
from bench_step import _applied_inputs, _raw  # noqa: E402

import ilc_mj  # noqa: E402
from ilc_mj.bench import figures as figs  # noqa: E402
from ilc_mj.bench import report  # noqa: E402
from ilc_mj.bench.layout import finished_runs, read_summary  # noqa: E402
from ilc_mj.config import load_task  # noqa: E402

TARGET = 3.0


def _children_cpu() -> float:
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def run_bench(out: Path, args, path: str) -> tuple[float, float]:
    """Runs ``ilc-mj bench`` into ``out``; returns (wall s, CPU s of it and its workers)."""
    command = [
        str(Path(sys.executable).with_name("ilc-mj")),
        "bench",
        "--out",
        str(out),
        "-q",
        "--path",
        path,
    ]
    for flag, values in (("--tasks", args.tasks), ("--controllers", args.controllers)):
        for v in values or ():
            command += [flag, v]
    if args.iterations:
        command += ["-k", str(args.iterations)]
    if args.jobs:
        command += ["--jobs", str(args.jobs)]
    if args.run_figures:
        command += ["--run-figures"]
    cpu, wall = _children_cpu(), time.perf_counter()
    done = subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, check=False)
    wall, cpu = time.perf_counter() - wall, _children_cpu() - cpu
    if done.returncode not in (0, 1):  # 1: a run diverged or failed, which the bench reports
        raise SystemExit(f"ilc-mj bench exited {done.returncode}: {done.stderr.strip()[-500:]}")
    return wall, cpu


def startup_cpu() -> float:
    """Returns the CPU seconds of one Python process importing what a bench process imports
    (the CLI and its worker start from the same imports)."""
    cpu = _children_cpu()
    subprocess.run([sys.executable, "-c", "import ilc_mj.cli"], check=True)
    return _children_cpu() - cpu


def raw_seconds(directory: Path) -> dict[str, float]:
    """Returns each finished run's raw-physics CPU seconds, by stem."""
    out: dict[str, float] = {}
    summary = read_summary(directory)
    for entry, run, _ in finished_runs(directory, summary):
        spec = load_task(entry["task"], **entry.get("overrides", {}))
        env = ilc_mj.make(spec)
        n_sub = round(env.control_timestep() / env.physics.model.opt.timestep)
        inputs = list(run.u) + list(run.probes.get("u", np.zeros((0,) + run.u.shape[1:])))
        total = 0.0
        for u in inputs:
            ctrl, forces = _applied_inputs(env, spec, u)
            total += _raw(env, n_sub, ctrl, forces)
        out[entry["stem"]] = total
    return out


def output_seconds(directory: Path, run_figures: bool) -> tuple[float, float]:
    """Returns the CPU seconds of what every finished run writes besides its physics, redone
    here: with ``run_figures`` its per-run figures (``figures.run_figures``, as each bench
    job draws them with ``--run-figures``; else 0) and its saved arrays and JSON
    (``Run.save``)."""
    figures = saving = 0.0
    summary = read_summary(directory)
    with tempfile.TemporaryDirectory() as tmp:
        for entry, run, _ in finished_runs(directory, summary):
            start = time.process_time()
            if run_figures:
                figs.run_figures(run, Path(tmp), entry["stem"])
            middle = time.process_time()
            run.save(Path(tmp), entry["stem"])
            figures, saving = figures + middle - start, saving + time.process_time() - middle
    return figures, saving


def report_figure_seconds(directory: Path) -> float:
    """Returns the CPU seconds of the report's figures (what ``ilc-mj bench`` draws by
    default): ``report.build`` of the bench's results redone here, with its figures less
    without them (the tables, and reading the runs, are in both). The report it leaves is
    the bench's own (figures last)."""
    start = time.process_time()
    report.build(directory, figures=False)
    middle = time.process_time()
    report.build(directory)
    return (time.process_time() - middle) - (middle - start)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", action="append", help="only these tasks (ilc-mj bench --tasks)")
    parser.add_argument("--controllers", action="append", help="only these controllers")
    parser.add_argument("--iterations", "-k", type=int, help="trials per run (default: each controller's)")
    parser.add_argument("--jobs", "-j", type=int, help="bench worker processes (default: the cores)")
    parser.add_argument("--run-figures", action="store_true", help="bench --run-figures: per-run figures too")
    parser.add_argument("--reference", action="store_true", help="also the dm_control path, compared")
    parser.add_argument("--keep", metavar="DIR", help="keep the results under DIR (default: a temporary one)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.keep) if args.keep else Path(tmp)
        print(f"load before: {' '.join(f'{x:.2f}' for x in os.getloadavg())} ({os.cpu_count()} cores)")
        wall, cpu = run_bench(root / "fast", args, "auto")
        summary = read_summary(root / "fast")
        raw = raw_seconds(root / "fast")
        ref = run_bench(root / "dm_control", args, "dm_control") if args.reference else None
        print(f"load after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        raw_total = sum(raw.values())
        jobs, counts = len(summary["jobs"]), summary.get("counts")
        print(f"\nilc-mj bench: {jobs} runs ({counts}), {summary.get('workers')} workers")
        print(f"{'':38s} {'wall s':>8s} {'CPU s':>8s} {'CPU / raw':>10s}")
        print(f"{'raw physics (mj_step loop)':38s} {'':8s} {raw_total:8.1f} {1.0:10.2f}")
        ratio = cpu / raw_total
        print(f"{'bench (auto: fast path)':38s} {wall:8.1f} {cpu:8.1f} {ratio:10.2f}  (target ≤ {TARGET})")
        processes = 1 + (summary.get("workers") or 1) * (len(summary["jobs"]) > 1)
        start = processes * startup_cpu()
        label = f"  of which start-up ({processes} × imports)"
        print(f"{label:38s} {'':8s} {start:8.1f} {start / raw_total:10.2f}")
        # the report's first: the runs it reads stay in the page cache for the others
        drawn = report_figure_seconds(root / "fast")
        figures, saving = output_seconds(root / "fast", args.run_figures)
        parts = [("report figures (redrawn)", drawn)]
        if args.run_figures:
            parts.append(("per-run figures (redrawn)", figures))
        parts.append(("saving the runs (redone)", saving))
        for label, value in parts:
            print(f"{'  of which ' + label:38s} {'':8s} {value:8.1f} {value / raw_total:10.2f}")
        rest = cpu - start - drawn - figures - saving
        print(f"{'  the rest: trials, updates, tables':38s} {'':8s} {rest:8.1f} {rest / raw_total:10.2f}")
        if ref is not None:
            print(f"{'bench (dm_control path)':38s} {ref[0]:8.1f} {ref[1]:8.1f} {ref[1] / raw_total:10.2f}")
        print("\nlargest job wall time / its raw physics CPU:")
        walls = {e["stem"]: e.get("wall_time_s") or 0.0 for e in summary["jobs"]}
        worst = sorted(raw, key=lambda s: -walls[s] / max(raw[s], 1e-9))[:8]
        for stem in worst:
            share = walls[stem] / max(raw[stem], 1e-9)
            print(f"  {stem:52s} {walls[stem]:7.2f} s / {raw[stem]:6.2f} s = {share:6.1f}")
        if ref is not None:
            same = subprocess.run(
                [
                    sys.executable,
                    str(HERE / "compare_results.py"),
                    str(root / "dm_control"),
                    str(root / "fast"),
                ],
                capture_output=True,
                text=True,
                check=False,
            )
            verdict = "identical" if same.returncode == 0 else "DIFFERENT"
            print(f"\nfast path against dm_control path, run by run: {verdict}")
            if same.returncode != 0:
                print(same.stdout[-2000:])
    return 0


if __name__ == "__main__":
    sys.exit(main())
