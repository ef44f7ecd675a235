"""Rerun logging: a recording read back with rerun's own reader, the scene recorder."""

import numpy as np
import pytest
import rerun as rr

import ilc_mj
from ilc_mj.bench import rrlog
from ilc_mj.cli import main
from ilc_mj.run.runner import run_controller

TASK = "srv02_rigid/sine"


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    spec = ilc_mj.load_task(TASK, horizon_steps=300)
    env = rrlog.SceneRecorder(ilc_mj.make(spec), trials=rrlog.scene_trials(3))
    run = run_controller(spec, "adaptive", 3, env=env)
    path = tmp_path_factory.mktemp("rrd") / "run.rrd"
    rrlog.write_recording(path, [(run, env.scene())], "test")
    return path, run, env


def _chunks(path, entity):
    store = rr.chunk.RrdReader(str(path)).store()
    return [c for c in store.stream().to_chunks() if c.entity_path == entity]


def test_recording_has_the_entities_and_timelines(logged):
    path, run, _ = logged
    contents = rrlog.recording_contents(path)
    assert {"iteration", "sim_time"} <= set(contents["timelines"])
    p = "/srv02_rigid/sine/adaptive"
    for trial in (1, 2, 3):
        for name in ("y_d", "y", "e", "u", "s"):
            assert f"{p}/trials/{trial:03d}/{name}" in contents["entities"], (trial, name)
    for name in ("max_abs_error", "rms_error", "max_abs_input", "tolerance"):
        assert f"{p}/metrics/{name}" in contents["entities"], name
    assert f"{p}/scene/trial_001/bar" in contents["entities"]
    assert f"{p}/scene/trial_001/bar/bar" in contents["entities"]
    assert f"{p}/info" in contents["entities"]
    assert rr.chunk.RrdReader(str(path)).blueprints(), "no blueprint in the file"


def test_a_trial_is_one_chunk_of_columns_with_the_run_values(logged):
    path, run, _ = logged
    data = [c for c in _chunks(path, "/srv02_rigid/sine/adaptive/trials/002/y") if not c.is_static]
    assert len(data) == 1, "a trial's series must arrive as one send_columns chunk"
    chunk = data[0]
    assert chunk.num_rows == run.t.shape[0]
    assert set(chunk.timeline_names) == {"iteration", "sim_time"}
    batch = chunk.to_record_batch()
    values = np.array([v[0] for v in batch.column("Scalars:scalars").to_pylist()])
    np.testing.assert_allclose(values, np.degrees(run.y[1, :, 0]))
    assert set(batch.column("iteration").to_pylist()) == {2}


def test_metrics_are_one_row_per_iteration(logged):
    path, run, _ = logged
    rows = [c for c in _chunks(path, "/srv02_rigid/sine/adaptive/metrics/max_abs_error") if not c.is_static]
    assert sum(c.num_rows for c in rows) == run.iterations
    assert all(c.timeline_names == ["iteration"] for c in rows)


def test_scene_recorder_samples_chosen_trials_from_the_reset_state(logged):
    _, run, env = logged
    assert sorted(env.scene().trials) == [1, 2, 3]
    poses = env.poses(1)
    assert poses.t[0] == 0.0 and np.all(np.diff(poses.t) > 0)
    assert poses.xpos.shape == (poses.t.shape[0], len(env.geometry.bodies), 3)
    assert np.allclose(np.linalg.norm(poses.xquat, axis=-1), 1.0)
    assert env.control_timestep() == run.dt  # every other attribute is the env's
    bar = env.geometry.body_names.index("bar")
    assert bar in env.geometry.bodies


def test_scene_round_trips_through_npz(logged, tmp_path):
    _, _, env = logged
    scene = env.scene()
    loaded = rrlog.Scene.load(scene.save(tmp_path / "scene.npz"))
    assert loaded.geometry.geom_names == scene.geometry.geom_names
    np.testing.assert_allclose(loaded.trials[3].xpos, scene.trials[3].xpos, atol=1e-6)


def test_run_rrd_logs_every_trial_live(tmp_path, capsys):
    rrd = tmp_path / "live.rrd"
    assert (
        main(
            [
                "run",
                TASK,
                "-c",
                "pd",
                "-k",
                "2",
                "--set",
                "horizon_steps=200",
                "--out",
                str(tmp_path),
                "--rrd",
                str(rrd),
            ]
        )
        == 0
    )
    assert f"recording {rrd}" in capsys.readouterr().out
    contents = rrlog.recording_contents(rrd)
    for trial in (1, 2):
        assert f"/srv02_rigid/sine/pd/trials/{trial:03d}/e" in contents["entities"]
        assert f"/srv02_rigid/sine/pd/scene/trial_{trial:03d}/bar" in contents["entities"]
    assert not list(tmp_path.glob(".*.tmp"))


def test_sink_flags_are_exclusive(capsys):
    with pytest.raises(SystemExit):
        main(["run", TASK, "-c", "pd", "--rrd", "a.rrd", "--spawn"])
    assert "not allowed with" in capsys.readouterr().err
