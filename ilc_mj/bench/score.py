"""``ilc-mj score LAW``: a law — your own, from your own package — on every catalogue task
of the plants it declares, beside the built-in controllers on the same tasks, and a
scorecard of the lot (``scorecard.md`` and ``scorecard.json``).

``LAW`` is whatever a task file's ``law`` may name (:func:`ilc_mj.control.registry.get_law`):
a built-in law, an ``ilc_mj.laws`` entry point or ``package.module:Name``. The law runs
with its gains dataclass' defaults (``--set gain=value`` changes them) under the controller
name :func:`controller_name` gives it, added to each task by overrides
(``controllers.<name>.law``), so no task file changes; its table is that of the task's
own controllers, so the task's ``report.md`` shows it beside them.

Every job goes through the bench machinery (:func:`ilc_mj.bench.plan.make_job`,
:func:`ilc_mj.bench.execute.execute`): one results directory per *condition*,
``<out>/<condition>/`` (``summary.json``, ``runs/``, ``report.md``), and the scorecard in
``<out>/``. A condition is a name and the task-key overrides it lays over every task
(:data:`NOMINAL`: the tasks as they are), or a named condition set of the tasks' plants
(``tasks/<plant>/conditions.toml``: ``noise``, ``nonrepetitive`` …), resolved per task.
``ilc-mj score`` runs, by default, the catalogue as it is (``none``) and the plants'
default conditions, the ``[robustness]`` sets on their tasks (:func:`default_conditions`,
the bench report's "Robustness" section) — the scored law beside the built-in ones there
too.

Scored on each task, the same way for every controller: *converged at*, the first trial
whose max |e| is within the task's tolerance on every channel and stays so (the task's
tolerance for every controller: a built-in controller's own tighter one is not used); the
*error floor*, the mean of the last :data:`FLOOR_TRIALS` trials' max |e| per channel; and
the run's status (complete, diverged, failed).
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ilc_mj.bench import report
from ilc_mj.bench.execute import Outcome, execute
from ilc_mj.bench.layout import FINISHED, RUNS, read_summary
from ilc_mj.bench.matrix import FLOOR_TRIALS, error_floor  # one definition, shared with the matrix
from ilc_mj.bench.plan import Job, make_job, select_tasks
from ilc_mj.config import (
    DEFAULT_ITERATIONS,
    NO_CONDITIONS,
    condition_note,
    condition_overrides,
    condition_sets,
    controller_overrides,
    load_task,
    robustness_plan,
    task_names,
)
from ilc_mj.control.registry import get_law, law_names
from ilc_mj.errors import IlcError
from ilc_mj.run import metrics
from ilc_mj.run.results import Run, atomic_write, write_json

#: the tasks as the catalogue has them
NOMINAL: Mapping[str, Mapping[str, Any]] = {"nominal": {}}
SCORECARD_MD = "scorecard.md"
SCORECARD_JSON = "scorecard.json"
FORMAT = 1


@dataclass(frozen=True)
class ScorePlan:
    """What ``ilc-mj score`` runs: the law, the name it runs under, its tasks, and the jobs
    of each condition (the scored law's first on every task)."""

    law: str
    controller: str
    summary: str
    origin: str
    plants: tuple[str, ...]
    tasks: tuple[str, ...]
    conditions: Mapping[str, Mapping[str, Any]]
    jobs: Mapping[str, tuple[Job, ...]]
    tolerances: Mapping[str, Mapping[str, float]]  # condition -> task -> the task's tolerance
    options: Mapping[str, Any]
    #: a named condition set's note per plant (condition -> plant -> note), as its file says
    notes: Mapping[str, Mapping[str, str]] = dataclasses.field(default_factory=dict)


def controller_name(law: str, taken: Sequence[str] = ()) -> str:
    """Returns the controller name a scored law runs under: its name (the part after
    ``:`` for ``module:Name``) in lower case with ``_`` for anything but letters and
    digits, suffixed ``_scored`` if a task already has a controller of that name."""
    base = re.sub(r"[^a-z0-9]+", "_", law.rsplit(":", 1)[-1].lower()).strip("_") or "law"
    return f"{base}_scored" if base in taken else base


def _tasks_of(plants: Sequence[str], patterns: Sequence[str] | None) -> list[str]:
    names = [n for n in task_names() if n.split("/")[0] in plants]
    return select_tasks(patterns, names, f" of the law's plants ({', '.join(plants)})") if patterns else names


def _split_sets(name: str, sets: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Returns (the scored controller's overrides, the task keys for every controller)."""
    mine = controller_overrides(name, dict(sets))
    own = f"controllers.{name}."
    return mine, {k: v for k, v in mine.items() if not k.startswith(own)}


def default_conditions(plants: Sequence[str], tasks: Sequence[str]) -> dict[str, list[str]]:
    """Returns ``ilc-mj score``'s default conditions among ``tasks``: ``none`` on all of
    them, then each plant's ``[robustness]`` sets on its ``[robustness]`` tasks (condition
    set name -> tasks, in plant order)."""
    out: dict[str, list[str]] = {NO_CONDITIONS: list(tasks)}
    for plant in plants:
        plan = robustness_plan(plant)
        mine = [t for t in (f"{plant}/{n}" for n in plan["tasks"]) if t in tasks]
        for cond in plan["conditions"]:
            if cond != NO_CONDITIONS and mine:
                out.setdefault(cond, []).extend(t for t in mine if t not in out[cond])
    return out


def named_conditions(names: Sequence[str], tasks: Sequence[str]) -> dict[str, list[str]]:
    """Returns condition set name -> the tasks among ``tasks`` whose plant has that set; a
    set no plant of them has is a one-line error naming the known ones."""
    sets = {p: condition_sets(p) for p in dict.fromkeys(t.split("/")[0] for t in tasks)}
    out: dict[str, list[str]] = {}
    for cond in names:
        hits = [t for t in tasks if cond in sets[t.split("/")[0]]]
        if not hits:
            plant = tasks[0].split("/")[0] if tasks else ""
            condition_overrides(plant, cond)  # raises, naming the known sets
        out[cond] = hits
    return out


def plan_score(
    law: str,
    tasks: Sequence[str] | None = None,
    iterations: int | None = None,
    sets: Mapping[str, Any] | None = None,
    conditions: Mapping[str, Mapping[str, Any]] = NOMINAL,
    builtin: bool = True,
    condition_names: Sequence[str] | None = None,
    default_sets: bool = False,
) -> ScorePlan:
    """Returns the jobs that score ``law`` on the catalogue tasks of its plants (``tasks``:
    names or shell patterns among them), under every condition: ``conditions`` (name ->
    task keys laid over every task); or ``condition_names``, named condition sets of the
    tasks' plants, each on every task whose plant has it (:func:`named_conditions`); or,
    with ``default_sets``, :func:`default_conditions`. A named set's keys are resolved per
    task from its plant's conditions.toml.

    On each task every controller runs the same number of trials: ``iterations``, else the
    largest of the task's own learning controllers (baselines keep theirs: their trials
    are all alike). ``sets`` are ``--set`` items: a plain key is a gain of the scored law, a
    task key (``horizon_steps``) applies to every job. ``builtin = False`` runs the scored
    law alone.
    """
    entry = get_law(law)
    if entry is None:
        raise IlcError(f"unknown law {law!r} (known: {', '.join(law_names())}; or package.module:Name)")
    if not entry.plants:
        raise IlcError(f"law {law!r} declares no plants: ilc-mj score runs a law on the tasks of its plants")
    names = _tasks_of(entry.plants, tasks)
    if not names:
        raise IlcError(f"law {law!r}: the catalogue has no task of {', '.join(entry.plants)}")
    # condition -> task -> the task keys it lays over that task
    per_task: dict[str, dict[str, Mapping[str, Any]]] = {}
    notes: dict[str, dict[str, str]] = {}
    condition_tasks = (
        named_conditions(condition_names, names)
        if condition_names
        else default_conditions(entry.plants, names)
        if default_sets
        else None
    )
    if condition_tasks is not None:
        for cond, cond_tasks in condition_tasks.items():
            chosen = [t for t in names if t in cond_tasks]
            plants = dict.fromkeys(t.split("/")[0] for t in chosen)
            keys = {p: condition_overrides(p, cond) for p in plants}  # each plant's file read once
            per_task[cond] = {t: keys[t.split("/")[0]] for t in chosen}
            notes[cond] = {p: condition_note(p, cond) for p in plants if cond != NO_CONDITIONS}
    else:
        per_task = {cond: {t: keys for t in names} for cond, keys in conditions.items()}
    per_task = {c: v for c, v in per_task.items() if v}
    if not per_task:
        raise IlcError("score: no condition to run under")
    taken = {c for n in names for c in load_task(n).controllers}
    name = controller_name(law, sorted(taken))
    mine_sets, task_sets = _split_sets(name, sets or {})
    jobs: dict[str, tuple[Job, ...]] = {}
    tolerances: dict[str, dict[str, float]] = {}
    for cond, task_keys in per_task.items():
        if not re.fullmatch(r"[A-Za-z0-9_.-]+", cond):
            raise IlcError(f"score: condition name {cond!r} must be a plain file name")
        cond_jobs: list[Job] = []
        tolerances[cond] = {}
        for task, cond_keys in task_keys.items():
            shared = {**dict(cond_keys), **task_sets}
            spec = load_task(task, **shared)
            tolerances[cond][task] = spec.tolerance
            learning = [c for c in spec.controllers.values() if not c.baseline]
            k = iterations or max((c.iterations for c in learning), default=DEFAULT_ITERATIONS)
            table = next((c.table for c in learning if c.table), "")
            scored = {
                **dict(cond_keys),
                f"controllers.{name}.law": law,
                **({f"controllers.{name}.table": table} if table else {}),
                **mine_sets,
            }
            cond_jobs.append(make_job(task, name, k, scored))
            if builtin:
                for other, ctrl in spec.controllers.items():
                    own = ctrl.iterations if ctrl.baseline and not iterations else k
                    cond_jobs.append(make_job(task, other, own, shared, spec))
        jobs[cond] = tuple(cond_jobs)
    return ScorePlan(
        law=law,
        controller=name,
        summary=entry.summary,
        origin=entry.origin or "ilc_mj (built in)",
        plants=tuple(entry.plants),
        tasks=tuple(names),
        conditions={c: _shared_keys(v) for c, v in per_task.items()},
        jobs=jobs,
        tolerances=tolerances,
        options={
            "tasks": list(tasks or []),
            "iterations": iterations,
            "set": dict(sets or {}),
            "builtin": builtin,
        },
        notes=notes,
    )


def _shared_keys(task_keys: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """Returns the task keys a condition lays over every one of its tasks alike (a named
    set's differ from plant to plant: only the keys and values all of them share)."""
    items = [dict(v) for v in task_keys.values()]
    return {k: v for k, v in items[0].items() if all(d.get(k, object()) == v for d in items[1:])}


def run_score(
    plan: ScorePlan,
    out: Path,
    *,
    workers: int | None = None,
    on_start: Callable[[list[Job], int, Path], None] | None = None,
    on_done: Callable[[dict[str, Any], int, int], None] | None = None,
    on_trial: Callable[[str, int], None] | None = None,
) -> tuple[dict[str, Outcome], dict[str, Any] | None]:
    """Runs the plan's jobs, one results directory per condition under ``out``, then writes
    the scorecard there; returns the outcome per condition and the scorecard (None when
    stopped by a signal: the finished runs are kept, the scorecard is not written)."""
    out = Path(out)
    outcomes: dict[str, Outcome] = {}
    for cond, jobs in plan.jobs.items():
        directory = out / cond
        outcome = execute(
            jobs,
            directory,
            workers=workers,
            kind="score",
            options={"law": plan.law, "condition": cond, **plan.options},
            figures=False,
            on_start=on_start,
            on_done=on_done,
            on_trial=on_trial,
        )
        outcomes[cond] = outcome
        if outcome.interrupted_by is not None:
            return outcomes, None
        report.build(directory, figures=False)
    card = scorecard(plan, out)
    write_scorecard(card, out)
    return outcomes, card


def _row(entry: dict[str, Any], run: Run | None, tolerance: float, scored: str) -> dict[str, Any]:
    row: dict[str, Any] = {
        "task": entry["task"],
        "controller": entry["controller"],
        "law": entry["law"],
        "scored": entry["controller"] == scored,
        "baseline": bool(entry.get("baseline")),
        "status": entry["status"],
        "message": entry.get("message", ""),
        "iterations": 0,
        "converged_at": None,
        "error_floor": None,
        "units": [],
        "tolerance_display": [],
    }
    if run is not None and run.iterations:
        scale = run.display_scale()
        row.update(
            iterations=run.iterations,
            converged_at=None if run.status == "diverged" else metrics.converged_at(run.max_error, tolerance),
            error_floor=[round(v, 6) for v in error_floor(run)],
            units=list(run.display_units()),
            tolerance_display=[round(float(tolerance * s), 6) for s in scale],
        )
    return row


def _totals(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Returns per (controller, law): tasks, converged, mean converged-at, not converged,
    diverged, failed; the scored law first."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in sorted(rows, key=lambda r: not r["scored"]):
        groups.setdefault((r["controller"], r["law"]), []).append(r)
    out = []
    for (ctrl, law), group in groups.items():
        conv = [r["converged_at"] for r in group if r["converged_at"] is not None]
        out.append(
            {
                "controller": ctrl,
                "law": law,
                "scored": group[0]["scored"],
                "baseline": group[0]["baseline"],
                "tasks": len(group),
                "converged": len(conv),
                "mean_converged_at": round(sum(conv) / len(conv), 3) if conv else None,
                # a diverging run (its learning makes the error grow) finished and did not converge
                "not_converged": sum(
                    r["converged_at"] is None and r["status"] in ("complete", "diverging") for r in group
                ),
                "diverged": sum(r["status"] == "diverged" for r in group),
                "failed": sum(r["status"] not in FINISHED for r in group),
            }
        )
    return out


def scorecard(plan: ScorePlan, out: Path) -> dict[str, Any]:
    """Returns the scorecard, read from the saved results of every condition under ``out``."""
    conditions: dict[str, Any] = {}
    for cond in plan.jobs:
        directory = Path(out) / cond
        summary = read_summary(directory)
        rows = []
        for entry in summary["jobs"]:
            path = directory / RUNS / f"{entry['stem']}.json"
            run = Run.load(path) if entry["status"] in FINISHED and path.is_file() else None
            rows.append(_row(entry, run, plan.tolerances[cond][entry["task"]], plan.controller))
        conditions[cond] = {
            "overrides": dict(plan.conditions[cond]),
            "notes": dict(plan.notes.get(cond, {})),
            "directory": cond,
            "wall_time_s": summary.get("wall_time_s"),
            "totals": _totals(rows),
            "rows": rows,
        }
    return {
        "format": FORMAT,
        "law": plan.law,
        "controller": plan.controller,
        "summary": plan.summary,
        "origin": plan.origin,
        "plants": list(plan.plants),
        "tasks": list(plan.tasks),
        "floor_trials": FLOOR_TRIALS,
        "options": dict(plan.options),
        "conditions": conditions,
    }


def _num(x: float | None, digits: int = 3) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x:.{digits}g}"


def _floor_cell(row: dict[str, Any]) -> str:
    if row["error_floor"] is None:
        return "—"
    units = ["°" if u == "deg" else f" {u}" for u in row["units"]]
    return ", ".join(f"{_num(v)}{u}" for v, u in zip(row["error_floor"], units, strict=True))


def _status_cell(row: dict[str, Any]) -> str:
    if row["status"] == "complete":
        return "complete"
    text = f"{row['status']}: {row['message']}" if row["message"] else row["status"]
    return text.replace("|", "\\|")[:120]


def totals_table(card: dict[str, Any], cond: str) -> list[str]:
    """Returns the markdown summary table of one condition (one row per controller)."""
    header = [
        "controller (law)",
        "tasks",
        "converged",
        "mean converged at",
        "not converged",
        "diverged",
        "failed",
    ]
    rows = []
    for t in card["conditions"][cond]["totals"]:
        name = f"{t['controller']} ({t['law']}{', baseline' if t['baseline'] else ''})"
        rows.append(
            [
                f"**{name}** — scored" if t["scored"] else name,
                str(t["tasks"]),
                str(t["converged"]),
                _num(t["mean_converged_at"]),
                str(t["not_converged"]),
                str(t["diverged"]),
                str(t["failed"]),
            ]
        )
    return report.md_table(header, rows)


def markdown(card: dict[str, Any]) -> str:
    """Returns ``scorecard.md``."""
    conds = list(card["conditions"])
    lines = [
        f"# ilc_mj scorecard: `{card['law']}`",
        "",
        f"- law `{card['law']}`: {card['summary']} — {card['origin']}",
        f"- runs as controller `{card['controller']}` on {len(card['tasks'])} tasks of "
        f"{', '.join(card['plants'])}; conditions: {', '.join(conds)}",
        "",
        "*converged at*: the first trial whose max \\|e\\| is within the task's tolerance on "
        "every channel and stays so — the task's tolerance for every controller (a built-in "
        "controller's own, tighter one is not used here); *error floor*: the mean of the last "
        f"{card['floor_trials']} trials' max \\|e\\| per channel (° for angles, m otherwise). "
        "Every run of a condition is in its directory (`summary.json`, `runs/`, `report.md`).",
    ]
    for cond in conds:
        data = card["conditions"][cond]
        notes = "; ".join(f"{p}: {n}" for p, n in data.get("notes", {}).items() if n)
        keys = (
            notes
            or ", ".join(f"{k} = {v!r}" for k, v in data["overrides"].items())
            or "the tasks as they are"
        )
        lines += ["", f"## {cond} ({keys}; `{data['directory']}/`)", ""]
        lines += totals_table(card, cond)
        header = ["task", "tolerance", "controller (law)", "trials", "converged at", "error floor", "status"]
        rows = []
        for r in sorted(data["rows"], key=lambda r: (card["tasks"].index(r["task"]), not r["scored"])):
            units = ["°" if u == "deg" else f" {u}" for u in r["units"]]
            tol = ", ".join(
                dict.fromkeys(f"{_num(v)}{u}" for v, u in zip(r["tolerance_display"], units, strict=True))
            )
            name = f"{r['controller']} ({r['law']}{', baseline' if r['baseline'] else ''})"
            rows.append(
                [
                    r["task"],
                    tol or "—",
                    f"**{name}**" if r["scored"] else name,
                    str(r["iterations"]),
                    str(r["converged_at"]) if r["converged_at"] is not None else "—",
                    _floor_cell(r),
                    _status_cell(r),
                ]
            )
        lines += [""] + report.md_table(header, rows)
    return "\n".join(lines) + "\n"


def write_scorecard(card: dict[str, Any], out: Path) -> tuple[Path, Path]:
    """Writes ``scorecard.json`` and ``scorecard.md`` into ``out``; returns their paths."""
    out = Path(out)
    write_json(out / SCORECARD_JSON, card)
    text = markdown(card)
    atomic_write(out / SCORECARD_MD, lambda f: f.write(text.encode()))
    return out / SCORECARD_MD, out / SCORECARD_JSON


def scored_failures(card: dict[str, Any]) -> int:
    """Returns how many of the scored law's runs failed (raised) over every condition."""
    return sum(
        1
        for data in card["conditions"].values()
        for r in data["rows"]
        if r["scored"] and r["status"] not in FINISHED
    )


__all__ = [
    "FLOOR_TRIALS",
    "NOMINAL",
    "SCORECARD_JSON",
    "SCORECARD_MD",
    "ScorePlan",
    "controller_name",
    "error_floor",
    "markdown",
    "plan_score",
    "run_score",
    "scorecard",
    "scored_failures",
    "write_scorecard",
]
