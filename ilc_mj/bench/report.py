"""``report.md`` from a results directory: thesis tables with our numbers beside them.

Built only from saved files (``summary.json`` and ``runs/``), so ``ilc-mj report DIR``
rebuilds it at any time. Runs are grouped by their controller's ``table`` field (``Table
3.2``, ``Figs 3.19–3.23``, ``Table 4.1`` …; runs without one go under "Other runs"), and
each group is one markdown table: the thesis' reported numbers (the controller's
``[thesis]`` table, one column per key) beside ours — converged-at iteration, max |e| at
trial 1 and at the last trial, final RMS e and max |u|, whether the task file's
``[expect]`` holds. Below each table, per task, one figure of its controllers together
(:func:`~ilc_mj.bench.figures.plot_comparison`: max |e| per iteration, log scale, and the
last trial's |e(t)|). The per-run figures (tracking at trials 1, 2 and last, error,
input, recorded signals) are drawn on demand — ``ilc-mj bench --run-figures``, or
``ilc-mj report DIR --run-figures [--run TASK/CONTROLLER]`` (``build(run_figures=...)``)
afterwards — and linked where they exist; where not, the report says in one line how to
draw them (:func:`run_links`).

The "Variants" table (the literature's ILC variants, ``VARIANTS``) is a section of its own,
per plant and task: every variant beside the thesis' laws run on that task, with the extra
(probe) experiments, whether max |e| fell monotonically, the wall time and the model's
prediction of the first update against the observed one, and one convergence figure per
task with a line per variant (:func:`variants_section`).

The "Robustness" section (runs under the plants' condition sets) and a compare's matrix get
the same per-task figure for each task under each condition set (:func:`row_figures`).

The section that holds the flexible-arm runs (``FLEX_TASK``, thesis §3.4.2) also gets their
comparison table (RMS e, RMS s and the recorded tip deflection p per variant) and Figs
3.19–3.23 and max |p| per iteration, drawn from the saved runs (:data:`FLEX_FIGURES`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ilc_mj.bench import figures as figs
from ilc_mj.bench import matrix as mx
from ilc_mj.bench import sweep as sw
from ilc_mj.bench.layout import FIGURES, FINISHED, OTHER, REPORT, finished_runs, read_summary, table_key
from ilc_mj.plants.srv02_flex import TIP_SIGNAL
from ilc_mj.run import metrics
from ilc_mj.run.results import Run, atomic_write

#: the table of the literature's ILC variants (ilc_mj/control/policies/variants.py)
VARIANTS = "Variants"
#: what the per-run figures show (the report's line saying how to draw them)
RUN_FIGURES_WHAT = "tracking, error and input at trials 1, 2 and last; recorded signals"


@dataclass(frozen=True)
class ThesisFigure:
    """A thesis figure redrawn from one saved run at trials 1 and last; ``kind`` is
    ``tracking``, ``error`` or ``signal:<name>`` (a recorded signal)."""

    number: str
    controller: str
    kind: str
    caption: str

    @property
    def stem(self) -> str:
        """Returns the figure's file stem (``fig_3_19``)."""
        return "fig_" + self.number.replace(".", "_")


#: the flexible-arm task (thesis §3.4.2) and its variants with the smooth dead-zone inverse
#: and without it
FLEX_TASK = "srv02_flex/sine"
FLEX_WITH, FLEX_WITHOUT = "adaptive_dz", "adaptive_nodz"
FLEX_FIGURES = (
    ThesisFigure("3.19", FLEX_WITH, "signal:s", "sliding variable s, with the smooth dead-zone inverse"),
    ThesisFigure("3.20", FLEX_WITH, "tracking", "θ_d and θ, with the inverse"),
    ThesisFigure("3.21", FLEX_WITH, "error", "tracking error e, with the inverse"),
    ThesisFigure("3.22", FLEX_WITHOUT, "tracking", "θ_d and θ, without the inverse"),
    ThesisFigure("3.23", FLEX_WITHOUT, "error", "tracking error e, without the inverse"),
)


def slug(text: str) -> str:
    """Returns a file-name-safe version of ``text`` (``Table 3.2`` -> ``table_3_2``)."""
    return re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_") or "x"


def _fmt(x: float | None, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{x:.{digits}g}"


def _channels(run: Run, values: np.ndarray) -> str:
    """Formats per-channel display values: ``0.392°`` or ``x 0.012 m, z 0.03 m``."""
    units = ["°" if u == "deg" else f" {u}" for u in run.display_units()]
    if len(values) == 1:
        return f"{_fmt(float(values[0]))}{units[0]}"
    return ", ".join(f"{o} {_fmt(float(v))}{u}" for o, v, u in zip(run.outputs, values, units, strict=True))


def _thesis_value(value: Any) -> str:
    if isinstance(value, float):
        return _fmt(value)
    return str(value).replace("|", "\\|")


def _expect_cell(entry: dict[str, Any], run: Run | None) -> str:
    exp = entry.get("expect")
    if not exp:
        return "—"
    within = exp.get("converged_within")
    if run is None:
        return f"— (≤ {within})"
    # the run's status first: a diverged run's finished trials may all be within tolerance
    status = run.status if run.status != "complete" else entry.get("status", "complete")
    if status in ("diverged", "diverging"):
        return f"**no** (≤ {within}; {status})"
    if status != "complete":
        return f"— (≤ {within}; {status})"
    tol = exp.get("tolerance", run.tolerance)
    conv = metrics.converged_at(run.max_error, tol) if run.iterations else None
    ok = conv is not None and conv <= within
    if not ok and run.iterations < within:
        return f"— (≤ {within}; {run.iterations} run)"
    return f"{'yes' if ok else '**no**'} (≤ {within})"


def _tolerance_cell(run: Run | None, entry: dict[str, Any]) -> str:
    tol = run.tolerance if run is not None else entry.get("tolerance")
    if tol is None:
        return "—"
    angular = entry.get("angular") or (run.angular if run else ())
    if angular and all(angular):
        return f"{_fmt(math.degrees(tol), 3)}°"
    return f"{_fmt(tol, 3)}"


def md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return lines


def table_rows(group: Sequence[tuple[dict, Run | None]]) -> tuple[list[str], list[list[str]]]:
    """Returns (header, rows) of one thesis table: the thesis' numbers, then ours."""
    keys: list[str] = []
    for entry, _ in group:
        for k in entry.get("thesis", {}):
            if k not in keys:
                keys.append(k)
    header = (
        ["task", "controller"]
        + [f"thesis: {k.replace('_', ' ')}" for k in keys]
        + [
            "converged at",
            "tolerance",
            "max \\|e\\| trial 1",
            "max \\|e\\| last",
            "RMS e last",
            "max \\|u\\| last",
            "iterations",
            "expect",
            "status",
        ]
    )
    rows = []
    for entry, run in group:
        law = entry.get("law", "") + (", baseline" if entry.get("baseline") else "")
        cond = f" [{entry['condition']}]" if entry.get("condition") else ""
        row = [entry["task"] + cond, f"{entry['controller']} ({law})"]
        row += [_thesis_value(entry["thesis"][k]) if k in entry.get("thesis", {}) else "—" for k in keys]
        if run is not None and run.iterations:
            scale = run.display_scale()
            conv = run.converged_at
            row += [
                str(conv) if conv is not None else "not converged",
                _tolerance_cell(run, entry),
                _channels(run, run.max_error[0] * scale),
                _channels(run, run.max_error[-1] * scale),
                _channels(run, run.rms_error[-1] * scale),
                ", ".join(_fmt(float(v), 3) for v in run.max_input[-1]),
                str(run.iterations),
            ]
        else:
            row += ["—", _tolerance_cell(None, entry), "—", "—", "—", "—", "0"]
        status = entry["status"]
        if status != "complete" and entry.get("message"):
            status += f": {entry['message']}".replace("|", "\\|")[:160]
        row += [_expect_cell(entry, run), status]
        rows.append(row)
    return header, rows


def _rel(path: Path, root: Path) -> str:
    return path.relative_to(root).as_posix()


def _image(path: Path, root: Path, alt: str) -> str:
    return f"![{alt}]({_rel(path, root)})"


def build(
    directory: str | Path,
    *,
    figures: bool = True,
    run_figures: bool | Collection[str] = False,
) -> Path:
    """Writes ``directory/report.md`` (and its figures) from the saved results; returns its
    path. ``figures``: the per-task, thesis and matrix figures (redrawn every time).
    ``run_figures``: also draw the missing per-run figures, of every finished run (True)
    or of the runs of these stems; the report links those there either way."""
    directory = Path(directory)
    summary = read_summary(directory)
    fig_dir = directory / FIGURES
    kind = summary.get("kind", "bench")
    # a sweep's section reads its summary only (its runs can be hundreds)
    runs_on_disk = finished_runs(directory, summary) if kind != "sweep" else []
    loaded = {e["stem"]: (run, scene) for e, run, scene in runs_on_disk}
    entries = summary["jobs"]
    if figures and run_figures:
        chosen = None if run_figures is True else set(run_figures)
        draw_run_figures(
            [(e, r) for e, r, _ in runs_on_disk if chosen is None or e["stem"] in chosen], fig_dir
        )
    lines = _header(summary, directory)

    if kind == "sweep":
        if figures:
            sw.write_figures(summary, directory)
        lines += sw.report_lines(summary, directory, figures)
    elif kind == "compare":
        group = [(e, loaded.get(e["stem"], (None, None))[0]) for e in entries]
        header, rows = table_rows(group)
        lines += ["", "## Comparison", ""] + md_table(header, rows)
        runs = [r for _, r in group if r is not None and r.iterations]
        one_row = len({(e["task"], e.get("condition", "")) for e in entries}) == 1
        if figures and runs and one_row:
            path = fig_dir / "comparison.png"
            figs.plot_comparison(runs, path)
            lines += ["", _image(path, directory, "comparison")]
            lines += run_links(
                [(e, r) for e, r in group if r is not None and r.iterations], directory, fig_dir
            )
        # the matrix (rows task × condition): its own files always, a section when it has rows
        matrix = mx.build(group, f"compare {summary.get('run_id', directory.name)}")
        _, _, images = mx.write(directory, matrix, figures)
        if not one_row:
            lines += ["", "## Matrix", ""] + mx.explanation(matrix) + mx.markdown(matrix, images, level=3)
            if figures:
                lines += row_figures(group, directory, fig_dir, "compare", conditions_only=False)
    else:
        robust = mx.robustness_group(entries, {s: r for s, (r, _) in loaded.items()})
        groups: dict[str, list[tuple[dict, Run | None]]] = {}
        plain = [e for e in entries if not e.get("condition")]  # condition runs: Robustness
        for e in plain:
            groups.setdefault(e.get("table") or OTHER, []).append((e, loaded.get(e["stem"], (None, None))[0]))
        for name in sorted(groups, key=table_key):
            group = groups[name]
            if name == VARIANTS:  # its own section: every variant beside the thesis' laws
                lines += variants_section(group, plain, loaded, directory, fig_dir if figures else None)
                continue
            header, rows = table_rows(group)
            lines += ["", f"## {name}", ""] + md_table(header, rows)
            flex = [r for _, r in group if r is not None and r.iterations and r.task == FLEX_TASK]
            if flex:
                lines += flexible_arm(flex, directory, fig_dir if figures else None)
            if figures:
                lines += _group_figures(name, group, directory, fig_dir)
        if robust:
            lines += robustness_section(robust, directory, figures)
    incomplete = [e for e in entries if e["status"] not in FINISHED]
    if incomplete:
        lines += ["", "## Not finished", ""]
        lines += [
            f"- {e['task']}{f' [{c}]' if (c := e.get('condition')) else ''} · {e['controller']}: "
            f"{e['status']}" + (f" — {e['message']}" if e.get("message") else "")
            for e in incomplete
        ]
        command = "sweep" if kind == "sweep" else "bench"
        lines += ["", f"Run `ilc-mj {command} --resume {directory}` to finish them."]
    text = "\n".join(lines).rstrip() + "\n"
    path = directory / REPORT
    atomic_write(path, lambda f: f.write(text.encode()))
    return path


def _header(summary: dict[str, Any], directory: Path) -> list[str]:
    counts = summary.get("counts", {})
    total = len(summary["jobs"])
    kind = summary.get("kind", "bench")
    title = "ilc_mj benchmark" if kind == "bench" else f"ilc_mj {kind}"
    opts = summary.get("options", {})
    lines = [
        f"# {title} — {summary.get('run_id', directory.name)}",
        "",
        f"- jobs: {total} ({', '.join(f'{v} {k}' for k, v in sorted(counts.items()))})",
        f"- started {summary.get('created', '?')}, "
        + (f"finished {summary['finished']}" if summary.get("finished") else "**not finished** (interrupted)")
        + (f", wall time {summary['wall_time_s']:.1f} s" if summary.get("wall_time_s") else "")
        + f" on {summary.get('host', {}).get('cpus', '?')} cores "
        f"({summary.get('workers', '?')} workers)",
    ]
    if opts:
        lines.append(
            "- options: " + ", ".join(f"{k} = {v}" for k, v in opts.items() if v not in (None, False, [], {}))
        )
    versions = summary.get("versions", {})
    if versions:
        lines.append("- " + ", ".join(f"{k} {v}" for k, v in versions.items()))
    made = summary.get("provenance", {})
    if made.get("ilc_mj"):  # which code made it (each run's JSON: its task files' sha256 too)
        project = made["ilc_mj"]
        revision = project.get("revision")
        lines.append(
            f"- ilc_mj {project.get('version', '?')}, "
            + (f"revision {revision[:12]}" if revision else "no git revision")
            + (" with local changes" if project.get("dirty") else "")
            + (f", on {made['platform']}" if made.get("platform") else "")
        )
    if kind == "sweep":  # one controller, many runs: its own section says what is in it
        lines += [
            "",
            "*converged at* is the first trial whose max \\|e\\| is within the tolerance and "
            "stays so (`docs/conventions.md` §6).",
        ]
        return lines
    lines += [
        "",
        "Thesis columns come from each controller's `[thesis]` table in its task "
        "file; ours are measured on the full nonlinear MuJoCo model. max \\|e\\| is "
        "per output channel (° for angles, m otherwise); *converged at* is the first "
        "trial whose max \\|e\\| is within the tolerance and stays so (`docs/conventions.md` §6); "
        "*expect* checks the task file's `[expect]` (converged within N iterations).",
    ]
    if (directory / "recording.rrd").is_file():
        lines += ["", "Rerun recording: `recording.rrd` (open with `rerun recording.rrd`)."]
    return lines


def _label(entry: dict[str, Any]) -> str:
    """Returns how the report names a run: ``task · controller``, under a condition set
    ``task [condition] · controller``."""
    cond = f" [{entry['condition']}]" if entry.get("condition") else ""
    return f"{entry['task']}{cond} · {entry['controller']}"


def draw_run_figures(items: Sequence[tuple[dict, Run]], fig_dir: Path) -> list[str]:
    """Draws the per-run figures (:func:`~ilc_mj.bench.figures.run_figures`) of each run of
    ``items`` [(summary entry, Run)] that lacks any of them; returns the stems drawn."""
    drawn = []
    for entry, run in items:
        if run.iterations and not figs.has_run_figures(run, fig_dir, entry["stem"]):
            figs.run_figures(run, fig_dir, entry["stem"])
            drawn.append(entry["stem"])
    return drawn


@dataclass
class _Links:
    """The per-run figure links of a report section, and how many of its runs have none."""

    root: Path
    fig_dir: Path
    runs: int = 0
    missing: int = 0

    def lines(self, items: Sequence[tuple[dict, Run]]) -> list[str]:
        """Returns the lines linking the per-run figures of the runs of ``items`` that have
        them all (``**task · controller**: [tracking](...), ...``); counts the others."""
        lines: list[str] = []
        for entry, run in items:
            self.runs += 1
            stem = entry["stem"]
            if not figs.has_run_figures(run, self.fig_dir, stem):
                self.missing += 1
                continue
            links = [
                f"[{k.replace('_', ' ')}]({_rel(figs.run_figure_path(self.fig_dir, stem, k), self.root)})"
                for k in figs.run_figure_kinds(run)
            ]
            lines += ["", f"**{_label(entry)}**: " + ", ".join(links)]
        return lines

    def how_to(self) -> list[str]:
        """Returns the one line saying how to draw the missing per-run figures (none when
        every run of the section has them)."""
        if not self.missing:
            return []
        which = "these runs" if self.missing == self.runs else f"{self.missing} of these {self.runs} runs"
        return [
            "",
            f"Per-run figures ({RUN_FIGURES_WHAT}) are not drawn for {which}: "
            f"`ilc-mj report {self.root} --run-figures` draws them (`--run TASK/CONTROLLER` for one).",
        ]


def run_links(items: Sequence[tuple[dict, Run]], root: Path, fig_dir: Path) -> list[str]:
    """Returns the lines linking the per-run figures of the runs of ``items`` that have them
    and, when some run has not, one line saying how to draw them."""
    links = _Links(root, fig_dir)
    return links.lines(items) + links.how_to()


def _task_figure(items: Sequence[tuple[dict, Run]], path: Path, label: str, links: _Links) -> list[str]:
    """Draws one task's controllers together (:func:`~ilc_mj.bench.figures.plot_comparison`)
    at ``path``; returns its image line and the per-run links of ``items``."""
    title = f"{label}: max |e| per iteration, last trial's |e(t)|"
    figs.plot_comparison([r for _, r in items], path, title=title)
    return ["", _image(path, links.root, f"{label} comparison"), *links.lines(items)]


def _group_figures(
    name: str, group: Sequence[tuple[dict, Run | None]], root: Path, fig_dir: Path
) -> list[str]:
    """Returns a thesis table's figure lines: per task, its controllers of the table
    together (``<table>__<task>_comparison.png``) and their per-run figures' links."""
    by_task: dict[str, list[tuple[dict, Run]]] = {}
    for entry, run in group:
        if run is not None and run.iterations:
            by_task.setdefault(run.task, []).append((entry, run))
    links = _Links(root, fig_dir)
    lines: list[str] = []
    for task, items in by_task.items():
        path = fig_dir / f"{slug(name)}__{slug(task)}_comparison.png"
        lines += _task_figure(items, path, task, links)
    return lines + links.how_to()


def row_figures(
    group: Sequence[tuple[dict, Run | None]],
    root: Path,
    fig_dir: Path,
    prefix: str,
    conditions_only: bool = True,
) -> list[str]:
    """Returns a matrix's per-row figure lines under their own heading: for each task
    under each condition set (``conditions_only``; else each row), its controllers
    together (``<prefix>__<task>_<condition>_comparison.png``) and their per-run links."""
    rows: dict[tuple[str, str], list[tuple[dict, Run]]] = {}
    for entry, run in group:
        cond = entry.get("condition") or ""
        if run is not None and run.iterations and (cond or not conditions_only):
            rows.setdefault((entry["task"], cond), []).append((entry, run))
    if not rows:
        return []
    head = "Each task under its condition set" if conditions_only else "Each task and condition"
    links = _Links(root, fig_dir)
    lines = ["", f"### {head}"]
    for (task, cond), items in rows.items():
        path = fig_dir / f"{slug(prefix)}__{slug(task)}{'_' + slug(cond) if cond else ''}_comparison.png"
        lines += _task_figure(items, path, f"{task} [{cond}]" if cond else task, links)
    return lines + links.how_to()


def _rms_signal(run: Run, name: str) -> np.ndarray | None:
    """Returns RMS over time and channels of a recorded signal per trial, (K,), or None."""
    data = run.signals.get(name)
    if data is None or data.shape[0] != run.iterations:
        return None
    return np.sqrt(np.mean(np.square(data).reshape(data.shape[0], -1), axis=1))


def flexible_arm_rows(runs: Sequence[Run]) -> tuple[list[str], list[list[str]]]:
    """Returns (header, rows) of the flexible-arm comparison: per variant RMS e at trials 1
    and K, RMS s (rad/s) at trials 1 and K with their ratio, and max |p| (mm) over the run
    and in trial K, p being the tip deflection the plant records."""
    header = [
        "controller",
        "K",
        "RMS e trial 1 → K",
        "RMS s [rad/s] trial 1 → K",
        "max \\|p\\| [mm] run / trial K",
    ]
    rows = []
    for run in runs:
        scale = run.display_scale()
        rms_e = f"{_channels(run, run.rms_error[0] * scale)} → {_channels(run, run.rms_error[-1] * scale)}"
        s = _rms_signal(run, "s")
        if s is None:
            rms_s = "—"
        else:
            rms_s = f"{_fmt(s[0])} → {_fmt(s[-1])}" + (f" (×{_fmt(s[0] / s[-1], 3)})" if s[-1] > 0 else "")
        tip = run.signals.get(TIP_SIGNAL)
        if tip is not None and tip.shape[0] == run.iterations:
            peaks = metrics.max_abs(tip).max(axis=1) * 1e3
            p = f"{_fmt(float(peaks.max()), 3)} / {_fmt(float(peaks[-1]), 3)}"
        else:
            p = "—"
        rows.append([f"{run.controller} ({run.law})", str(run.iterations), rms_e, rms_s, p])
    return header, rows


def flexible_arm(runs: Sequence[Run], root: Path, fig_dir: Path | None) -> list[str]:
    """Returns the flexible-arm block of a report section: the comparison table, the two
    ratios of the thesis' claims and, with ``fig_dir``, Figs 3.19–3.23 (trials 1 and last)
    and max |p| per iteration, drawn there from ``runs`` (those of FLEX_TASK)."""
    first, last = FLEX_FIGURES[0].number, FLEX_FIGURES[-1].number
    lines = ["", f"### {FLEX_TASK}: dead-zone inverse, tip deflection, thesis Figs {first}–{last}", ""]
    header, rows = flexible_arm_rows(runs)
    lines += md_table(header, rows)
    by_name = {r.controller: r for r in runs}
    with_inv, without = by_name.get(FLEX_WITH), by_name.get(FLEX_WITHOUT)
    notes = []
    s = None if with_inv is None else _rms_signal(with_inv, "s")
    if s is not None and s[-1] > 0:
        notes.append(f"RMS s, trial 1 / trial {with_inv.iterations} ({FLEX_WITH}): ×{_fmt(s[0] / s[-1], 3)}")
    if with_inv is not None and without is not None and with_inv.rms_error[-1, 0] > 0:
        ratio = without.rms_error[-1, 0] / with_inv.rms_error[-1, 0]
        notes.append(
            f"RMS e at the last trial, without / with the inverse ({FLEX_WITHOUT}, trial "
            f"{without.iterations} / {FLEX_WITH}, trial {with_inv.iterations}): ×{_fmt(ratio, 3)}"
        )
    if notes:
        lines += [""] + [f"- {n}" for n in notes]
    if fig_dir is None:
        return lines
    for fig in FLEX_FIGURES:
        run = by_name.get(fig.controller)
        signal = fig.kind.removeprefix("signal:") if fig.kind.startswith("signal:") else None
        if run is None or (signal is not None and signal not in run.signals):
            continue
        trials = (1, -1)
        title = f"Fig {fig.number} (thesis): {fig.caption} — {run.controller}, trials 1 and {run.iterations}"
        path = fig_dir / f"{fig.stem}.png"
        if signal is not None:
            figs.plot_signal(run, signal, trials, path, title=title)
        elif fig.kind == "tracking":
            figs.plot_tracking(run, trials, path, title=title)
        else:
            figs.plot_error(run, trials, path, title=title)
        lines += ["", f"*Fig {fig.number}*: {fig.caption} ({run.controller}, trials 1 and {run.iterations})"]
        lines += ["", _image(path, root, f"Fig {fig.number}")]
    if any(TIP_SIGNAL in r.signals for r in runs):
        path = fig_dir / f"{slug(FLEX_TASK)}_tip_deflection.png"
        figs.plot_signal_peaks(
            runs,
            TIP_SIGNAL,
            path,
            scale=1e3,
            unit="mm",
            title=f"{FLEX_TASK}: tip deflection, max |p| per iteration",
        )
        lines += ["", "*Tip deflection*: max \\|p\\| per iteration, every variant", ""]
        lines += [_image(path, root, f"{FLEX_TASK} tip deflection")]
    return lines


def robustness_section(group: Sequence[tuple[dict, Run | None]], root: Path, figures: bool) -> list[str]:
    """Returns the "Robustness" section: the bench's runs under the plants' default
    condition sets (``[robustness]`` of ``tasks/<plant>/conditions.toml``) beside the same
    controllers on the task as it is, as a matrix (:mod:`ilc_mj.bench.matrix`: rows task ×
    condition, columns controllers; ``matrix.md``, ``matrix.json``, heat maps)."""
    matrix = mx.build(group, "Robustness")
    _, _, images = mx.write(root, matrix, figures)
    lines = ["", "## Robustness", ""] + mx.explanation(matrix) + mx.markdown(matrix, images, level=3)
    if figures:
        lines += row_figures(group, root, root / FIGURES, "Robustness")
    return lines


# --- the literature's variants -----------------------------------------------------------


def _monotone_cell(run: Run) -> str:
    """Returns ``yes`` when max |e| (over channels) never rose from one iteration to the
    next, else ``no (k)`` with the first iteration k where it rose."""
    values = run.max_error.max(axis=1)
    rose = np.flatnonzero(np.diff(values) > 0)
    return "yes" if rose.size == 0 else f"no ({int(rose[0]) + 2})"


def _first_update_cell(run: Run) -> str:
    """Returns ``predicted / observed (relative difference)`` of max |e| at iteration 2,
    from the run's theory, or —."""
    first = run.theory_summary().get("first_update")
    if not first:
        return "—"
    pred = np.asarray(first["predicted_max_abs_error_display"])
    obs = np.asarray(first["observed_max_abs_error_display"])
    rel = ", ".join("—" if r is None else f"{r:+.2g}" for r in first["relative_difference"])
    return f"{_channels(run, pred)} / {_channels(run, obs)} ({rel})"


def variants_rows(group: Sequence[tuple[dict, Run | None]]) -> tuple[list[str], list[list[str]]]:
    """Returns (header, rows) of one task's comparison: each run's converged-at, max |e| at
    trial 1 and last, RMS e and max |u| at the last trial, its extra experiments, whether it
    was monotone, its wall time, the model's convergence factor and the first update
    predicted against observed."""
    header = [
        "controller",
        "converged at",
        "max \\|e\\| trial 1 → last",
        "RMS e last",
        "max \\|u\\| last",
        "iterations + extra",
        "monotone",
        "wall [s]",
        "factor (model)",
        "first update: predicted / observed max \\|e\\|",
    ]
    rows = []
    for entry, run in group:
        row = [
            f"{entry['controller']} ({entry.get('law', '')})"
            + ("" if entry.get("table") == VARIANTS else ", thesis")
        ]
        if run is None or not run.iterations:
            rows.append(row + ["—"] * 8 + [entry["status"]])
            continue
        scale = run.display_scale()
        conv = run.converged_at
        factor = run.theory.get("factor")
        row += [
            str(conv) if conv is not None else "not converged",
            f"{_channels(run, run.max_error[0] * scale)} → {_channels(run, run.max_error[-1] * scale)}",
            _channels(run, run.rms_error[-1] * scale),
            ", ".join(_fmt(float(x), 3) for x in run.max_input[-1]),
            f"{run.iterations} + {run.extra_experiments}",
            _monotone_cell(run),
            _fmt(run.wall_time, 3),
            _fmt(factor, 6) if isinstance(factor, float) else "—",
            _first_update_cell(run),
        ]
        rows.append(row)
    return header, rows


def variants_section(
    group: Sequence[tuple[dict, Run | None]],
    entries: Sequence[dict],
    loaded: dict[str, tuple[Run | None, Any]],
    root: Path,
    fig_dir: Path | None,
) -> list[str]:
    """Returns the "Variants" section: per plant and task, the variants' runs beside the
    other (thesis) runs of that task (:func:`variants_rows`) and, with ``fig_dir``, max |e|
    per iteration with one line per variant (probe trials not counted as iterations)."""
    lines = [
        "",
        f"## {VARIANTS}",
        "",
        "The literature's ILC variants (`ilc_mj/control/policies/variants.py`), feed-forward "
        "from u₁ = 0, beside the thesis' laws on the same task. *iterations + extra*: learning "
        "trials and the extra (probe) experiments a law needs (the model-free gradient: one per "
        "update). *monotone*: max \\|e\\| never rose (else the first iteration where it did). "
        "*factor (model)*: ‖I − GL‖₂ of the law on the controller's model; *first update*: "
        "max \\|e\\| at iteration 2 as the model predicted it and as measured, with "
        "(predicted − observed)/observed.",
    ]
    tasks: dict[str, list[tuple[dict, Run | None]]] = {}
    for entry, run in group:
        tasks.setdefault(entry["task"], []).append((entry, run))
    links = None if fig_dir is None else _Links(root, fig_dir)
    plants: dict[str, list[str]] = {}
    for task in tasks:
        plants.setdefault(task.split("/")[0], []).append(task)
    for plant in sorted(plants):
        lines += ["", f"### {plant}"]
        for task in sorted(plants[plant]):
            others = [
                (e, loaded.get(e["stem"], (None, None))[0])
                for e in entries
                if e["task"] == task and e.get("table") != VARIANTS
            ]
            header, rows = variants_rows(tasks[task] + others)
            lines += ["", f"#### {task}", ""] + md_table(header, rows)
            runs = [r for _, r in tasks[task] if r is not None and r.iterations]
            if fig_dir is not None and runs:
                path = fig_dir / f"{slug(VARIANTS)}__{slug(task)}_convergence.png"
                labels = [
                    r.controller + (f" (+{r.extra_experiments} probe trials)" if r.extra_experiments else "")
                    for r in runs
                ]
                figs.plot_convergence(
                    runs, path, labels=labels, title=f"{task}: the variants, max |e| per iteration"
                )
                lines += ["", _image(path, root, f"{task} variants convergence")]
                lines += links.lines([(e, r) for e, r in tasks[task] if r is not None and r.iterations])
    return lines + (links.how_to() if links is not None else [])
