"""ilc-mj score: a law on every task of its plants beside the built-in controllers, through
the bench machinery, under one or more conditions; the scorecard's numbers read back
from the saved runs (ilc_mj/bench/score.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ilc_mj.bench import score
from ilc_mj.bench.layout import read_summary
from ilc_mj.cli import main
from ilc_mj.config import load_task, task_names
from ilc_mj.errors import ConfigError, IlcError
from ilc_mj.run import metrics
from ilc_mj.run.results import Run

TINY = {"horizon_steps": 200}


def test_controller_name():
    assert score.controller_name("pq") == "pq"
    assert score.controller_name("my_pkg.laws:PQ-Type v2") == "pq_type_v2"
    assert score.controller_name("pd", ["pd", "adaptive"]) == "pd_scored"


def test_plan_covers_every_task_of_the_laws_plants_with_one_trial_count_per_task():
    plan = score.plan_score("pd", ["srv02_rigid/*"])
    assert plan.tasks == tuple(t for t in task_names() if t.startswith("srv02_rigid/"))
    assert plan.controller == "pd_scored" and plan.plants == ("srv02_rigid", "srv02_flex")
    jobs = plan.jobs["nominal"]
    for task in plan.tasks:
        spec = load_task(task)
        mine = [j for j in jobs if j.task == task]
        assert mine[0].controller == "pd_scored" and mine[0].law == "pd"
        assert [j.controller for j in mine[1:]] == list(spec.controllers)
        k = max(c.iterations for c in spec.controllers.values() if not c.baseline)
        for job in mine:
            own = spec.controllers.get(job.controller)
            assert job.iterations == (own.iterations if own is not None and own.baseline else k), job.stem
        # the scored law sits in the table of the task's own controllers
        tables = {c.table for c in spec.controllers.values() if c.table and not c.baseline}
        assert mine[0].table in tables
    flex = score.plan_score("pd", ["srv02_flex/sine"], iterations=2, builtin=False)
    assert [(j.task, j.controller, j.iterations) for j in flex.jobs["nominal"]] == [
        ("srv02_flex/sine", "pd_scored", 2)
    ]


def test_plan_rejects_tasks_outside_the_laws_plants_and_unknown_laws():
    with pytest.raises(ConfigError, match="matches no task of the law's plants"):
        score.plan_score("pd", ["qdrone/*"])
    with pytest.raises(IlcError, match="unknown law 'nonesuch'"):
        score.plan_score("nonesuch")
    with pytest.raises(IlcError, match="unknown task"):
        score.plan_score("pd", ["srv02_rigid/sinus"])
    with pytest.raises(IlcError, match="condition name"):
        score.plan_score("pd", ["srv02_rigid/sine"], conditions={"a/b": {}})


def test_gains_go_to_the_scored_law_and_task_keys_to_every_job():
    plan = score.plan_score("pd", ["srv02_rigid/sine"], 2, {"gamma": 0.5, "horizon_steps": 100})
    mine, *others = plan.jobs["nominal"]
    assert mine.overrides["controllers.pd_scored.gamma"] == 0.5
    assert all(j.horizon_steps == 100 for j in plan.jobs["nominal"])
    assert not any(k.endswith("gamma") for j in others for k in j.overrides)


def test_score_writes_a_scorecard_read_from_the_saved_runs(tmp_path):
    conditions = {"nominal": {}, "friction": {"model.coulomb_friction": 0.05}}
    plan = score.plan_score("adaptive", ["srv02_rigid/sine"], 4, TINY, conditions=conditions)
    outcomes, card = score.run_score(plan, tmp_path, workers=1)
    assert card is not None and set(outcomes) == set(conditions)
    for cond in conditions:
        directory = tmp_path / cond
        summary = read_summary(directory)
        assert summary["kind"] == "score" and (directory / "report.md").is_file()
        rows = card["conditions"][cond]["rows"]
        variants = ["qpd", "gradient", "norm_optimal", "constrained", "inversion", "model_free"]
        thesis = ["adaptive_scored", "pd", "adaptive", "adaptive_off", "p"]
        assert [r["controller"] for r in rows] == [*thesis, *variants]
        tol = load_task("srv02_rigid/sine").tolerance  # 0.6°, the task's
        for row in rows:
            run = Run.load(directory / "runs" / f"srv02_rigid_sine__{row['controller']}.json")
            assert run.t.shape[0] == 200 and row["iterations"] == run.iterations
            expected_floor = (run.max_error[-3:] * run.display_scale()).mean(axis=0)
            # the scorecard rounds to 6 decimals (score.py): 5e-7 absolute for the smallest floors
            np.testing.assert_allclose(row["error_floor"], expected_floor, rtol=1e-5, atol=5e-7)
            # every controller is scored against the task's tolerance, the built-in
            # adaptive-type one too (its own is 0.35°)
            assert row["converged_at"] == metrics.converged_at(run.max_error, tol), row["controller"]
            assert row["tolerance_display"] == [pytest.approx(0.6)]
        mine, builtin = rows[0], rows[2]
        assert mine["scored"] and not builtin["scored"]
        assert mine["error_floor"] == pytest.approx(builtin["error_floor"])  # the same law and gains
        totals = card["conditions"][cond]["totals"]
        assert totals[0]["controller"] == "adaptive_scored" and totals[0]["tasks"] == 1
    # the condition reached every run: friction changes what PD-type ILC (feed-forward) sees
    floors = {c: card["conditions"][c]["rows"][1]["error_floor"] for c in conditions}
    assert floors["friction"] != pytest.approx(floors["nominal"])
    text = (tmp_path / score.SCORECARD_MD).read_text()
    assert "# ilc_mj scorecard: `adaptive`" in text and "## friction (model.coulomb_friction = 0.05" in text
    assert "**adaptive_scored (adaptive)** — scored" in text
    assert json.loads((tmp_path / score.SCORECARD_JSON).read_text()) == json.loads(json.dumps(card))
    assert score.scored_failures(card) == 0


def test_a_failing_law_is_counted_and_the_command_fails(tmp_path, monkeypatch, capsys):
    from ilc_mj.control.policies.classic import PDTypePolicy

    def broken(self, record):
        raise RuntimeError("learning failed")

    monkeypatch.setattr(PDTypePolicy, "learn", broken)
    out = tmp_path / "card"
    args = ["score", "pd", "--tasks", "srv02_rigid/sine", "-k", "2", "--set", "horizon_steps=100"]
    code = main([*args, "--alone", "--out", str(out), "--jobs", "1", "--quiet"])
    assert code == 1
    card = json.loads((out / score.SCORECARD_JSON).read_text())
    # by default: the task as it is, and the plant's [robustness] sets on sine
    assert list(card["conditions"]) == ["none", "noise", "theta_noise", "nonrepetitive", "initial_state"]
    (row,) = card["conditions"]["none"]["rows"]
    assert row["status"] == "failed" and "learning failed" in row["message"]
    assert card["conditions"]["none"]["totals"][0]["failed"] == 1
    assert "encoder-level measurement noise" in (out / score.SCORECARD_MD).read_text()
    capsys.readouterr()
    assert main([*args, "--out", str(out)]) == 2  # the directory holds results already
    assert "already holds results" in capsys.readouterr().err


def test_named_condition_sets_resolve_per_task_and_an_unknown_one_is_refused():
    plan = score.plan_score("pd", ["srv02_rigid/sine"], 2, condition_names=["none", "noise"])
    assert list(plan.jobs) == ["none", "noise"]
    (mine,) = [j for j in plan.jobs["noise"] if j.controller == "pd_scored"]
    assert mine.overrides["conditions.noise.servo_angle.std"] == 0.0015
    assert all("conditions.noise.servo_angle.std" not in j.overrides for j in plan.jobs["none"])
    with pytest.raises(ConfigError, match="nope: unknown condition set \\(known: none, noise"):
        score.plan_score("pd", ["srv02_rigid/sine"], 2, condition_names=["nope"])
