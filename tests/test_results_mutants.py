"""ilc_mj/run/results.py on small hand-made runs (no simulation): the summary's fields and
metrics, the theory comparison, save/load round trips (compressed and checkpoint), damaged
files, atomic writes, JSON without NaN, the output checks and the provenance digests."""

from __future__ import annotations

import fnmatch
import hashlib
import json
import os
import platform
import stat
import subprocess
from types import SimpleNamespace

import numpy as np
import pytest

import ilc_mj
from ilc_mj.errors import IlcError
from ilc_mj.run import results
from ilc_mj.run.results import DamagedRun, Run


def _run(**fields):
    t = np.arange(4) * 0.01
    e = np.array(
        [
            [[0.2, -0.4], [0.1, 0.0], [0.0, 0.3], [-0.2, 0.1]],
            [[0.02, 0.01], [-0.03, 0.0], [0.01, 0.02], [0.0, -0.01]],
        ]
    )  # (2 trials, 4 samples, 2 outputs)
    y_d = np.ones_like(e)
    u = np.array([[[1.0], [-2.0], [0.5], [0.0]], [[3.0], [0.0], [-1.0], [0.0]]])
    base = dict(
        task="qdrone/x",
        controller="ilc",
        law="quadrotor_ilc",
        dt=0.01,
        outputs=("x", "yaw"),
        actuators=("rotor_1",),
        angular=(False, True),
        tolerance=0.05,
        t=t,
        y_d=y_d,
        y=y_d - e,
        e=e,
        u=u,
        signals={"s": e[..., :1] * 2},
        status="complete",
        message="",
        requested_iterations=3,
        wall_time=1.23456,
        gains={"beta": 0.5},
        trial_path="fast:lean",
        trial_kinds=("learn", "probe", "learn"),
        probes={"y": e[:1]},
        conditions={"noise": 0.1},
        provenance={"seed": 7},
    )
    base.update(fields)
    return Run(**base)


def test_run_metrics_and_display():
    run = _run()
    assert run.iterations == 2 and run.extra_experiments == 1
    np.testing.assert_allclose(run.max_error, [[0.2, 0.4], [0.03, 0.02]])
    np.testing.assert_allclose(run.rms_error[1], np.sqrt(np.mean(run.e[1] ** 2, axis=0)))
    np.testing.assert_allclose(run.max_input, [[2.0], [3.0]])
    assert run.converged_at == 2
    np.testing.assert_allclose(run.display_scale(), [1.0, 180.0 / np.pi])
    assert run.display_units() == ["m", "deg"]
    assert _run(status="diverged").converged_at is None
    assert _run(status="diverging").converged_at == 2
    assert _run(tolerance=None).converged_at is None
    assert _run(tolerance=0.01).converged_at is None


def test_summary_fields():
    s = _run().summary()
    assert s["format"] == results.FORMAT
    assert (s["task"], s["controller"], s["law"], s["status"], s["message"]) == (
        "qdrone/x",
        "ilc",
        "quadrotor_ilc",
        "complete",
        "",
    )
    assert s["iterations"] == 2 and s["requested_iterations"] == 3 and s["horizon_steps"] == 4
    assert s["dt"] == 0.01 and s["tolerance"] == 0.05 and s["converged_at"] == 2
    assert s["outputs"] == ["x", "yaw"] and s["actuators"] == ["rotor_1"] and s["angular"] == [False, True]
    assert s["wall_time_s"] == 1.235 and s["gains"] == {"beta": 0.5}
    assert s["trial_path"] == "fast:lean" and s["trial_kinds"] == ["learn", "probe", "learn"]
    assert s["extra_experiments"] == 1
    assert s["conditions"] == {"noise": 0.1} and s["provenance"] == {"seed": 7}
    m = s["metrics"]
    np.testing.assert_allclose(m["max_abs_error"], [[0.2, 0.4], [0.03, 0.02]])
    np.testing.assert_allclose(m["max_abs_error_display"], [[0.2, np.degrees(0.4)], [0.03, np.degrees(0.02)]])
    np.testing.assert_allclose(m["rms_error"], _run().rms_error)
    np.testing.assert_allclose(m["rms_error_display"], _run().rms_error * [1.0, 180 / np.pi])
    np.testing.assert_allclose(m["max_abs_input"], [[2.0], [3.0]])
    json.dumps(results.finite_json(s))


def test_theory_summary_compares_the_prediction_with_iteration_2():
    assert _run().theory_summary() == {}
    run = _run()
    pred = run.e[1] * 2.0  # predicts twice the observed iteration-2 error
    run.theory = {"rho": 0.5, "predicted_error": pred}
    out = run.theory_summary()
    assert out["rho"] == 0.5 and "predicted_error" not in out
    first = out["first_update"]
    np.testing.assert_allclose(first["predicted_max_abs_error"], [0.06, 0.04])
    np.testing.assert_allclose(first["observed_max_abs_error"], [0.03, 0.02])
    np.testing.assert_allclose(first["predicted_max_abs_error_display"], [0.06, np.degrees(0.04)])
    np.testing.assert_allclose(first["observed_max_abs_error_display"], [0.03, np.degrees(0.02)])
    np.testing.assert_allclose(first["relative_difference"], [1.0, 1.0])
    np.testing.assert_allclose(first["signal_relative_difference"], [1.0, 1.0])
    e1, e2 = np.linalg.norm(run.e[0], axis=0), np.linalg.norm(run.e[1], axis=0)
    np.testing.assert_allclose(first["observed_contraction"], e2 / e1)
    zero = _run()
    zero.e = zero.e.copy()
    zero.e[1, :, 0] = 0.0  # nothing observed on channel 0: no ratio
    zero.theory = {"predicted_error": pred}
    assert zero.theory_summary()["first_update"]["relative_difference"][0] is None
    one = _run(e=_run().e[:1], u=_run().u[:1])
    one.theory = {"predicted_error": pred}
    assert "first_update" not in one.theory_summary()
    wrong = _run()
    wrong.theory = {"predicted_error": pred[:2]}
    assert "first_update" not in wrong.theory_summary()


@pytest.mark.parametrize("checkpoint", [False, True])
def test_save_and_load_round_trip(tmp_path, checkpoint):
    run = _run()
    run.theory = {"rho": 0.5, "predicted_error": run.e[1] * 2.0}
    path = run.save(tmp_path, checkpoint=checkpoint)
    assert path == tmp_path / "qdrone_x__ilc.json"
    assert path.with_suffix(".npz").is_file()
    back = Run.load(path.with_suffix(".npz"))
    for name in ("task", "controller", "law", "dt", "outputs", "actuators", "angular", "tolerance"):
        assert getattr(back, name) == getattr(run, name), name
    for name in ("status", "message", "requested_iterations", "gains", "trial_path", "trial_kinds"):
        assert getattr(back, name) == getattr(run, name), name
    assert back.conditions == run.conditions and back.provenance == run.provenance
    assert back.wall_time == pytest.approx(1.235)
    for name in ("t", "y_d", "y", "e", "u"):
        np.testing.assert_array_equal(getattr(back, name), getattr(run, name))
    np.testing.assert_array_equal(back.signals["s"], run.signals["s"])
    np.testing.assert_array_equal(back.probes["y"], run.probes["y"])
    assert back.theory["rho"] == 0.5 and "first_update" not in back.theory
    np.testing.assert_array_equal(back.theory["predicted_error"], run.theory["predicted_error"])
    assert back.summary() == run.summary()
    mode = stat.S_IMODE(os.stat(path).st_mode)
    assert mode == results._FILE_MODE
    assert not list(tmp_path.glob(".*.tmp"))
    with np.load(path.with_suffix(".npz")) as data:  # compressed unless a checkpoint
        compressed = {info.compress_type for info in data.zip.infolist()}
    assert compressed == ({0} if checkpoint else {8})


def test_save_with_a_stem_and_load_of_damaged_files(tmp_path):
    run = _run()
    path = run.save(tmp_path, stem="mine")
    assert path.name == "mine.json"
    npz = path.with_suffix(".npz")
    npz.write_bytes(npz.read_bytes()[:40])  # truncated
    with pytest.raises(DamagedRun, match=r"mine\.json/\.npz: damaged run"):
        Run.load(path)
    npz.unlink()
    with pytest.raises(DamagedRun):
        Run.load(path)
    run.save(tmp_path, stem="mine")
    path.write_text("{")
    with pytest.raises(DamagedRun):
        Run.load(path)
    path.write_text(json.dumps({"task": "x"}))
    with pytest.raises(DamagedRun, match="damaged"):
        Run.load(path)
    assert isinstance(DamagedRun(path, "x"), IlcError) and DamagedRun(path, "x").path == path


def test_finite_json_and_write_json_never_write_nan(tmp_path):
    data = {
        "a": [1.0, float("nan"), np.float32(np.inf)],
        "b": (np.array([1.0, -np.inf]), 2),
        "c": "x",
        "d": 3,
    }
    assert results.finite_json(data) == {"a": [1.0, None, None], "b": [[1.0, None], 2], "c": "x", "d": 3}
    assert results.finite_json(np.float64(2.5)) == 2.5
    path = tmp_path / "sub" / "d.json"
    results.write_json(
        path, {"x": np.float64(np.nan), "n": np.int64(3), "t": (1, 2), "arr": np.array([1, 2])}
    )
    text = path.read_text()
    assert text.endswith("\n") and "NaN" not in text
    assert json.loads(text) == {"x": None, "n": 3, "t": [1, 2], "arr": [1, 2]}
    with pytest.raises(TypeError, match="not JSON serialisable: object"):
        results.write_json(path, {"bad": object()})
    assert json.loads(path.read_text())["n"] == 3, "a failed write leaves the old file"
    assert not list(path.parent.glob(".*.tmp"))


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "f.bin"

    def boom(f):
        f.write(b"half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        results.atomic_write(target, boom)
    assert not target.exists() and not list(tmp_path.iterdir())
    results.atomic_write(target, lambda f: f.write(b"ok"), sync=False)
    assert target.read_bytes() == b"ok"


def test_output_checks(tmp_path):
    assert results.check_directory(tmp_path / "new" / "dir") == tmp_path / "new" / "dir"
    assert (tmp_path / "new" / "dir").is_dir() and not list((tmp_path / "new" / "dir").iterdir())
    a_file = tmp_path / "file"
    a_file.write_text("")
    with pytest.raises(IlcError, match=r"^--out .*file: is a file, not a directory"):
        results.check_directory(a_file)
    with pytest.raises(IlcError, match=r"^--rrd .*file: is a file"):
        results.check_directory(a_file, "--rrd")
    with pytest.raises(IlcError, match="cannot write there"):
        results.check_directory(a_file / "below")
    assert results.check_file(tmp_path / "x" / "r.rrd", "--rrd") == tmp_path / "x" / "r.rrd"
    assert (tmp_path / "x").is_dir()
    with pytest.raises(IlcError, match=r"^--rrd .*: is a directory, not a file"):
        results.check_file(tmp_path, "--rrd")
    assert results.run_stem("srv02_rigid/sine", "pd") == "srv02_rigid_sine__pd"


def test_provenance_digests_follow_the_inputs():
    spec = ilc_mj.load_task("srv02_rigid/sine")
    files = results.task_files(spec)
    assert set(files) == {"tasks/srv02_rigid/defaults.toml", "tasks/srv02_rigid/sine.toml"}
    assert all(isinstance(v, str) and len(v) == 64 for v in files.values())
    a = results.run_inputs(spec, "pd", 10, {})
    assert a == results.run_inputs(spec, "pd", 10, None) and len(a) == 64
    assert a != results.run_inputs(spec, "pd", 11, {})
    assert a != results.run_inputs(spec, "adaptive", 10, {})
    assert a != results.run_inputs(spec, "pd", 10, {"gamma": 0.5})
    changed = ilc_mj.load_task("srv02_rigid/sine", horizon_steps=100)
    assert results.run_inputs(changed, "pd", 10, None) is None  # overrides not known
    assert results.run_inputs(changed, "pd", 10, {"horizon_steps": 100}) is not None
    p = results.provenance(spec, "pd", 10, {"gamma": 0.5})
    assert p["task_files"] == files and p["overrides"] == {"gamma": 0.5}
    assert p["inputs"] == results.run_inputs(spec, "pd", 10, {"gamma": 0.5})
    assert p["ilc_mj"]["version"] and "revision" in p["ilc_mj"]
    assert p["versions"]["python"] and "numpy" in p["versions"]
    q = results.provenance(changed, "pd", 10)
    assert q["overrides"] is None and q["inputs"] is None
    measured = ilc_mj.load_task("srv02_rigid/measured")
    assert any(k.endswith("arm_move.csv") for k in results.task_files(measured))


def test_umask_is_read_without_changing_it_and_files_get_its_mode(tmp_path):
    old = os.umask(0o027)
    try:
        assert results._umask() == 0o027
        assert results._umask() == 0o027, "reading it leaves it as it was"
    finally:
        os.umask(old)
    assert results._FILE_MODE == 0o666 & ~old


def test_output_checks_on_existing_and_unwritable_places(tmp_path):
    assert results.check_directory(tmp_path) == tmp_path  # exists already: fine
    assert not list(tmp_path.iterdir()), "the write probe is removed"
    a_file = tmp_path / "file"
    a_file.write_text("")
    with pytest.raises(IlcError, match=r"^--out .*below: cannot write there: Not a directory$"):
        results.check_directory(a_file / "below")
    with pytest.raises(IlcError, match=r"^--rrd .*: cannot write there"):
        results.check_file(a_file / "below" / "r.rrd", "--rrd")


def test_git_runs_in_the_package_directory():
    assert results._git("--version").startswith("git version")
    rev = results.project_revision()
    assert set(rev) == {"version", "revision", "dirty"}
    if rev["revision"] is not None:  # a run from the project's own checkout
        assert len(rev["revision"]) == 40 and isinstance(rev["dirty"], bool)
    else:
        assert rev["dirty"] is None


def test_a_data_file_outside_the_catalogue_is_named_by_its_path(tmp_path):
    data = tmp_path / "move.csv"
    data.write_text("t,y\n" + "".join(f"{k * 0.1!r},{k * 0.01!r}\n" for k in range(8)))
    task = tmp_path / "mine.toml"
    task.write_text(
        'plant = "srv02_rigid"\ncontrol_timestep = 0.002\nhorizon_steps = 10\ntolerance_deg = 1.0\n'
        '[reference.servo_angle]\ntype = "samples"\nfile = "move.csv"\ncolumn = "y"\n'
    )
    spec = ilc_mj.load_task(task)
    files = results.task_files(spec)
    assert files[str(data)] == results.file_digest(data)
    assert files[str(task)] == results.file_digest(task)
    data.unlink()  # removed since the task was loaded
    assert results.task_files(spec)[str(data)] is None


def test_the_inputs_digest_is_stable_and_order_free():
    """``--resume`` compares the digest of a saved run with a new one: it must not depend on
    the order overrides were given in nor on their numpy types, and keeps its definition
    (sha256 of the sorted JSON of files, overrides, iterations, controller and law)."""
    spec = ilc_mj.load_task("srv02_rigid/sine")
    a = results.run_inputs(spec, "pd", 10, {"gamma": 0.5, "horizon_steps": 100})
    assert a == results.run_inputs(spec, "pd", 10, {"horizon_steps": 100, "gamma": 0.5})
    assert a == results.run_inputs(spec, "pd", 10, {"gamma": np.float64(0.5), "horizon_steps": np.int64(100)})
    data = {
        "files": results.task_files(spec),
        "overrides": {"gamma": 0.5, "horizon_steps": 100},
        "iterations": 10,
        "controller": "pd",
        "law": "pd",
    }
    assert a == hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def test_a_save_is_synced_to_disk_and_a_checkpoint_is_not(tmp_path, monkeypatch):
    """A run saved at the end survives a power cut (both files fsync'ed before the
    rename); the per-trial checkpoint, replaced by the next one, skips the fsync."""
    synced = []
    real = os.fsync
    monkeypatch.setattr(results.os, "fsync", lambda fd: synced.append(fd) or real(fd))
    _run().save(tmp_path / "final")
    assert len(synced) == 2
    synced.clear()
    _run().save(tmp_path / "checkpoint", checkpoint=True)
    assert synced == []
    results.atomic_write(tmp_path / "x", lambda f: f.write(b"1"))
    assert len(synced) == 1


def test_json_files_are_indented_in_insertion_order(tmp_path):
    path = tmp_path / "a" / "b" / "c.json"  # directories made as needed
    results.write_json(path, {"b": 1, "a": {"c": [2, 3]}})
    assert path.read_text() == '{\n  "b": 1,\n  "a": {\n    "c": [\n      2,\n      3\n    ]\n  }\n}\n'


def test_the_temporary_file_is_hidden_beside_the_target(tmp_path):
    """While written, a file is ``.<name>.*.tmp`` in the target's directory: what
    ``clean_temporaries`` removes after a kill, and renamed on the same file system."""
    seen = []
    target = tmp_path / "out" / "run.npz"
    results.atomic_write(target, lambda f: seen.extend(p.name for p in target.parent.iterdir()))
    assert len(seen) == 1 and seen[0].startswith(".run.npz.") and seen[0].endswith(".tmp")
    assert [p.name for p in target.parent.iterdir()] == ["run.npz"]


def test_a_damaged_run_says_what_is_wrong(tmp_path):
    run = _run(status="diverged", message="diverged at trial 2, t = 0.01 s")
    path = run.save(tmp_path)
    back = Run.load(path)
    assert back.status == "diverged" and back.message == "diverged at trial 2, t = 0.01 s"
    path.with_suffix(".npz").unlink()
    with pytest.raises(DamagedRun, match="No such file or directory$"):
        Run.load(path)
    run.save(tmp_path)
    path.write_text("{")
    with pytest.raises(DamagedRun, match="Expecting property name"):
        Run.load(path)
    path.write_text(json.dumps({"task": "x"}))
    with pytest.raises(DamagedRun, match="'controller'$"):
        Run.load(path)


def test_a_run_saved_before_the_newer_fields_loads_with_their_defaults(tmp_path):
    path = _run().save(tmp_path)
    data = json.loads(path.read_text())
    for key in ("trial_path", "trial_kinds", "conditions", "provenance"):
        del data[key]
    path.write_text(json.dumps(data))
    back = Run.load(path)
    assert (back.trial_path, back.trial_kinds, back.conditions, back.provenance) == ("", (), {}, {})


def test_provenance_names_the_platform_and_the_seed():
    spec = ilc_mj.load_task("srv02_rigid/sine")
    p = results.provenance(spec, "pd", 10, {})
    assert p["platform"] == platform.platform()
    assert p["seed"] is None  # identically reset trials draw nothing


# --- what the first pass over today's code left (mutmut survivors) --------------------------


def test_write_json_syncs_unless_told_not_to(tmp_path, monkeypatch):
    """A summary (summary.json, a run's JSON) is fsync'ed by default: only a checkpoint opts out."""
    synced = []
    real = os.fsync
    monkeypatch.setattr(results.os, "fsync", lambda fd: synced.append(fd) or real(fd))
    results.write_json(tmp_path / "a.json", {"a": 1})
    assert len(synced) == 1
    results.write_json(tmp_path / "b.json", {"a": 1}, sync=False)
    assert len(synced) == 1


def test_the_write_check_probes_the_directory_itself_with_a_hidden_tmp_file(tmp_path, monkeypatch):
    """The probe is made where the outputs will go (a probe elsewhere proves nothing about
    it), and is named as the temporaries ``clean_temporaries`` deletes (``.*.tmp``), should
    the process be killed before it is removed."""
    made = []
    real = results.tempfile.mkstemp

    def spy(*args, **kwargs):
        fd, path = real(*args, **kwargs)
        made.append(os.path.abspath(path))
        return fd, path

    monkeypatch.setattr(results.tempfile, "mkstemp", spy)
    target = tmp_path / "out"
    assert results.check_directory(target) == target
    (probe,) = made
    name = os.path.basename(probe)
    assert os.path.dirname(probe) == str(target)
    assert name.startswith(".write-check.") and name.endswith(".tmp") and fnmatch.fnmatch(name, ".*.tmp")
    assert not os.path.exists(probe) and list(target.iterdir()) == []


def _git(*args, cwd):
    return subprocess.run(
        ["git", "-C", str(cwd), "-c", "user.name=t", "-c", "user.email=t@example.org", *args],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()


def test_project_revision_is_the_head_of_the_checkout_holding_the_package(tmp_path, monkeypatch):
    repo = tmp_path / "repo"
    (repo / "ilc_mj").mkdir(parents=True)
    (repo / "ilc_mj" / "a.py").write_text("x = 1\n")
    _git("init", "-q", cwd=repo)
    _git("add", "ilc_mj/a.py", cwd=repo)
    _git("commit", "-q", "-m", "one", cwd=repo)
    head = _git("rev-parse", "HEAD", cwd=repo)
    monkeypatch.setattr(results, "_PACKAGE", (repo / "ilc_mj").resolve())
    monkeypatch.chdir(tmp_path)  # git looks at the package's directory, not the caller's
    version = results.project_revision()["version"]
    assert results.project_revision.__wrapped__() == {"version": version, "revision": head, "dirty": False}
    (repo / "ilc_mj" / "new.py").write_text("")  # untracked: not a local change
    assert results.project_revision.__wrapped__()["dirty"] is False
    (repo / "ilc_mj" / "a.py").write_text("x = 2\n")
    assert results.project_revision.__wrapped__() == {"version": version, "revision": head, "dirty": True}


def test_a_source_tree_without_git_has_no_revision_even_from_its_root(tmp_path, monkeypatch):
    """An unpacked source tree, run from its own root: git fails there, and that is no
    revision (None), never an empty one."""
    tree = tmp_path / "tree"
    (tree / "ilc_mj").mkdir(parents=True)
    monkeypatch.setattr(results, "_PACKAGE", (tree / "ilc_mj").resolve())
    monkeypatch.chdir(tree)
    rev = results.project_revision.__wrapped__()
    assert (rev["revision"], rev["dirty"]) == (None, None)
    with pytest.raises(subprocess.CalledProcessError):
        results._git("no-such-command")


_SAMPLES_TASK = (
    'plant = "srv02_rigid"\ncontrol_timestep = 0.002\nhorizon_steps = 10\ntolerance_deg = 1.0\n'
    '[reference.servo_angle]\ntype = "samples"\nfile = "{file}"\ncolumn = "y"\n'
)


def _samples_task(folder, file):
    data = folder / file
    data.parent.mkdir(parents=True, exist_ok=True)
    data.write_text("t,y\n" + "".join(f"{k * 0.1!r},{k * 0.01!r}\n" for k in range(8)))
    task = folder / "mine.toml"
    task.write_text(_SAMPLES_TASK.format(file=file))
    return task, data


def test_a_task_file_removed_since_loading_has_no_digest(tmp_path):
    task, data = _samples_task(tmp_path, "move.csv")
    spec = ilc_mj.load_task(task)
    task.unlink()
    files = results.task_files(spec)
    assert files[str(task)] is None and files[str(data)] == results.file_digest(data)


def test_a_data_file_in_a_folder_with_a_colon_is_named_and_hashed(tmp_path):
    """A samples reference's source is ``<file>:<column>``: the file is what comes before
    the last colon, whatever colons its path holds."""
    task, data = _samples_task(tmp_path, "run:2/move:v1.csv")
    files = results.task_files(ilc_mj.load_task(task))
    assert files[str(data)] == results.file_digest(data)


def test_provenance_records_the_seed_of_the_trial_varying_conditions():
    overrides = {"conditions.seed": 5, "conditions.noise.servo_angle.std": 0.001}
    spec = ilc_mj.load_task("srv02_rigid/sine", **overrides)
    assert results.provenance(spec, "pd", 3, overrides)["seed"] == 5


def test_provenance_of_a_spec_without_conditions_has_no_seed():
    """provenance() reads what it needs off the spec; one without trial-varying conditions
    (a spec-like object of a plug-in) records no seed instead of failing."""
    spec = SimpleNamespace(
        layers=(), reference={}, open_loop={}, controllers={"pd": SimpleNamespace(law="pd")}
    )
    made = results.provenance(spec, "pd", 2)
    assert made["seed"] is None and made["task_files"] == {} and made["overrides"] == {}
