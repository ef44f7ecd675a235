"""Thesis Figs 3.19–3.23 (flexible link) and the "Flexible arm" comparison table.

    python -m ilc_mj.flex_figures OUTDIR              # run every variant, write PNGs + table
    python -m ilc_mj.flex_figures OUTDIR --runs DIR   # reuse runs saved in DIR (no simulation)

The figures are drawn by :mod:`ilc_mj.figures` (the code that draws every report figure);
this module only chooses runs and trials:

* Fig 3.19 — s at trials 1 and 10, thesis design (``adaptive_dz``)
* Fig 3.20 / 3.21 — θ_d, θ and e at trials 1 and 10 with the smooth inverse
* Fig 3.22 / 3.23 — the same without the inverse (``adaptive_nodz``)

plus ``flex_convergence.png`` (max |e| per iteration of every variant) and
``flex_tip_deflection.png``. Each run's tip deflection p (m) is measured from the physics
for every controller (the rigid-arm laws do not record it), see :class:`TipRecorder`.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ilc_mj.bench import figures
from ilc_mj.config import load_task
from ilc_mj.env import make
from ilc_mj.run.results import Run, run_stem, write_json
from ilc_mj.run.runner import run_controller

TASK = "srv02_flex/sine"
VARIANTS = ("adaptive_dz", "adaptive_nodz", "adaptive_oracle", "pd", "adaptive")
FIGURES = {  # file stem: (controller, kind, caption)
    "fig_3_19_s": ("adaptive_dz", "s", "sliding variable s at trials 1 and 10"),
    "fig_3_20_tracking_dz": ("adaptive_dz", "tracking", "tracking with the dead-zone inverse"),
    "fig_3_21_error_dz": ("adaptive_dz", "error", "tracking error with the dead-zone inverse"),
    "fig_3_22_tracking_nodz": ("adaptive_nodz", "tracking", "tracking without the inverse"),
    "fig_3_23_error_nodz": ("adaptive_nodz", "error", "tracking error without the inverse"),
}


class TipRecorder:
    """Environment wrapper that logs the tip deflection p (m) after every step.

    ``trials`` holds one (N,) array per finished episode; all else is the wrapped env's.
    """

    def __init__(self, env):
        self._env = env
        self.trials: list[np.ndarray] = []
        self._current: list[float] = []

    def reset(self):
        if self._current:
            self.trials.append(np.asarray(self._current))
        time_step = self._env.reset()
        self._current = [self._env.physics.tip_deflection()]
        return time_step

    def step(self, action):
        time_step = self._env.step(action)
        self._current.append(self._env.physics.tip_deflection())
        return time_step

    def finish(self) -> np.ndarray:
        """Returns p per trial, (K, N + 1) m (samples t_0 … t_N)."""
        if self._current:
            self.trials.append(np.asarray(self._current))
            self._current = []
        return np.stack(self.trials) if self.trials else np.zeros((0, 0))

    def __getattr__(self, name):
        return getattr(self._env, name)


def run_variant(name: str, iterations: int | None = None, spec=None) -> Run:
    """Runs one controller of the flexible task; ``run.signals["tip"]`` (K, N, 1) is p (m)
    at t_0 … t_{N−1}, like every other recorded signal."""
    spec = spec or load_task(TASK)
    recorder = TipRecorder(make(spec))
    run = run_controller(spec, name, iterations, env=recorder)
    run.signals["tip"] = recorder.finish()[: run.iterations, : run.t.shape[0], None]
    return run


def rms(x: np.ndarray) -> np.ndarray:
    """Returns the RMS over time of (K, N, ...) per trial, (K,)."""
    return np.sqrt(np.mean(np.square(x).reshape(x.shape[0], -1), axis=1))


def variant_row(run: Run) -> dict:
    """Returns one comparison-table row: RMS/max e (deg) at trials 1 and last, RMS s,
    converged-at, max |p| (mm) over the run and in the last trial, wall time (s)."""
    deg = np.degrees
    row = {
        "controller": run.controller,
        "law": run.law,
        "status": run.status,
        "iterations": run.iterations,
        "converged_at": run.converged_at,
        "tolerance_deg": None if run.tolerance is None else float(deg(run.tolerance)),
        "rms_e_deg": deg(run.rms_error[:, 0]).tolist(),
        "max_e_deg": deg(run.max_error[:, 0]).tolist(),
        "wall_time_s": round(run.wall_time, 2),
    }
    if "s" in run.signals:
        row["rms_s"] = rms(run.signals["s"]).tolist()
    if "tip" in run.signals:
        tip = np.abs(run.signals["tip"][..., 0]) * 1e3
        row["max_tip_mm"] = tip.max(axis=1).tolist()
    return row


def comparison_table(rows: Sequence[dict]) -> str:
    """Returns the markdown "Flexible arm" table of ``variant_row`` rows."""
    head = (
        "| controller | law | RMS e trial 1 [°] | RMS e trial K [°] | max e trial K [°] "
        "| RMS s 1 → K [rad/s] | converged at (tol) | max \\|p\\| run / trial K [mm] |"
    )
    lines = [head, "|" + "---|" * 8]
    for r in rows:
        k = r["iterations"]
        s = (
            f"{r['rms_s'][0]:.4f} → {r['rms_s'][-1]:.5f} (×{r['rms_s'][0] / r['rms_s'][-1]:.1f})"
            if "rms_s" in r and r["rms_s"][-1] > 0
            else "–"
        )
        conv = f"{r['converged_at'] if r['converged_at'] is not None else 'not'} ({r['tolerance_deg']:.2g}°)"
        tip = f"{max(r['max_tip_mm']):.2f} / {r['max_tip_mm'][-1]:.2f}" if "max_tip_mm" in r else "–"
        lines.append(
            f"| {r['controller']} | {r['law']} | {r['rms_e_deg'][0]:.3f} "
            f"| {r['rms_e_deg'][-1]:.4f} (K={k}) | {r['max_e_deg'][-1]:.3f} | {s} "
            f"| {conv} | {tip} |"
        )
    return "\n".join(lines) + "\n"


def plot_tip(runs: Sequence[Run], path: str | Path | None = None) -> Figure:
    """Plots max |p| per iteration (mm), one line per run."""
    fig = Figure(figsize=(7.5, 3.6), dpi=figures.DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for j, run in enumerate(runs):
        if "tip" not in run.signals:
            continue
        tip = np.abs(run.signals["tip"][..., 0]).max(axis=1) * 1e3
        ax.plot(
            np.arange(1, len(tip) + 1),
            tip,
            marker="o",
            ms=3,
            color=figures.VARIANT_COLOURS[j % len(figures.VARIANT_COLOURS)],
            label=run.controller,
        )
    ax.set_xlabel("iteration")
    ax.set_ylabel("max |p| [mm]")
    ax.set_title(f"{TASK}: tip deflection per iteration", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    ax.xaxis.get_major_locator().set_params(integer=True)
    if path is not None:
        figures.save_figure(fig, path)
    return fig


def thesis_figures(runs: dict[str, Run], outdir: str | Path) -> dict[str, Path]:
    """Writes Figs 3.19–3.23 (trials 1 and last) into ``outdir``; returns {stem: path}."""
    outdir = Path(outdir)
    out = {}
    for stem, (controller, kind, _caption) in FIGURES.items():
        run = runs.get(controller)
        if run is None or run.iterations == 0:
            continue
        trials = (1, -1)
        path = outdir / f"{stem}.png"
        if kind == "s":
            figures.plot_signal(run, "s", trials, path)
        elif kind == "tracking":
            figures.plot_tracking(run, trials, path)
        else:
            figures.plot_error(run, trials, path)
        out[stem] = path
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m ilc_mj.flex_figures",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("outdir", type=Path)
    parser.add_argument(
        "--runs", type=Path, default=None, help="reuse runs saved by an earlier call (their folder)"
    )
    parser.add_argument("--iterations", type=int, default=None, help="trials per variant")
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS))
    parser.add_argument("--jobs", type=int, default=1, help="variants run in parallel processes")
    args = parser.parse_args(argv)
    outdir: Path = args.outdir
    outdir.mkdir(parents=True, exist_ok=True)
    spec = load_task(TASK)
    runs: dict[str, Run] = {}
    if args.runs is not None:
        for name in args.variants:
            runs[name] = Run.load(args.runs / f"{run_stem(TASK, name)}.json")
    else:
        start = time.perf_counter()
        iterations = [args.iterations] * len(args.variants)
        if args.jobs > 1:
            with ProcessPoolExecutor(max_workers=args.jobs) as pool:
                done = list(pool.map(run_variant, args.variants, iterations))
        else:
            done = [run_variant(name, n, spec) for name, n in zip(args.variants, iterations, strict=True)]
        for name, run in zip(args.variants, done, strict=True):
            runs[name] = run
            run.save(outdir / "runs")
            print(f"{name}: {run.iterations} trials, {run.status}, {run.wall_time:.1f} s")
        print(f"all variants: {time.perf_counter() - start:.1f} s", flush=True)
    paths = thesis_figures(runs, outdir)
    figures.plot_convergence(list(runs.values()), outdir / "flex_convergence.png")
    plot_tip(list(runs.values()), outdir / "flex_tip_deflection.png")
    rows = [variant_row(run) for run in runs.values()]
    table = comparison_table(rows)
    (outdir / "flex_table.md").write_text(table)
    summary = {"task": TASK, "rows": rows}
    if "adaptive_dz" in runs and "adaptive_nodz" in runs:
        dz, nodz = runs["adaptive_dz"], runs["adaptive_nodz"]
        summary["rms_s_ratio_trial1_to_last"] = float(rms(dz.signals["s"])[0] / rms(dz.signals["s"])[-1])
        summary["rms_e_last_ratio_without_to_with"] = float(nodz.rms_error[-1, 0] / dz.rms_error[-1, 0])
    write_json(outdir / "flex_summary.json", summary)
    print(table)
    for key in ("rms_s_ratio_trial1_to_last", "rms_e_last_ratio_without_to_with"):
        if key in summary:
            print(f"{key}: {summary[key]:.2f}")
    print("figures:", ", ".join(str(p) for p in paths.values()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
