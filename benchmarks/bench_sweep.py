"""Sweep throughput: a model-uncertainty Monte Carlo against the raw physics of its trials,
with 1 and 2 workers and on Ray, all measured in this run.

    python benchmarks/bench_sweep.py [--task srv02_rigid/sine] [--controller pd]
                                     [--samples 64] [--trials 12] [--perturb mass=10%]
                                     [--horizon N] [--no-ray]

Measured, each once, on this machine (``uptime``'s load is printed before and after):

* ``raw``: the sweep's own inputs (each sample's applied ctrl of each trial, on its
  perturbed model) replayed as a plain ``mujoco.mj_step`` loop (``raw loop``) and as one
  single-threaded ``mujoco.rollout`` call per trial (``raw C``): CPU seconds of this
  process (``benchmarks/bench_step.py``'s definitions);
* ``batched``: :func:`ilc_mj.bench.sweep.run_points` over every sample as one lockstep batch
  (runs in memory, nothing written): one single-threaded call per trial, one 2-thread call
  per trial, and two lockstep groups of single-threaded calls (what ``--workers 2`` runs):
  wall and CPU seconds;
* ``sweep``: the whole ``ilc-mj sweep`` (:func:`~ilc_mj.bench.sweep.execute_sweep`: plan,
  batches of 16, each run's .npz + .json, summary, figures) with 1 and 2 workers, and with
  the Ray backend on a local Ray instance of 2 CPUs (first run: the workers start and
  import ilc_mj; second run: warm workers; its CPU column is this process's only, the
  driver's).

Targets (issue 12), as same-run ratios: the 1-worker sweep within 1.5× of the raw trials,
and ≥ 1.7× faster on 2 cores than on 1. On a machine shared with other work the wall
times move with the load; the CPU ratio on one core does not.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "disable")
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core means one: numpy's BLAS threads off

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_step import _applied_inputs, _raw, _raw_c  # noqa: E402
from mujoco import rollout  # noqa: E402

import ilc_mj  # noqa: E402
from ilc_mj.bench import sweep as sw  # noqa: E402
from ilc_mj.run.results import Run  # noqa: E402


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _timed(fn):
    """Returns (result, wall s, CPU s of this process)."""
    wall, cpu = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - wall, time.process_time() - cpu


def raw_seconds(sweep: sw.Sweep, points, runs) -> tuple[float, float]:
    """Returns CPU seconds of the sweep's applied inputs as (mj_step loop, rollout per trial)."""
    spec = sweep.spec()
    pool = rollout.Rollout(nthread=0)
    loop = c = 0.0
    for point, run in zip(points, runs, strict=True):
        env = ilc_mj.make(spec)
        sw.scale_plant(env.physics.model.ptr, env.physics.data.ptr, spec.plant, point.factors)
        n_sub = round(env.control_timestep() / env.physics.model.opt.timestep)
        for u in run.u:
            ctrl, forces = _applied_inputs(env, spec, u)
            loop += _raw(env, n_sub, ctrl, forces)
            c += _raw_c(env, n_sub, ctrl, forces, pool)
    pool.close()
    return loop, c


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="srv02_rigid/sine")
    parser.add_argument("--controller", default="pd")
    parser.add_argument("--samples", type=int, default=64)
    parser.add_argument("--trials", type=int, default=12)
    parser.add_argument("--perturb", action="append", default=None, help="NAME=P%% (default mass=10%%)")
    parser.add_argument("--horizon", type=int, help="control steps per trial (default: the task's)")
    parser.add_argument("--no-ray", action="store_true", help="skip the Ray backend")
    parser.add_argument(
        "--repeat", type=int, default=1, help="batched runs: best of R, 1 and 2 threads interleaved"
    )
    parser.add_argument("--batched-only", action="store_true", help="only the batched runs and raw")
    args = parser.parse_args()
    sets = {"horizon_steps": args.horizon} if args.horizon else {}
    sweep = sw.Sweep(
        args.task,
        args.controller,
        iterations=args.trials,
        sets=sets,
        perturb=tuple(sw.parse_perturb(args.perturb or ["mass=10%"])),
        samples=args.samples,
    )
    points = sw.plan_points(sweep)
    data, pts = sweep.to_dict(), [p.to_dict() for p in points]
    steps = args.samples * args.trials * sweep.spec().horizon_steps
    what = f"{args.samples} samples × {args.trials} trials"
    print(f"{args.task} · {args.controller}: {what}, {steps} control steps")
    print(f"load before: {_load()} ({os.cpu_count()} cores)")
    sw.run_points(data, pts[:1], threads=1)  # warm-up: imports, the first model
    rows: list[tuple[str, float, float]] = []
    best: dict[tuple[int, int], tuple[float, float]] = {}
    ways = {(1, 1): "batched, 1 thread", (2, 1): "batched, one 2-thread call", (1, 2): "batched, 2 groups"}
    for _ in range(args.repeat):  # interleaved: a busy neighbour slows each alike
        for threads, groups in ways:
            results, w, c = _timed(lambda t=threads, g=groups: sw.run_points(data, pts, threads=t, groups=g))
            if (threads, groups) not in best or w < best[threads, groups][0]:
                best[threads, groups] = (w, c)
    runs = [r for _, r in results]
    assert all(isinstance(r, Run) and r.status == "complete" for r in runs), "a run did not complete"
    for key, label in ways.items():
        rows.append((label, *best[key]))
    (wall, cpu), (wall2, _), (wall_g, _) = best[1, 1], best[2, 1], best[1, 2]
    raw_loop, raw_c = raw_seconds(sweep, points, runs)
    with tempfile.TemporaryDirectory() as tmp:
        if args.batched_only:
            args.no_ray = True
        for workers in (1, 2) if not args.batched_only else ():
            _, w, c = _timed(lambda w=workers: sw.execute_sweep(sweep, Path(tmp) / f"local{w}", workers=w))
            rows.append((f"sweep, local, {workers} worker{'s' * (workers > 1)}", w, c))
        if not args.no_ray:
            try:
                ray = sw.import_ray()
            except ilc_mj.IlcError as err:
                print(f"Ray: skipped ({err})")
            else:
                _, w, c = _timed(lambda: ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False))
                print(f"Ray start: {w:.1f} s")
                for label in ("cold", "warm"):
                    _, w, c = _timed(
                        lambda label=label: sw.execute_sweep(sweep, Path(tmp) / label, backend="ray")
                    )
                    rows.append((f"sweep, ray (2 CPUs), {label} workers", w, c))
                ray.shutdown()
    print(f"load after: {_load()}")
    print(f"\nraw physics of the same inputs (CPU s): mj_step loop {raw_loop:.2f}, rollout {raw_c:.2f}")
    print(f"{'':38s} {'wall s':>8s} {'CPU s':>8s} {'wall/raw':>9s} {'CPU/raw':>8s} {'µs/step':>8s}")
    for label, w, c in rows:
        print(f"{label:38s} {w:8.2f} {c:8.2f} {w / raw_loop:9.2f} {c / raw_loop:8.2f} {1e6 * w / steps:8.2f}")
    one = dict((label, w) for label, w, _ in rows)
    print(
        f"\n1 → 2 cores (batched): one 2-thread call {wall / wall2:.2f}×, 2 groups {wall / wall_g:.2f}× "
        "faster (target ≥ 1.7); "
        f"1 thread: CPU {cpu / raw_loop:.2f}× the raw loop, {cpu / raw_c:.2f}× raw C (target ≤ 1.5)"
    )
    if args.batched_only:
        return 0
    s1, s2 = one["sweep, local, 1 worker"], one["sweep, local, 2 workers"]
    print(
        f"whole sweep, 1 → 2 workers: {s1 / s2:.2f}× faster; 1 worker: wall {s1 / raw_loop:.2f}× the raw loop"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
