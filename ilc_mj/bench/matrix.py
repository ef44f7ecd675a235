"""The comparison matrix of ``ilc-mj compare --tasks … --controllers … --conditions …`` and
of the bench report's "Robustness" section: rows task × condition, columns controllers.

A *condition* is a named set of a plant's ``tasks/<plant>/conditions.toml`` (measurement
noise, non-repetitive disturbances, initial-state error, plant variation; ``none``, built
in, is the task as it is). :func:`condition_jobs` lays a set's ``[conditions]`` keys over
every task as overrides (:func:`ilc_mj.config.condition_overrides`) and tags the job with
the set's name, so the runs of one task and controller under several conditions live side
by side in one results directory (``runs/<task>__<controller>@<condition>.json``).

Every cell holds the metrics of :data:`METRICS`, computed from the saved run (the recorded
e is the plant's noise-free error, what the plant did, whatever noise the law saw):

- *converged at*: the first trial within the controller's tolerance that stays so;
- *final max |e|*: the last trial's, on the channel furthest from the tolerance;
- *error floor*: the mean of the last :data:`FLOOR_TRIALS` trials' max |e| (likewise);
- *monotone*: max |e| (over channels) never rose from one trial to the next;
- *max |u|*: over every trial, time and actuator;
- *extra experiments*: the probe trials a law needs besides its learning trials;
- *wall time*: the job's, s.

:func:`write` saves ``matrix.json`` and ``matrix.md`` into the results directory and one
heat map per metric into ``matrix/<metric>.png`` (errors coloured by their ratio to the
tolerance, on a log scale: green well within it, red outside).
"""

from __future__ import annotations

import dataclasses
import fnmatch
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ilc_mj.bench import figures as figs
from ilc_mj.bench.layout import FINISHED
from ilc_mj.bench.plan import Job, make_job, select_tasks
from ilc_mj.bench.rrlog import input_units
from ilc_mj.config import (
    NO_CONDITIONS,
    condition_note,
    condition_overrides,
    condition_sets,
    conditions_path,
    controller_overrides,
    load_task,
    robustness_plan,
    task_names,
)
from ilc_mj.errors import ConfigError, IlcError
from ilc_mj.run.results import Run, atomic_write, write_json

#: trials the error floor is the mean of (the last ones)
FLOOR_TRIALS = 3
MATRIX_JSON = "matrix.json"
MATRIX_MD = "matrix.md"
#: the heat maps' folder in a results directory
HEATMAPS = "matrix"
FORMAT = 1
_SET_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]*")


@dataclass(frozen=True)
class Metric:
    """One metric of a matrix cell: its key, its title, and how its heat map is coloured
    (``tolerance``: log10 of the ratio to the tolerance; ``trials``: the trial count;
    ``flag``: yes / no; ``row``: relative to the row's largest value)."""

    key: str
    title: str
    colour: str


METRICS = (
    Metric("converged_at", "converged at", "trials"),
    Metric("final_max_error", "final max |e|", "tolerance"),
    Metric("error_floor", "error floor", "tolerance"),
    Metric("monotone", "monotone", "flag"),
    Metric("max_input", "max |u|", "row"),
    Metric("extra_experiments", "extra experiments", "row"),
    Metric("wall_time_s", "wall time [s]", "row"),
)
METRIC_KEYS = tuple(m.key for m in METRICS)


def error_floor(run: Run, trials: int = FLOOR_TRIALS) -> list[float]:
    """Returns the mean of the last ``trials`` trials' max |e| per channel (display units)."""
    last = run.max_error[-trials:] * run.display_scale()
    return [float(v) for v in last.mean(axis=0)]


def condition_label(condition: str) -> str:
    """Returns how a job's condition is shown: its set name, ``none`` for the task as is."""
    return condition or NO_CONDITIONS


# --- planning -----------------------------------------------------------------------------


def _condition_keys(plant: str, condition: str, sets: Mapping[str, Any]) -> dict[str, Any]:
    keys = condition_overrides(plant, condition)
    clash = sorted(k for k in sets if k in keys)
    if clash:
        raise IlcError(f"--set {clash[0]}: also set by condition set {condition!r} of {plant}")
    return keys


def condition_jobs(
    tasks: Sequence[str],
    controllers: Sequence[str] | None,
    conditions: Sequence[str],
    iterations: int | None = None,
    sets: Mapping[str, Any] | None = None,
) -> list[Job]:
    """Returns the jobs of every (task, condition, controller): ``tasks`` catalogue names,
    ``controllers`` names (None: every controller of each task), ``conditions`` set names
    of the tasks' plants (``none``: the task as it is); ``iterations`` replaces each
    controller's own, ``sets`` are ``--set`` items for every job (gains of each
    controller or task keys). A controller that a task lacks is left out of that task's
    row (an error when no task has it); an unknown set name is a one-line error listing
    the plant's known ones."""
    if not conditions:
        raise IlcError("--conditions: give at least one condition set (none: the tasks as they are)")
    for cond in conditions:
        if not _SET_NAME.fullmatch(cond):
            raise ConfigError("--conditions", cond, "a condition set name is letters, digits, _ and -")
    jobs: list[Job] = []
    seen: set[str] = set()
    for task in tasks:
        base = load_task(task)
        wanted = (
            list(base.controllers) if not controllers else [c for c in controllers if c in base.controllers]
        )
        seen.update(wanted)
        for cond in conditions:
            keys = _condition_keys(base.plant, cond, sets or {})
            for name in wanted:
                overrides = {**keys, **controller_overrides(name, dict(sets or {}))}
                try:
                    job = make_job(task, name, iterations, overrides)
                except ConfigError as err:
                    if cond == NO_CONDITIONS or not str(err.key).startswith("conditions"):
                        raise
                    where = f"tasks/{base.plant}/{conditions_path(base.plant).name} [{cond}]"
                    raise ConfigError(where, "", str(err)) from None
                jobs.append(dataclasses.replace(job, condition="" if cond == NO_CONDITIONS else cond))
    missing = [c for c in controllers or () if c not in seen]
    if missing:
        raise ConfigError("--controllers", missing[0], f"no task of {', '.join(tasks)} configures it")
    return jobs


def robustness_jobs(
    tasks: Sequence[str] | None = None,
    controllers: Sequence[str] | None = None,
    iterations: int | None = None,
    sets: Mapping[str, Any] | None = None,
) -> list[Job]:
    """Returns the jobs of the bench report's "Robustness" section: for every plant, the
    ``[robustness]`` table of its conditions.toml (tasks, controllers, condition sets),
    each set but ``none`` (the bench runs the tasks as they are anyway). ``tasks`` and
    ``controllers`` (shell patterns) narrow it, as they narrow the bench."""
    jobs: list[Job] = []
    plants = sorted({n.split("/")[0] for n in task_names()})
    for plant in plants:
        plan = robustness_plan(plant)
        conds = [c for c in plan["conditions"] if c != NO_CONDITIONS]
        names = [f"{plant}/{t}" for t in plan["tasks"]]
        if tasks:
            names = [n for n in names if any(fnmatch.fnmatchcase(n, p) for p in tasks)]
        ctrls = [
            c
            for c in plan["controllers"]
            if not controllers or any(fnmatch.fnmatchcase(c, p) for p in controllers)
        ]
        if names and conds and ctrls:
            jobs += condition_jobs(names, ctrls, conds, iterations, sets)
    return jobs


# --- the matrix ---------------------------------------------------------------------------


def _worst_channel(run: Run, values: np.ndarray) -> tuple[float, int]:
    """Returns (the largest ratio of ``values`` (display units, per channel) to the
    tolerance, its channel)."""
    tol = run.tolerance if run.tolerance else 1.0
    ratios = np.asarray(values) / (tol * run.display_scale())
    c = int(np.argmax(ratios))
    return float(ratios[c]), c


def _error_value(run: Run, values: Sequence[float]) -> dict[str, Any]:
    ratio, c = _worst_channel(run, np.asarray(values))
    unit = run.display_units()[c]
    return {
        "value": round(float(values[c]), 9),
        "unit": unit,
        "channel": run.outputs[c],
        "ratio": round(ratio, 9),
        "per_channel": [round(float(v), 9) for v in values],
    }


def cell(entry: Mapping[str, Any], run: Run | None) -> dict[str, Any]:
    """Returns one cell's metrics (None where the run has none) and its status."""
    out: dict[str, Any] = {
        "status": entry["status"],
        "message": entry.get("message", ""),
        "iterations": 0,
        "tolerance": None,
        **{k: None for k in METRIC_KEYS},
        "wall_time_s": entry.get("wall_time_s"),
    }
    if run is None or not run.iterations:
        return out
    scale = run.display_scale()
    values = run.max_error.max(axis=1)
    rose = np.flatnonzero(np.diff(values) > 0)
    peak_u = np.abs(run.u).max(axis=(0, 1)) if run.u.size else np.zeros(0)
    a = int(np.argmax(peak_u)) if peak_u.size else 0
    finite = run.status != "diverged"
    out.update(
        iterations=run.iterations,
        tolerance=None if run.tolerance is None else [round(float(run.tolerance * s), 9) for s in scale],
        converged_at=run.converged_at if finite else None,
        final_max_error=_error_value(run, run.max_error[-1] * scale) if finite else None,
        error_floor=_error_value(run, error_floor(run)) if finite else None,
        monotone={"value": bool(rose.size == 0), "first_rise": None if rose.size == 0 else int(rose[0]) + 2},
        max_input={
            "value": round(float(peak_u[a]), 6) if peak_u.size else None,
            "unit": input_units(run.actuators)[a] if peak_u.size else "",
            "actuator": run.actuators[a] if peak_u.size else "",
        },
        extra_experiments=run.extra_experiments,
    )
    return out


def build(group: Sequence[tuple[Mapping[str, Any], Run | None]], title: str = "") -> dict[str, Any]:
    """Returns the matrix of finished and unfinished jobs ``[(summary entry, Run | None)]``:
    rows (task, condition) in order of appearance, columns the controllers, cells by
    ``"<task>|<condition>"`` then controller."""
    rows: list[tuple[str, str]] = []
    columns: list[str] = []
    cells: dict[str, dict[str, Any]] = {}
    notes: dict[str, dict[str, str]] = {}
    for entry, run in group:
        cond = condition_label(entry.get("condition", ""))
        row = (entry["task"], cond)
        if row not in rows:
            rows.append(row)
        if entry["controller"] not in columns:
            columns.append(entry["controller"])
        cells.setdefault(f"{row[0]}|{row[1]}", {})[entry["controller"]] = {
            "law": entry.get("law", ""),
            "baseline": bool(entry.get("baseline")),
            **cell(entry, run),
        }
        plant = entry["task"].split("/")[0]
        if cond not in notes.setdefault(plant, {}):
            notes[plant][cond] = (
                "the task as it is" if cond == NO_CONDITIONS else condition_note(plant, cond)
            ) or _keys_text(entry.get("overrides", {}))
    return {
        "format": FORMAT,
        "title": title,
        "floor_trials": FLOOR_TRIALS,
        "metrics": [dataclasses.asdict(m) for m in METRICS],
        "rows": [{"task": t, "condition": c} for t, c in rows],
        "columns": columns,
        "cells": cells,
        "conditions": notes,
    }


def _keys_text(overrides: Mapping[str, Any]) -> str:
    keys = {k.removeprefix("conditions."): v for k, v in overrides.items() if k.startswith("conditions.")}
    return ", ".join(f"{k} = {v!r}" for k, v in keys.items())


def _num(x: float | None, digits: int = 3) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x:.{digits}g}"


def cell_text(c: Mapping[str, Any] | None, metric: str) -> str:
    """Returns one metric of a cell as text (``—`` where the controller has no run there;
    the run's status where it did not finish)."""
    if c is None:
        return "—"
    if c["status"] not in FINISHED and metric != "wall_time_s":
        return c["status"]
    if c["status"] == "diverged" and metric in ("converged_at", "final_max_error", "error_floor"):
        return "diverged"
    value = c.get(metric)
    if metric == "converged_at":
        return str(value) if value is not None else ("no" if c["iterations"] else "—")
    if metric in ("final_max_error", "error_floor"):
        if value is None:
            return "—"
        unit = "°" if value["unit"] == "deg" else f" {value['unit']}"
        several = len(value["per_channel"]) > 1
        return f"{_num(value['value'])}{unit}" + (f" ({value['channel']})" if several else "")
    if metric == "monotone":
        if value is None:
            return "—"
        return "yes" if value["value"] else f"no ({value['first_rise']})"
    if metric == "max_input":
        return "—" if value is None or value["value"] is None else f"{_num(value['value'])} {value['unit']}"
    if metric == "extra_experiments":
        return "—" if value is None else str(value)
    return _num(value)


def row_label(row: Mapping[str, str]) -> str:
    """Returns a row's label, ``task [condition]``."""
    return f"{row['task']} [{row['condition']}]"


def table(matrix: Mapping[str, Any], metric: str) -> tuple[list[str], list[list[str]]]:
    """Returns (header, rows) of one metric: rows task × condition, columns controllers."""
    header = ["task [condition]", *matrix["columns"]]
    rows = []
    for r in matrix["rows"]:
        cells = matrix["cells"].get(f"{r['task']}|{r['condition']}", {})
        rows.append([row_label(r), *(cell_text(cells.get(c), metric) for c in matrix["columns"])])
    return header, rows


def _md(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    esc = [[c.replace("|", "\\|") for c in r] for r in [header, *rows]]
    lines = ["| " + " | ".join(esc[0]) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return lines + ["| " + " | ".join(r) + " |" for r in esc[1:]]


def explanation(matrix: Mapping[str, Any]) -> list[str]:
    """Returns the lines that say what the rows' conditions are and how cells are read."""
    lines = [
        "Rows: task [condition set], `tasks/<plant>/conditions.toml` (`none`: the task as it "
        "is); columns: controllers. Errors are the plant's noise-free ones (what it did, "
        "whatever noise the law saw), ° for angles, m otherwise, on the channel furthest from "
        f"the tolerance; *error floor*: the mean of the last {matrix['floor_trials']} trials' "
        "max \\|e\\|; *monotone*: max \\|e\\| never rose (else the first trial where it did); "
        "*max \\|u\\|*: over every trial; *extra experiments*: probe trials besides the "
        "learning ones.",
        "",
    ]
    for plant, conds in matrix["conditions"].items():
        for cond, note in conds.items():
            lines.append(f"- `{plant}` **{cond}**: {note}")
    return lines


def markdown(matrix: Mapping[str, Any], images: Mapping[str, str] | None = None, level: int = 2) -> list[str]:
    """Returns the matrix as markdown lines: one table per metric (and its heat map, where
    ``images`` maps the metric to a relative path)."""
    lines: list[str] = []
    for m in METRICS:
        header, rows = table(matrix, m.key)
        lines += ["", f"{'#' * level} {m.title}", ""] + _md(header, rows)
        if images and m.key in images:
            lines += ["", f"![{m.title}]({images[m.key]})"]
    return lines


# --- heat maps ----------------------------------------------------------------------------


def heat_values(matrix: Mapping[str, Any], metric: Metric) -> np.ndarray:
    """Returns the (rows, columns) values a heat map colours (NaN: no value)."""
    out = np.full((len(matrix["rows"]), len(matrix["columns"])), np.nan)
    for i, r in enumerate(matrix["rows"]):
        cells = matrix["cells"].get(f"{r['task']}|{r['condition']}", {})
        for j, name in enumerate(matrix["columns"]):
            c = cells.get(name)
            if c is None or c["status"] not in FINISHED and metric.key != "wall_time_s":
                continue
            v = c.get(metric.key)
            if metric.key == "converged_at":
                out[i, j] = v if v is not None else (np.inf if c["iterations"] else np.nan)
            elif metric.colour == "tolerance" and v is not None:
                out[i, j] = math.log10(max(v["ratio"], 1e-6))
            elif metric.key == "monotone" and v is not None:
                out[i, j] = 1.0 if v["value"] else 0.0
            elif metric.key == "max_input" and v is not None and v["value"] is not None:
                out[i, j] = v["value"]
            elif isinstance(v, int | float):
                out[i, j] = float(v)
    if metric.key == "converged_at":  # not converged: one past the most trials of any run, the worst
        runs = [c["iterations"] for cells in matrix["cells"].values() for c in cells.values()]
        out[np.isinf(out)] = max(runs, default=0) + 1
    if metric.colour == "row":  # units differ from row to row: each row against its largest
        with np.errstate(invalid="ignore", divide="ignore"):
            peak = np.nanmax(np.where(np.isnan(out), -np.inf, out), axis=1, keepdims=True)
            out = np.where(peak > 0, out / peak, out)
    return out


def heatmap(matrix: Mapping[str, Any], metric: Metric, path: str | Path | None = None) -> Figure:
    """Draws one metric of the matrix as a heat map, every cell annotated with its value."""
    values = heat_values(matrix, metric)
    n_rows, n_cols = values.shape
    labels = [row_label(r) for r in matrix["rows"]]
    left = 0.35 + 0.065 * max((len(s) for s in labels), default=10)
    width = left + 0.3 + 1.25 * max(n_cols, 1) + 1.0
    height = 1.2 + 0.32 * max(n_rows, 1)
    fig = Figure(figsize=(width, height), dpi=figs.DPI)
    FigureCanvasAgg(fig)
    fig.subplots_adjust(left=left / width, right=1 - 1.2 / width, bottom=0.3 / height, top=1 - 0.9 / height)
    ax = fig.subplots()
    cmap, vmin, vmax, label = {
        "tolerance": ("RdYlGn_r", -3.0, 1.0, "log10(value / tolerance)"),
        "trials": (
            "viridis",
            1.0,
            max(2.0, float(np.nanmax(values)) if np.isfinite(values).any() else 2.0),
            "trials (top: not converged)",
        ),
        "flag": ("RdYlGn", 0.0, 1.0, "no / yes"),
        "row": ("Blues", 0.0, 1.0, "relative to the row's largest"),
    }[metric.colour]
    colours = matplotlib.colormaps[cmap].with_extremes(bad="#dddddd")  # grey: no value
    image = ax.imshow(np.ma.masked_invalid(values), cmap=colours, vmin=vmin, vmax=vmax, aspect="auto")
    _, rows = table(matrix, metric.key)
    for i in range(n_rows):
        for j in range(n_cols):
            r, g, b, _ = colours(image.norm(values[i, j])) if np.isfinite(values[i, j]) else (1, 1, 1, 1)
            dark = 0.299 * r + 0.587 * g + 0.114 * b < 0.5  # white text on a dark cell
            ax.text(
                j, i, rows[i][j + 1], ha="center", va="center", fontsize=7, color="white" if dark else "black"
            )
    ax.set_xticks(range(n_cols), matrix["columns"], fontsize=8)
    ax.xaxis.tick_top()
    ax.set_yticks(range(n_rows), labels, fontsize=8)
    ax.set_title(f"{matrix.get('title') or 'comparison'}: {metric.title}", fontsize=9, pad=22)
    bar = fig.colorbar(image, ax=ax, fraction=0.9 / width, pad=0.02)
    bar.set_label(label, fontsize=7)
    bar.ax.tick_params(labelsize=7)
    if path is not None:
        figs.save_figure(fig, path)
    return fig


# --- files --------------------------------------------------------------------------------


def write(
    directory: str | Path, matrix: Mapping[str, Any], figures: bool = True
) -> tuple[Path, Path, dict[str, str]]:
    """Writes ``matrix.json``, ``matrix.md`` and (with ``figures``) one heat map per metric
    into ``directory/matrix/``; returns the two paths and {metric: heat map path relative
    to ``directory``}."""
    directory = Path(directory)
    images: dict[str, str] = {}
    if figures and matrix["rows"] and matrix["columns"]:
        for m in METRICS:
            heatmap(matrix, m, directory / HEATMAPS / f"{m.key}.png")
            images[m.key] = f"{HEATMAPS}/{m.key}.png"
    write_json(directory / MATRIX_JSON, dict(matrix))
    title = matrix.get("title") or "comparison"
    text = "\n".join([f"# {title}: the matrix", "", *explanation(matrix), *markdown(matrix, images)]) + "\n"
    atomic_write(directory / MATRIX_MD, lambda f: f.write(text.encode()))
    return directory / MATRIX_MD, directory / MATRIX_JSON, images


def robustness_group(
    entries: Sequence[Mapping[str, Any]], loaded: Mapping[str, Run | None]
) -> list[tuple[Mapping[str, Any], Run | None]]:
    """Returns the jobs of a bench's "Robustness" section: every job under a condition set,
    with the run of the same task and controller under none (the bench's own) first."""
    conditioned = [e for e in entries if e.get("condition")]
    pairs = {(e["task"], e["controller"]) for e in conditioned}
    plain = [e for e in entries if not e.get("condition") and (e["task"], e["controller"]) in pairs]
    return [(e, loaded.get(e["stem"])) for e in plain + conditioned]


def known_sets(plant: str) -> list[str]:
    """Returns a plant's condition set names, ``none`` first."""
    return list(condition_sets(plant))


__all__ = [
    "FLOOR_TRIALS",
    "HEATMAPS",
    "MATRIX_JSON",
    "MATRIX_MD",
    "METRICS",
    "Metric",
    "build",
    "cell",
    "cell_text",
    "condition_jobs",
    "condition_label",
    "error_floor",
    "heatmap",
    "known_sets",
    "markdown",
    "robustness_group",
    "robustness_jobs",
    "select_tasks",
    "table",
    "write",
]
