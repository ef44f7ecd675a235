"""ilc-mj bench / compare through main([...]): results layout, interruption, resume."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ilc_mj.bench.execute import execute
from ilc_mj.bench.plan import QUICK_ITERATIONS, Job, plan, quick_plan
from ilc_mj.cli import main
from ilc_mj.config import load_task, task_names

TINY = ["--iterations", "2", "--set", "horizon_steps=200"]
ROOT = Path(__file__).resolve().parents[1]


def _summary(directory: Path) -> dict:
    return json.loads((directory / "summary.json").read_text())


def test_plan_holds_every_task_and_controller_of_the_catalogue():
    jobs = plan()
    expected = {(n, c) for n in task_names() for c in load_task(n).controllers}
    assert {(j.task, j.controller) for j in jobs} == expected
    for job in jobs:
        ctrl = load_task(job.task).controllers[job.controller]
        assert (job.table, job.baseline, job.thesis) == (ctrl.table, ctrl.baseline, dict(ctrl.thesis)), (
            job.stem
        )


def test_plan_applies_iterations_and_sets_and_filters():
    jobs = plan(["srv02_rigid/sine"], ["pd", "adaptive*"], 2, {"horizon_steps": 200})
    assert [j.controller for j in jobs] == ["pd", "adaptive", "adaptive_off"]
    assert all(j.iterations == 2 and j.horizon_steps == 200 for j in jobs)
    assert jobs[0].overrides == {"horizon_steps": 200}


def test_quick_plan_is_small_and_starts_with_the_rigid_thesis_controllers():
    jobs = quick_plan()
    assert [(j.task, j.controller) for j in jobs[:2]] == [
        ("srv02_rigid/sine", "pd"),
        ("srv02_rigid/sine", "adaptive"),
    ]
    assert len(jobs) <= 4 and all(j.iterations == QUICK_ITERATIONS for j in jobs)
    assert "srv02_flex" not in {j.task.split("/")[0] for j in jobs}


def test_bench_writes_summary_runs_figures_recording_and_report(tmp_path, capsys):
    out = tmp_path / "res"
    code = main(
        [
            "bench",
            "--tasks",
            "srv02_rigid/sine",
            "--controllers",
            "pd,adaptive",
            *TINY,
            "--out",
            str(out),
            "--jobs",
            "2",
            "--quiet",
            "--run-figures",  # the workers draw each run's own figures too (not by default)
        ]
    )
    assert code == 0, capsys.readouterr().err
    assert capsys.readouterr().out.strip() == str(out)  # --quiet: only the directory
    summary = _summary(out)
    assert summary["status"] == "complete" and summary["workers"] == 2
    assert summary["options"]["run_figures"] is True  # a --resume keeps drawing them
    assert [j["status"] for j in summary["jobs"]] == ["complete", "complete"]
    for stem in ("srv02_rigid_sine__pd", "srv02_rigid_sine__adaptive"):
        for suffix in (".json", ".npz", ".scene.npz"):
            assert (out / "runs" / f"{stem}{suffix}").is_file(), stem + suffix
        assert (out / "figures" / f"{stem}_tracking.png").is_file(), stem
    assert (out / "recording.rrd").stat().st_size > 0
    text = (out / "report.md").read_text()
    assert "## Table 3.2" in text and "(figures/table_3_2__srv02_rigid_sine_comparison.png)" in text
    assert "[tracking](figures/srv02_rigid_sine__adaptive_tracking.png)" in text
    assert not list(out.rglob("*.tmp")), "temporary files left behind"


def test_bench_refuses_a_directory_that_holds_results(tmp_path, capsys):
    (tmp_path / "summary.json").write_text("{}")
    assert main(["bench", "--tasks", "srv02_rigid/sine", "--out", str(tmp_path)]) == 2
    assert "--resume" in capsys.readouterr().err


def test_resume_needs_a_summary_and_no_job_flags(tmp_path, capsys):
    assert main(["bench", "--resume", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no summary.json" in err and err.strip().count("\n") == 0
    assert main(["bench", "--resume", str(tmp_path), "--iterations", "3"]) == 2
    assert "drop --iterations" in capsys.readouterr().err


def test_unknown_task_or_controller_is_a_one_line_error(capsys):
    assert main(["bench", "--tasks", "srv02_rigid/sin"]) == 2
    assert "unknown task 'srv02_rigid/sin'" in capsys.readouterr().err
    assert main(["bench", "--tasks", "srv02_rigid/sine", "--controllers", "zz"]) == 2
    assert "matches no controller" in capsys.readouterr().err


def test_interrupt_in_process_keeps_finished_runs_and_marks_the_rest(tmp_path):
    jobs = plan(["srv02_rigid/sine"], ["pd", "adaptive", "p"], 2, {"horizon_steps": 200})

    def stop_after_first(entry, done, total):
        raise KeyboardInterrupt

    outcome = execute(jobs, tmp_path, workers=1, figures=False, on_done=stop_after_first)
    assert outcome.interrupted_by == signal.SIGINT and outcome.exit_code == 130
    statuses = {j["stem"]: j["status"] for j in _summary(tmp_path)["jobs"]}
    assert sorted(statuses.values()) == ["complete", "incomplete", "incomplete"]
    assert _summary(tmp_path)["interrupted"] is True


def test_sigterm_mid_bench_then_resume_finishes_only_what_is_missing(tmp_path):
    out = tmp_path / "res"
    env = {
        **os.environ,
        "MUJOCO_GL": "disable",
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "ilc_mj",
            "bench",
            "--tasks",
            "srv02_rigid/sine",
            "--iterations",
            "2",
            "--set",
            "horizon_steps=400",
            "--out",
            str(out),
            "--jobs",
            "2",
            "--quiet",
        ],
        env=env,
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not list((out / "runs").glob("*.json")):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no job finished in 120 s"
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err
    assert "--resume" in err and "Traceback" not in err
    summary = _summary(out)
    assert summary["interrupted"] is True and summary["status"] == "incomplete"
    done = {j["stem"] for j in summary["jobs"] if j["status"] == "complete"}
    rest = [j for j in summary["jobs"] if j["status"] != "complete"]
    assert done and rest, summary["counts"]
    assert all(j["status"] == "incomplete" for j in rest)
    for stem in done:  # every finished job is intact: summary and arrays, loadable
        run = json.loads((out / "runs" / f"{stem}.json").read_text())
        assert run["status"] == "complete" and (out / "runs" / f"{stem}.npz").is_file()
    assert not list(out.rglob("*.tmp")), "a half-written file was left behind"
    stamps = {s: (out / "runs" / f"{s}.json").stat().st_mtime_ns for s in done}

    assert main(["bench", "--resume", str(out), "--quiet", "--jobs", "1"]) == 0
    summary = _summary(out)
    assert summary["status"] == "complete" and summary["interrupted"] is False
    assert all(j["status"] == "complete" for j in summary["jobs"])
    assert len(summary["jobs"]) == len(load_task("srv02_rigid/sine").controllers)
    for stem, stamp in stamps.items():  # finished runs were not run again
        assert (out / "runs" / f"{stem}.json").stat().st_mtime_ns == stamp, stem
    assert (out / "report.md").is_file() and (out / "recording.rrd").is_file()


def test_compare_writes_one_table_one_figure_one_recording(tmp_path, capsys):
    out = tmp_path / "cmp"
    code = main(
        [
            "compare",
            "srv02_rigid/sine",
            "--controllers",
            "pd,adaptive",
            *TINY,
            "--out",
            str(out),
            "--jobs",
            "1",
        ]
    )
    assert code == 0, capsys.readouterr().err
    text = capsys.readouterr().out
    assert "| srv02_rigid/sine | pd (pd) |" in text and "adaptive (adaptive)" in text
    assert [p.name for p in (out / "figures").iterdir()] == ["comparison.png"]
    assert (out / "recording.rrd").is_file()
    report = (out / "report.md").read_text()
    assert report.count("\n|---") == 1, "compare's report has exactly one table"


def test_compare_unknown_controller_is_exit_2(tmp_path, capsys):
    assert (
        main(["compare", "srv02_rigid/sine", "--controllers", "pd,nope", "--out", str(tmp_path / "x")]) == 2
    )
    err = capsys.readouterr().err
    assert "no controller 'nope'" in err and err.strip().count("\n") == 0


@pytest.mark.parametrize("status", ["incomplete", "failed"])
def test_resume_reruns_unfinished_and_failed_jobs(tmp_path, status):
    jobs = plan(["srv02_rigid/sine"], ["pd", "p"], 2, {"horizon_steps": 200})
    execute(jobs, tmp_path, workers=1, figures=False)
    summary = _summary(tmp_path)
    summary["jobs"][1]["status"] = status
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    (tmp_path / "runs" / "srv02_rigid_sine__p.json").unlink()
    kept = (tmp_path / "runs" / "srv02_rigid_sine__pd.json").stat().st_mtime_ns
    ran = []
    outcome = execute(
        jobs, tmp_path, workers=1, figures=False, resume=True, on_done=lambda e, d, t: ran.append(e["stem"])
    )
    assert ran == ["srv02_rigid_sine__p"] and outcome.exit_code == 0
    assert (tmp_path / "runs" / "srv02_rigid_sine__pd.json").stat().st_mtime_ns == kept


def test_a_failing_job_is_reported_not_raised(tmp_path):
    job = plan(["srv02_rigid/sine"], ["pd"], 2, {"horizon_steps": 200})[0]
    broken = Job.from_dict({**job.to_dict(), "controller": "missing"})
    outcome = execute([broken, job], tmp_path, workers=1, figures=False)
    statuses = {j["controller"]: j for j in outcome.summary["jobs"]}
    assert statuses["missing"]["status"] == "failed"
    assert "no controller 'missing'" in statuses["missing"]["message"]
    assert statuses["pd"]["status"] == "complete" and outcome.exit_code == 1
