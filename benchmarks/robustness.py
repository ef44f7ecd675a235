"""Where the ILC laws differ once trials stop being identical (issue 11's must-shows),
measured through the bench machinery (one process pool for every run):

1. ``srv02_rigid/sine`` under measurement noise: each law's error floor (the mean of the
   last 3 trials' max |e|, on the plant's noise-free error) against the noise level, for
   noise on θ (in encoder counts, 2π/4096 rad) with a clean rate sensor, the same noise on θ
   with ẏ computed from the noisy θ (``rate = "difference"``: a velocity estimated from the
   encoder, as on the real rig), and white noise on the measured rate ẏ alone (rad/s); the
   figure ``noise_floor.png``, and the Q-filtered law's (qpd) floor over
   the PD-type's at the ``noise`` set (one count on θ) and at each level.
2. ``qdrone/x`` with the wind ±30 % in amplitude per trial (condition set
   ``nonrepetitive``): each controller's floor beside the learning-off baseline
   (``feedback``), and as the task is.
3. ``srv02_rigid/sine`` with an initial-state error per trial (set ``initial_state``):
   which laws keep converging, and their floors.

Every law runs the same number of trials in part 1 (``--iterations``, default 20: the
PD-type law needs 10–12 to converge on this task, so its floor is read after it has);
parts 2 and 3 run each controller's own. Writes
``robustness.md``, ``robustness.json`` and ``noise_floor.png`` into ``--out`` (default
``results/robustness-<time>``) beside the runs, and prints the tables::

    .venv/bin/python benchmarks/robustness.py [--iterations 20] [--jobs N] [--out DIR]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ilc_mj.bench import figures as figs
from ilc_mj.bench import matrix as mx
from ilc_mj.bench.execute import execute
from ilc_mj.bench.layout import finished_runs, new_run_id
from ilc_mj.bench.plan import make_job
from ilc_mj.config import condition_overrides, load_task

ARM = "srv02_rigid/sine"
DRONE = "qdrone/x"
#: the laws of part 1: unfiltered PD-type, its Q-filtered variant, norm-optimal, adaptive
NOISE_LAWS = ("pd", "qpd", "norm_optimal", "adaptive")
THETA_COUNTS = (0.0, 0.5, 1.0, 2.0, 4.0)  # σ on θ, in encoder counts
RATE_STD = (0.0, 0.025, 0.05, 0.1, 0.2)  # σ on ẏ, rad/s
DRONE_CONTROLLERS = ("ilc", "ilc_param", "norm_optimal", "qpd", "feedback")
#: qpd with a lower Q cut-off, and with half its learning gain k_d, at σ(ẏ) = WHY_RATE
WHY_RATE = 0.1
WHY = {"why_cutoff_5hz": {"cutoff": 5.0}, "why_cutoff_2hz": {"cutoff": 2.0}, "why_half_kd": {"kd": 0.325}}


def encoder_count() -> float:
    """Returns one count of the SRV02's encoder (rad), from the task that models it."""
    return 2.0 * math.pi / load_task("srv02_rigid/sine_realistic").sensing.encoder_counts


def _label(kind: str, level: float) -> str:
    return f"{kind}_{level:g}".replace(".", "p")


def plan_jobs(iterations: int) -> list:
    """Returns every job of the three parts, each tagged with its condition label."""
    count = encoder_count()
    jobs = []
    for law in NOISE_LAWS:
        for n in THETA_COUNTS:
            keys = {"conditions.noise.servo_angle.std": n * count} if n else {}
            jobs.append(
                dataclasses.replace(make_job(ARM, law, iterations, keys), condition=_label("theta", n))
            )
        for n in THETA_COUNTS[1:]:
            keys = {
                "conditions.noise.servo_angle.std": n * count,
                "conditions.noise.servo_angle.rate": "difference",
            }
            jobs.append(
                dataclasses.replace(make_job(ARM, law, iterations, keys), condition=_label("encoder", n))
            )
        for s in RATE_STD[1:]:
            keys = {"conditions.noise.servo_angle.rate_std": s}
            jobs.append(
                dataclasses.replace(make_job(ARM, law, iterations, keys), condition=_label("rate", s))
            )
    for label, gains in WHY.items():  # qpd variants at one ẏ noise level: what lowers its floor
        keys = {
            "conditions.noise.servo_angle.rate_std": WHY_RATE,
            **{f"controllers.qpd.{k}": v for k, v in gains.items()},
        }
        jobs.append(dataclasses.replace(make_job(ARM, "qpd", iterations, keys), condition=label))
    for cond in ("none", "nonrepetitive"):
        keys = condition_overrides("qdrone", cond)
        for name in DRONE_CONTROLLERS:
            job = make_job(DRONE, name, None, keys)
            jobs.append(dataclasses.replace(job, condition="" if cond == "none" else cond))
    arm = load_task(ARM)
    for cond in ("none", "initial_state"):
        keys = condition_overrides("srv02_rigid", cond)
        for name in arm.controllers:
            job = make_job(ARM, name, None, keys)
            jobs.append(dataclasses.replace(job, condition=f"arm_{cond}"))
    return jobs


def _floor(c: dict | None) -> float:
    return math.nan if c is None or c.get("error_floor") is None else c["error_floor"]["value"]


def noise_figure(cells: dict, path: Path) -> Path:
    """Draws each law's error floor against the noise level: θ noise (counts), ẏ noise."""
    fig = Figure(figsize=(14.0, 4.2), dpi=figs.DPI)
    FigureCanvasAgg(fig)
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.14, top=0.86, wspace=0.25)
    ax_t, ax_e, ax_r = fig.subplots(1, 3)
    for j, law in enumerate(NOISE_LAWS):
        colour = figs.VARIANT_COLOURS[j % len(figs.VARIANT_COLOURS)]
        theta = [_floor(cells.get((_label("theta", n), law))) for n in THETA_COUNTS]
        enc = [theta[0]] + [_floor(cells.get((_label("encoder", n), law))) for n in THETA_COUNTS[1:]]
        rate = [theta[0]] + [_floor(cells.get((_label("rate", s), law))) for s in RATE_STD[1:]]
        ax_t.semilogy(THETA_COUNTS, theta, marker="o", color=colour, label=law)
        ax_e.semilogy(THETA_COUNTS, enc, marker="o", color=colour, label=law)
        ax_r.semilogy(RATE_STD, rate, marker="o", color=colour, label=law)
    ax_t.set_xlabel("σ of the noise on θ [encoder counts, 2π/4096 rad]")
    ax_e.set_xlabel("σ of the noise on θ [encoder counts]; ẏ differenced from θ")
    ax_r.set_xlabel("σ of white noise on the measured rate ẏ [rad/s]")
    panels = (
        (ax_t, "noise on θ (ẏ a clean sensor)"),
        (ax_e, "noise on θ, ẏ from the noisy θ"),
        (ax_r, "noise on ẏ (θ clean)"),
    )
    for ax, what in panels:
        ax.set_ylabel("error floor [°] (mean max |e|, last 3 trials)")
        ax.set_title(f"{ARM}: {what}", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("error floor on the noise-free error against the noise level", fontsize=10)
    return figs.save_figure(fig, path)


def _md(header: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"] + [
        "| " + " | ".join(r) + " |" for r in rows
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", "-k", type=int, default=20, help="trials per law in part 1")
    parser.add_argument("--jobs", "-j", type=int, help="worker processes (default: the cores)")
    parser.add_argument("--out", type=Path, help="results directory")
    args = parser.parse_args()
    out = args.out or new_run_id(Path("results")).with_name(f"robustness-{new_run_id(Path('results')).name}")
    jobs = plan_jobs(args.iterations)
    t0 = time.perf_counter()
    outcome = execute(jobs, out, workers=args.jobs, kind="robustness", figures=False)
    wall = time.perf_counter() - t0
    loaded = {e["stem"]: run for e, run, _ in finished_runs(out, outcome.summary)}
    entries = outcome.summary["jobs"]
    cells = {(e["condition"], e["controller"]): mx.cell(e, loaded.get(e["stem"])) for e in entries}
    cells_by_task = {
        (e["task"], e["condition"], e["controller"]): cells[(e["condition"], e["controller"])]
        for e in entries
    }
    lines = [
        f"# Robustness measurements ({len(jobs)} runs in {wall:.0f} s, {outcome.summary['workers']} workers)",
        "",
    ]

    # 1. noise on the rigid arm
    noise_figure(cells, out / "noise_floor.png")
    header = ["noise", *NOISE_LAWS, "qpd / pd"]
    rows = []
    levels = [("θ", n, _label("theta", n), "counts") for n in THETA_COUNTS]
    levels += [("θ, ẏ from θ:", n, _label("encoder", n), "counts") for n in THETA_COUNTS[1:]]
    levels += [("ẏ", s, _label("rate", s), "rad/s") for s in RATE_STD[1:]]
    for what, level, label, unit in levels:
        floors = [_floor(cells.get((label, law))) for law in NOISE_LAWS]
        ratio = floors[1] / floors[0] if floors[0] > 0 else math.nan
        rows.append([f"{what} σ = {level:g} {unit}", *(f"{f:.4g}°" for f in floors), f"{ratio:.3g}"])
    lines += [f"## 1. {ARM}: error floor under measurement noise ({args.iterations} trials each)", ""]
    lines += _md(header, rows) + ["", "![noise floor](noise_floor.png)", ""]
    base = _floor(cells.get((_label("rate", WHY_RATE), "qpd")))
    lines += [f"qpd at ẏ σ = {WHY_RATE:g} rad/s: default (20 Hz Q, k_d = 0.65) {base:.4g}°"]
    for label, gains in WHY.items():
        text = ", ".join(f"{k} = {v:g}" for k, v in gains.items())
        lines.append(f"- {text}: {_floor(cells.get((label, 'qpd'))):.4g}°")
    lines.append("")

    # 2. non-repetitive wind on the QDrone
    lines += [f"## 2. {DRONE}: wind ±30 % in amplitude per trial (set nonrepetitive)", ""]
    header = ["controller", "floor, as the task is", "floor, wind ±30 %", "converged at (as is / ±30 %)"]
    rows = []
    for name in DRONE_CONTROLLERS:
        plain, windy = cells_by_task.get((DRONE, "", name)), cells_by_task.get((DRONE, "nonrepetitive", name))
        rows.append(
            [
                name + (" (learning off)" if plain and plain.get("baseline") else ""),
                mx.cell_text(plain, "error_floor"),
                mx.cell_text(windy, "error_floor"),
                f"{mx.cell_text(plain, 'converged_at')} / {mx.cell_text(windy, 'converged_at')}",
            ]
        )
    lines += _md(header, rows) + [""]

    # 3. initial-state error on the rigid arm
    lines += [f"## 3. {ARM}: initial-state error per trial (set initial_state)", ""]
    header = [
        "controller",
        "converged at (as is / with the error)",
        "floor as is",
        "floor with the error",
        "status",
    ]
    rows = []
    for name in load_task(ARM).controllers:
        plain, off = cells.get(("arm_none", name)), cells.get(("arm_initial_state", name))
        rows.append(
            [
                name,
                f"{mx.cell_text(plain, 'converged_at')} / {mx.cell_text(off, 'converged_at')}",
                mx.cell_text(plain, "error_floor"),
                mx.cell_text(off, "error_floor"),
                off["status"] if off else "—",
            ]
        )
    lines += _md(header, rows)
    text = "\n".join(lines) + "\n"
    (out / "robustness.md").write_text(text)
    data = {
        "wall_time_s": round(wall, 1),
        "cells": {f"{t}|{c}|{n}": v for (t, c, n), v in cells_by_task.items()},
    }
    (out / "robustness.json").write_text(json.dumps(data, indent=1, default=float))
    print(text)
    print(f"figure {out / 'noise_floor.png'}; tables {out / 'robustness.md'}")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
