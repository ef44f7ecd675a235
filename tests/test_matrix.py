"""The comparison matrix (ilc_mj/bench/matrix.py): named condition sets of
tasks/<plant>/conditions.toml, ``ilc-mj compare --tasks … --conditions …`` (rows task ×
condition, columns controllers, every metric, heat maps) and the bench report's
"Robustness" section. Short horizons and 2–3 trials keep it to seconds."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ilc_mj.bench import matrix as mx
from ilc_mj.bench.execute import execute
from ilc_mj.bench.layout import FINISHED
from ilc_mj.bench.plan import plan
from ilc_mj.bench.report import build
from ilc_mj.cli import format_matrix, main
from ilc_mj.config import (
    NO_CONDITIONS,
    condition_overrides,
    condition_sets,
    load_task,
    robustness_plan,
    task_names,
)
from ilc_mj.errors import ConfigError
from ilc_mj.plants import plant_names
from ilc_mj.run.results import Run

TINY = ["--iterations", "3", "--set", "horizon_steps=200", "--jobs", "1"]
TASKS = "srv02_rigid/sine,srv02_rigid/sine_fast2"


@pytest.mark.parametrize("plant", plant_names())
def test_every_plant_has_condition_sets_that_load_on_each_of_its_tasks(plant):
    sets = condition_sets(plant)
    assert list(sets)[0] == NO_CONDITIONS and sets[NO_CONDITIONS] == {}
    assert {"noise", "nonrepetitive", "initial_state", "plant_variation"} <= set(sets)
    task = next(n for n in task_names() if n.startswith(f"{plant}/"))
    assert load_task(task).conditions is None
    for name, keys in sets.items():
        assert all(k.startswith("conditions.") for k in keys), name
        spec = load_task(task, **keys)
        assert (spec.conditions is None) == (name == NO_CONDITIONS), name
    plan = robustness_plan(plant)  # the report's default conditions name real sets and tasks
    assert set(plan["conditions"]) <= set(sets)
    for case in plan["tasks"]:
        spec = load_task(f"{plant}/{case}")
        assert set(plan["controllers"]) & set(spec.controllers)


def test_conditions_files_are_not_tasks():
    assert not [n for n in task_names() if n.endswith("/conditions")]


def test_unknown_condition_set_is_one_line_listing_the_known_ones():
    with pytest.raises(ConfigError) as err:
        condition_overrides("srv02_rigid", "nosie")
    text = str(err.value)
    assert text.startswith("tasks/srv02_rigid/conditions.toml: nosie: unknown condition set")
    assert "none, noise," in text and "\n" not in text


def test_compare_unknown_condition_set_is_exit_2_one_line(tmp_path, capsys):
    code = main(
        ["compare", "--tasks", "srv02_rigid/sine", "--conditions", "none,nosie", "--out", str(tmp_path / "x")]
    )
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert "unknown condition set" in err and "known: none, noise" in err and "\n" not in err
    assert not (tmp_path / "x").exists(), "nothing runs before every name is checked"


def test_compare_writes_the_matrix_rows_columns_metrics_and_heat_maps(tmp_path, capsys):
    out = tmp_path / "m"
    args = ["compare", "--tasks", TASKS, "--controllers", "pd,qpd", "--conditions", "none,noise", *TINY]
    code = main([*args, "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    text = capsys.readouterr().out
    m = json.loads((out / mx.MATRIX_JSON).read_text())
    rows = [(r["task"], r["condition"]) for r in m["rows"]]
    assert rows == [(t, c) for t in TASKS.split(",") for c in ("none", "noise")]
    assert m["columns"] == ["pd", "qpd"]
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["jobs"]) == 8 and {j["condition"] for j in summary["jobs"]} == {"", "noise"}
    for entry in summary["jobs"]:
        c = m["cells"][f"{entry['task']}|{mx.condition_label(entry['condition'])}"][entry["controller"]]
        assert set(mx.METRIC_KEYS) <= set(c) and c["status"] == "complete"
        run = Run.load(out / "runs" / f"{entry['stem']}.json")
        scale = run.display_scale()
        floor = run.max_error[-mx.FLOOR_TRIALS :].mean(axis=0) * scale
        assert c["error_floor"]["per_channel"] == pytest.approx(floor, rel=1e-6)
        assert c["final_max_error"]["value"] == pytest.approx(run.max_error[-1, 0] * scale[0], rel=1e-6)
        assert c["max_input"]["value"] == pytest.approx(float(np.abs(run.u).max()), rel=1e-5)
        assert c["converged_at"] == run.converged_at and c["extra_experiments"] == 0
        rose = bool(np.any(np.diff(run.max_error[:, 0]) > 0))
        assert c["monotone"]["value"] is not rose
        assert ("measurement_noise" in run.signals) == (entry["condition"] == "noise")
    for metric in mx.METRICS:  # one heat map per metric, printed and in matrix.md
        assert (out / mx.HEATMAPS / f"{metric.key}.png").stat().st_size > 0, metric.key
        assert f"{metric.title}:" in text
    assert "srv02_rigid/sine_fast2 [noise]" in text
    md = (out / mx.MATRIX_MD).read_text()
    assert md.count("\n|---") == len(mx.METRICS) and f"]({mx.HEATMAPS}/error_floor.png)" in md
    report = (out / "report.md").read_text()
    assert "## Matrix" in report and "srv02_rigid/sine [noise]" in report
    assert (out / "recording.rrd").stat().st_size > 0


def test_format_matrix_splits_columns_to_the_width_and_never_cuts_a_header():
    cell = {"status": "complete", "iterations": 3, "converged_at": 2, "wall_time_s": 1.0}
    names = [f"controller_with_a_long_name_{k}" for k in range(4)]
    m = {
        "rows": [{"task": "srv02_rigid/sine", "condition": "noise"}],
        "columns": names,
        "cells": {"srv02_rigid/sine|noise": {n: cell for n in names}},
    }
    text = format_matrix(m, width=80)
    assert all(n in text for n in names)
    block = text.split("\n\n")[0].splitlines()
    assert max(map(len, block)) <= 80 and block[0] == "converged at:"


def test_the_bench_robustness_jobs_are_the_default_conditions_of_the_selection():
    jobs = mx.robustness_jobs(["srv02_rigid/sine"], ["pd", "qpd"], 2, {"horizon_steps": 200})
    defaults = robustness_plan("srv02_rigid")["conditions"]
    assert sorted((j.controller, j.condition) for j in jobs) == sorted(
        (c, cond) for c in ("pd", "qpd") for cond in defaults
    )
    assert all(j.iterations == 2 and j.horizon_steps == 200 for j in jobs)
    assert {j.stem for j in jobs} >= {f"srv02_rigid_sine__pd@{cond}" for cond in defaults}
    assert mx.robustness_jobs(["qdrone/*"], ["nothing*"]) == []


def test_bench_report_has_a_robustness_section_from_the_default_conditions(tmp_path):
    sets = {"horizon_steps": 200}
    jobs = plan(["srv02_rigid/sine"], ["pd"], 2, sets) + mx.robustness_jobs(
        ["srv02_rigid/sine"], ["pd"], 2, sets
    )
    outcome = execute(jobs, tmp_path, workers=1, kind="bench", figures=False)
    assert all(j["status"] in FINISHED for j in outcome.summary["jobs"]), outcome.summary["counts"]
    report = build(tmp_path, figures=False).read_text()
    head, robust = report.split("## Robustness", 1)
    for cond in ("none", *robustness_plan("srv02_rigid")["conditions"]):
        assert f"srv02_rigid/sine [{cond}]" in robust, cond
    assert "[noise]" not in head, "condition runs stay out of the thesis tables"
    m = json.loads((tmp_path / mx.MATRIX_JSON).read_text())
    assert m["title"] == "Robustness" and m["columns"] == ["pd"] and len(m["rows"]) == len(jobs)
