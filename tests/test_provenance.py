"""Provenance: every run records what made it; ``--resume`` redoes runs whose inputs
changed and refuses a directory another bench writes; ``ilc-mj verify`` re-runs a results
directory bitwise."""

import dataclasses
import hashlib
import importlib.metadata as md
import json
import platform
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ilc_mj
from ilc_mj.bench import report
from ilc_mj.bench import verify as verification
from ilc_mj.bench.execute import execute
from ilc_mj.bench.layout import LOCK, DirectoryLock
from ilc_mj.bench.plan import make_job
from ilc_mj.cli import main
from ilc_mj.errors import IlcError
from ilc_mj.resources import tasks_dir
from ilc_mj.run import results
from ilc_mj.run.results import Run, project_revision, run_inputs
from ilc_mj.run.runner import run_controller

TINY = {"horizon_steps": 60}
ROOT = Path(ilc_mj.__file__).resolve().parents[1]


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _git_head() -> str | None:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        return None
    return subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True
    ).stdout.strip()


def _jobs(task: str = "srv02_rigid/sine", controllers=("pd", "adaptive"), iterations: int = 2):
    return [make_job(task, c, iterations, dict(TINY)) for c in controllers]


def _mine(tmp_path: Path) -> Path:
    """A copy of the rigid-arm task outside the catalogue (its plant's defaults still apply)."""
    path = tmp_path / "mine.toml"
    shutil.copy(tasks_dir() / "srv02_rigid" / "sine.toml", path)
    return path


# --- what a run records -------------------------------------------------------------------
def test_every_run_records_what_made_it(tmp_path):
    spec = ilc_mj.load_task("srv02_rigid/sine", **TINY)
    run = run_controller(spec, "pd", 2, overrides=dict(TINY))
    prov = run.provenance
    assert prov["ilc_mj"]["version"] == md.version("ilc_mj")
    assert prov["ilc_mj"]["revision"] == _git_head()
    layers = ("srv02_rigid/defaults.toml", "srv02_rigid/sine.toml")
    assert prov["task_files"] == {f"tasks/{name}": _sha(tasks_dir() / name) for name in layers}
    assert prov["overrides"] == TINY and len(prov["inputs"]) == 64
    assert prov["inputs"] == run_inputs(spec, "pd", 2, TINY)
    for dist in ("mujoco", "dm-control", "numpy"):
        assert prov["versions"][dist] == md.version(dist), dist
    assert prov["versions"]["python"] == platform.python_version()
    assert prov["platform"] == platform.platform() and prov["seed"] is None
    assert run.gains == dataclasses.asdict(spec.controllers["pd"].gains)  # resolved gains
    path = run.save(tmp_path)
    assert json.loads(path.read_text())["provenance"] == json.loads(json.dumps(prov))
    assert Run.load(path).provenance == json.loads(json.dumps(prov))


def test_the_run_so_far_carries_its_provenance_too():
    # what ilc-mj run saves after every trial (an interrupted run keeps it)
    spec = ilc_mj.load_task("srv02_rigid/sine", **TINY)
    seen = []
    final = run_controller(spec, "pd", 2, overrides=dict(TINY), on_trial=lambda r: seen.append(r))
    assert [r.iterations for r in seen] == [1, 2]
    assert all(r.provenance == final.provenance and r.gains == final.gains for r in seen)
    assert final.provenance["inputs"] is not None


def test_a_reference_data_file_is_hashed_with_the_task_files():
    spec = ilc_mj.load_task("srv02_rigid/measured")
    files = results.task_files(spec)
    data = [f for f in files if f.endswith(".csv")]
    assert data, files
    assert files[data[0]] == _sha(tasks_dir().parent / data[0])


def test_unknown_overrides_leave_the_inputs_unknown():
    spec = ilc_mj.load_task("srv02_rigid/sine", **TINY)  # with --set, not told which
    prov = results.provenance(spec, "pd", 2)
    assert prov["overrides"] is None and prov["inputs"] is None


def test_without_git_the_revision_is_none_and_the_version_stays(monkeypatch):
    def no_git(*args, **kwargs):
        raise FileNotFoundError("git")

    project_revision.cache_clear()
    monkeypatch.setattr(results.subprocess, "run", no_git)
    try:
        assert project_revision() == {"version": md.version("ilc_mj"), "revision": None, "dirty": None}
        spec = ilc_mj.load_task("srv02_rigid/sine", **TINY)
        assert run_controller(spec, "pd", 1, overrides=dict(TINY)).provenance["ilc_mj"]["revision"] is None
    finally:
        project_revision.cache_clear()


def test_another_repository_is_not_our_revision(monkeypatch, tmp_path):
    project_revision.cache_clear()
    monkeypatch.setattr(
        results, "_git", lambda *args: str(tmp_path) if "--show-toplevel" in args else "f" * 40
    )
    try:
        assert project_revision()["revision"] is None
    finally:
        project_revision.cache_clear()


def test_inputs_digest_follows_task_files_overrides_iterations_and_controller(tmp_path):
    path = _mine(tmp_path)
    spec = ilc_mj.load_task(path)
    digest = run_inputs(spec, "pd", 3, {})
    assert run_inputs(ilc_mj.load_task(path), "pd", 3, {}) == digest  # the same inputs
    assert run_inputs(spec, "pd", 4, {}) != digest
    assert run_inputs(spec, "pd", 3, {"horizon_steps": 50}) != digest
    assert run_inputs(spec, "adaptive", 3, {}) != digest
    path.write_text(path.read_text() + "\n# edited\n")
    assert run_inputs(ilc_mj.load_task(path), "pd", 3, {}) != digest


def test_the_summary_records_the_revision_and_each_runs_inputs(tmp_path):
    outcome = execute(_jobs(controllers=("pd",), iterations=1), tmp_path, workers=1, figures=False)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["provenance"]["ilc_mj"]["revision"] == _git_head()
    (entry,) = summary["jobs"]
    saved = json.loads((tmp_path / "runs" / f"{entry['stem']}.json").read_text())
    assert entry["inputs"] == saved["provenance"]["inputs"] and outcome.exit_code == 0
    head = _git_head()
    text = report.build(tmp_path, figures=False).read_text()
    assert (f"revision {head[:12]}" if head else "no git revision") in text


# --- --resume: changed inputs and the lock -------------------------------------------------
def _resume(jobs, out) -> list[str]:
    ran: list[str] = []
    execute(
        jobs, out, workers=1, figures=False, resume=True, on_done=lambda e, d, t: ran.append(e["controller"])
    )
    return ran


def test_resume_redoes_the_runs_whose_task_file_changed(tmp_path):
    path, out = _mine(tmp_path), tmp_path / "out"
    jobs = [make_job(str(path), c, 2, dict(TINY)) for c in ("pd", "adaptive")]
    execute(jobs, out, workers=1, figures=False)
    assert _resume(jobs, out) == []  # nothing changed: nothing to redo
    path.write_text(path.read_text() + "\n# edited\n")
    assert sorted(_resume(jobs, out)) == ["adaptive", "pd"]
    assert _resume(jobs, out) == []


def test_resume_redoes_a_run_whose_iterations_changed_or_that_records_no_inputs(tmp_path):
    jobs = _jobs()
    execute(jobs, tmp_path, workers=1, figures=False)
    changed = [dataclasses.replace(jobs[0], iterations=3), jobs[1]]
    assert _resume(changed, tmp_path) == ["pd"]
    run_json = tmp_path / "runs" / f"{jobs[1].stem}.json"
    data = json.loads(run_json.read_text())
    del data["provenance"]  # a run saved before runs recorded their inputs
    run_json.write_text(json.dumps(data))
    assert _resume(changed, tmp_path) == ["adaptive"]


@pytest.fixture
def live_pid():
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    yield proc.pid
    proc.kill()
    proc.wait()


def _lock(directory: Path, pid: int) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    (directory / LOCK).write_text(json.dumps({"pid": pid, "host": socket.gethostname(), "started": "then"}))


def test_a_directory_another_bench_is_writing_is_refused(tmp_path, live_pid, capsys):
    jobs = _jobs(controllers=("pd",), iterations=1)
    execute(jobs, tmp_path, workers=1, figures=False)
    _lock(tmp_path, live_pid)
    with pytest.raises(IlcError, match=f"another bench is writing it \\(pid {live_pid} on"):
        execute(jobs, tmp_path, workers=1, figures=False, resume=True)
    assert main(["bench", "--resume", str(tmp_path), "-q"]) == 2
    err = capsys.readouterr().err
    assert f"pid {live_pid}" in err and len(err.strip().splitlines()) == 1, err
    assert json.loads((tmp_path / LOCK).read_text())["pid"] == live_pid  # not ours to remove


def test_this_process_holding_the_lock_refuses_a_second_bench(tmp_path):
    lock = DirectoryLock(tmp_path)
    try:
        with pytest.raises(IlcError, match="another bench is writing it"):
            execute(_jobs(controllers=("pd",), iterations=1), tmp_path, workers=1, figures=False)
    finally:
        lock.release()
    assert not (tmp_path / LOCK).exists()


def test_a_stale_lock_is_taken_over_with_a_note(tmp_path, capsys):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    _lock(tmp_path, dead.pid)
    outcome = execute(_jobs(controllers=("pd",), iterations=1), tmp_path, workers=1, figures=False)
    assert outcome.notes == [f"{tmp_path}: took over the lock of pid {dead.pid} (no longer running)"]
    assert outcome.exit_code == 0 and not (tmp_path / LOCK).exists()


def test_the_lock_goes_when_a_bench_fails(tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr("ilc_mj.bench.execute.write_summary", broken)
    with pytest.raises(OSError, match="disk full"):
        execute(_jobs(controllers=("pd",), iterations=1), tmp_path, workers=1, figures=False)
    assert not (tmp_path / LOCK).exists()


# --- ilc-mj verify ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def bench_dir(tmp_path_factory):
    """A results directory: pd and adaptive on the rigid arm, 2 short trials each."""
    out = tmp_path_factory.mktemp("verify")
    assert execute(_jobs(), out, workers=1, figures=False).exit_code == 0
    return out


def test_verify_re_runs_every_run_bitwise_and_exits_0(bench_dir, capsys):
    assert main(["verify", str(bench_dir), "-q"]) == 0
    out = capsys.readouterr().out
    assert out.count("identical") == 3 and "2 of 2 finished runs bitwise identical" in out, out


def test_verify_reproduces_a_run_stopped_as_diverging(tmp_path):
    job = make_job("srv02_rigid/sine", "pd", 8, {"horizon_steps": 500, "controllers.pd.gamma": 5.0})
    execute([dataclasses.replace(job, stop_diverging=True)], tmp_path, workers=1, figures=False)
    (check,) = verification.verify(tmp_path)
    assert check.identical, check
    assert json.loads(next((tmp_path / "runs").glob("*.json")).read_text())["iterations"] == 3


def test_verify_finds_one_changed_bit_and_exits_1(bench_dir, tmp_path, capsys):
    out = tmp_path / "copy"
    shutil.copytree(bench_dir, out)
    path = out / "runs" / "srv02_rigid_sine__adaptive.json"
    run = Run.load(path)
    run.y[1, 10, 0] = np.nextafter(run.y[1, 10, 0], np.inf)  # one ulp
    run.save(path.parent)
    assert main(["verify", str(out), "-q"]) == 1
    text = capsys.readouterr().out
    rows = {line.split()[1]: line for line in text.splitlines() if line.startswith("srv02_rigid/sine")}
    assert "identical" in rows["pd"] and "differs" in rows["adaptive"], text
    assert "y (max |Δ|" in rows["adaptive"] and "1 of 2 finished runs bitwise identical" in text


def test_verify_tells_negative_zero_from_zero():
    spec = ilc_mj.load_task("srv02_rigid/sine", horizon_steps=20)
    run = run_controller(spec, "pd", 1)  # trial 1 of PD-type: u = 0
    flipped = dataclasses.replace(run, u=-run.u)
    assert np.array_equal(run.u, flipped.u)  # equal as numbers
    assert verification.differences(run, flipped) == ["u (max |Δ| 0)"]


def test_verify_of_a_damaged_run_cannot_check_it(bench_dir, tmp_path, capsys):
    out = tmp_path / "copy"
    shutil.copytree(bench_dir, out)
    npz = out / "runs" / "srv02_rigid_sine__pd.npz"
    npz.write_bytes(npz.read_bytes()[:100])
    assert main(["verify", str(out), "-q"]) == 1
    assert "cannot check" in capsys.readouterr().out


def test_verify_refuses_a_sweep_and_skips_unfinished_jobs(bench_dir, tmp_path, capsys):
    (tmp_path / "summary.json").write_text(json.dumps({"kind": "sweep", "jobs": []}))
    assert main(["verify", str(tmp_path)]) == 2
    assert "a sweep's results" in capsys.readouterr().err
    out = tmp_path / "copy"
    shutil.copytree(bench_dir, out)
    summary = json.loads((out / "summary.json").read_text())
    summary["jobs"][1]["status"] = "incomplete"
    (out / "summary.json").write_text(json.dumps(summary))
    assert main(["verify", str(out), "-q"]) == 0
    text = capsys.readouterr().out
    assert "skipped" in text and "1 of 1 finished runs bitwise identical, 1 not finished" in text, text


def test_a_task_file_removed_after_loading_does_not_stop_the_run(tmp_path):
    path = _mine(tmp_path)
    spec = ilc_mj.load_task(path, **TINY)
    path.unlink()
    run = run_controller(spec, "pd", 1, overrides=dict(TINY))
    assert run.status == "complete" and run.provenance["task_files"][str(path)] is None
