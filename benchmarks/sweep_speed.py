"""The largest reference speed at which each law still converges, per plant (docs/limits.md).

    python benchmarks/sweep_speed.py [--plants srv02_rigid,qdrone] [--speeds 1,2,4,8]
                                     [--iterations K] [--jobs N] [--out sweep.json]

For every plant, the tasks below are run at ``speed`` × their reference speed: the
reference is time-scaled, y_d,s(t) = y_d(s·t), over T/s (the same path, s times faster;
the disturbances stay as they are, they are the plant's), by each of the task's learning
controllers (baselines left out) for its own number of iterations, or K. Printed per
task: for each controller and speed the trial it converged at ("—": not within the run,
"div": diverged), max |e| in the last trial (display units), the same over the trial
after its first 10 % (an error at the start is the reference moving off the state every
trial starts in: docs/limits.md) and "sat" when the input sat on an actuator bound (±10 V
on the arms, 0 or 5.5 N on a rotor) in more than 1 % of the last trial's samples; then
the largest converging speed. ``--out`` writes every row as JSON.

Runs are independent; ``--jobs`` (default: the number of cores) runs them in parallel.
The flexible arm at speed 1 is the 40 s task (10 trials ≈ 20 s per controller on an
unloaded core); the whole sweep is some 10 CPU-minutes.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ilc_mj.config import load_task, read_layers
from ilc_mj.env import make
from ilc_mj.run.runner import run_controller

#: per plant, the tasks whose reference is sped up: the thesis' and, on the rotorcraft, one
#: that starts at rest (the thesis' references there move at t = 0: docs/limits.md)
TASKS = {
    "srv02_rigid": ("srv02_rigid/sine",),
    "srv02_flex": ("srv02_flex/sine",),
    "qdrone": ("qdrone/xyz", "qdrone/figure8"),
    "gimbal": ("gimbal/roll", "gimbal/roll_yaw"),
}
SPEEDS = (1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0)
SATURATED = 0.01  # fraction of the last trial's samples on a bound that counts as saturated


def time_scaled(table: Any, speed: float) -> Any:
    """Returns a trajectory table (``ilc_mj.env.references``) traversed ``speed`` times
    faster: y(t) → y(speed·t). Numbers (constants) are returned as they are."""
    if not isinstance(table, dict):
        return table
    out = dict(table)
    kind = table.get("type")
    for key in ("frequency", "omega"):
        if key in out:
            out[key] = out[key] * speed
    for key in ("frequencies", "omegas"):
        if key in out:
            out[key] = [f * speed for f in out[key]]
    for key in ("until", "at", "duration", "fade_in"):
        if key in out:
            out[key] = out[key] / speed
    if kind == "t5exp":  # gain·(s t)⁵·exp(−rate·s t)
        out["gain"] = out["gain"] * speed**5
        out["rate"] = out["rate"] * speed
    if kind == "samples":
        raise ValueError("time-scaling a samples reference needs its time column scaled: not supported")
    if "segments" in out:
        out["segments"] = [time_scaled(seg, speed) for seg in out["segments"]]
    return out


def scaled_overrides(task: str, speed: float) -> dict[str, Any]:
    """Returns the task overrides that run ``task``'s reference ``speed`` times faster."""
    layers = read_layers(task)
    reference = next(layer.table for layer in layers.layers if layer.kind == "task").get("reference", {})
    spec = load_task(task)
    return {
        "reference": {ch: time_scaled(tab, speed) for ch, tab in reference.items()},
        "horizon_steps": max(1, round(spec.horizon_steps / speed)),
    }


@dataclass
class Row:
    plant: str
    task: str
    controller: str
    law: str
    speed: float
    iterations: int
    status: str
    converged_at: int | None
    last_max_error: list[float]  # display units (° for angles)
    after_start: list[float]  # the same, over the last trial's samples after its first 10 %
    saturated: float  # fraction of the last trial's input samples on a bound
    wall_s: float


def run_one(task: str, controller: str, speed: float, iterations: int | None) -> Row:
    spec = load_task(task, **scaled_overrides(task, speed))
    ctrl = spec.controllers[controller]
    start = time.perf_counter()
    run = run_controller(spec, controller, iterations or ctrl.iterations)
    wall = time.perf_counter() - start
    saturated = 0.0
    if run.iterations:
        bounds = make(spec).action_spec()
        u = run.u[-1]
        lo, hi = np.asarray(bounds.minimum), np.asarray(bounds.maximum)
        tol = 1e-6 * np.maximum(hi - lo, 1.0)
        saturated = float(np.mean(np.any((u <= lo + tol) | (u >= hi - tol), axis=1)))
    scale = run.display_scale()
    last = (run.max_error[-1] * scale).tolist() if run.iterations else []
    start = run.t.shape[0] // 10
    late = (np.abs(run.e[-1, start:]).max(axis=0) * scale).tolist() if run.iterations else []
    return Row(
        plant=spec.plant,
        task=task,
        controller=controller,
        law=ctrl.law,
        speed=speed,
        iterations=run.iterations,
        status=run.status,
        converged_at=run.converged_at,
        last_max_error=[round(v, 4) for v in last],
        after_start=[round(v, 4) for v in late],
        saturated=round(saturated, 4),
        wall_s=round(wall, 2),
    )


def _cell(row: Row) -> str:
    if row.status == "diverged":
        return f"div@{row.iterations + 1}"
    conv = str(row.converged_at) if row.converged_at else "—"
    err = "/".join(f"{v:.2g}" for v in row.last_max_error)
    late = "/".join(f"{v:.2g}" for v in row.after_start)
    return f"{conv} ({err}; {late}{', sat' if row.saturated > SATURATED else ''})"


def _print(rows: list[Row], speeds: list[float]) -> None:
    for task in dict.fromkeys(r.task for r in rows):
        mine = [r for r in rows if r.task == task]
        print(f"\n{task}: converged at (max |e| in the last trial; the same after its first 10 %; sat)")
        head = ["controller"] + [f"×{s:g}" for s in speeds] + ["largest"]
        table = []
        for ctrl in dict.fromkeys(r.controller for r in mine):
            by_speed = {r.speed: r for r in mine if r.controller == ctrl}
            ok = [s for s, r in by_speed.items() if r.converged_at is not None]
            cells = [_cell(by_speed[s]) if s in by_speed else "" for s in speeds]
            table.append([f"{ctrl} ({by_speed[speeds[0]].law})", *cells, f"×{max(ok):g}" if ok else "none"])
        widths = [max(len(x) for x in col) for col in zip(head, *table, strict=True)]
        for line in [head, *table]:
            print("  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True)).rstrip())


def _job(args: tuple[str, str, float, int | None]) -> Row:
    return run_one(*args)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plants", help="comma-separated plants (default: all four)")
    parser.add_argument(
        "--speeds", help=f"comma-separated factors (default {','.join(f'{s:g}' for s in SPEEDS)})"
    )
    parser.add_argument("--iterations", "-k", type=int, help="trials per run (default: each controller's)")
    parser.add_argument("--jobs", "-j", type=int, default=os.cpu_count(), help="worker processes")
    parser.add_argument("--out", help="write the rows as JSON here")
    args = parser.parse_args(argv)
    plants = args.plants.split(",") if args.plants else list(TASKS)
    speeds = [float(s) for s in args.speeds.split(",")] if args.speeds else list(SPEEDS)
    jobs = []
    for task in (t for plant in plants for t in TASKS[plant]):
        for name, ctrl in load_task(task).controllers.items():
            if not ctrl.baseline:
                jobs += [(task, name, s, args.iterations) for s in speeds]
    order = {key: i for i, key in enumerate(dict.fromkeys((j[0], j[1]) for j in jobs))}
    # longest first (the horizon shrinks with the speed): the best finish on few cores
    jobs.sort(key=lambda j: -load_task(j[0]).horizon_steps / j[2])
    start = time.perf_counter()
    if args.jobs and args.jobs > 1:
        for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ[v] = "1"
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            rows = list(pool.map(_job, jobs))
    else:
        rows = [_job(j) for j in jobs]
    rows.sort(key=lambda r: (order[(r.task, r.controller)], r.speed))
    _print(rows, speeds)
    cpu = sum(r.wall_s for r in rows)
    print(f"\n{len(rows)} runs, {cpu:.0f} s of run time, {time.perf_counter() - start:.0f} s wall")
    if args.out:
        with open(args.out, "w") as f:
            json.dump([asdict(r) for r in rows], f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
