"""Rerun logging: a recording and its blueprint read back with rerun's own reader, the
scene recorder, and what a user sees on opening a recording (the blueprint's structure):
the overview of a bench (a tab per task, its controllers side by side) and a run's own
recording (trials 1, 2 and the last)."""

import dataclasses

import numpy as np
import pytest
import rerun as rr

import ilc_mj
from ilc_mj.bench import rrlog
from ilc_mj.cli import main
from ilc_mj.run.runner import run_controller

TASK = "srv02_rigid/sine"
DRONE = "qdrone/xyz"
P = "/srv02_rigid/sine/adaptive"


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    """A recording of a rigid-arm run (3 trials) and a short drone run (4 trials)."""
    spec = ilc_mj.load_task(TASK, horizon_steps=rrlog.MIN_SAMPLES)  # not decimated
    env = rrlog.SceneRecorder(ilc_mj.make(spec), trials=rrlog.scene_trials(3))
    run = run_controller(spec, "adaptive", 3, env=env)
    dspec = ilc_mj.load_task(DRONE, horizon_steps=150)
    denv = rrlog.SceneRecorder(ilc_mj.make(dspec), trials=rrlog.scene_trials(4))
    drone = run_controller(dspec, "ilc", 4, env=denv)
    path = tmp_path_factory.mktemp("rrd") / "run.rrd"
    rrlog.write_recording(path, [(run, env.scene()), (drone, denv.scene())], "test")
    return path, run, env, drone


def _chunks(path, entity=None, store=None):
    chunks = rr.chunk.RrdReader(str(path)).store(store=store).stream().to_chunks()
    return [c for c in chunks if entity is None or c.entity_path == entity]


def _cell(batch, column):
    return batch.column(column).to_pylist()[-1][0] if column in batch.schema.names else None


def _blueprint(path):
    """The active (last) blueprint of a recording, read with rerun's reader: its views
    ({id: {class, name, origin, query, time_range}}), its containers and time panel."""
    store = rr.chunk.RrdReader(str(path)).blueprints()[-1]
    views, parts, panel = {}, {}, {}
    for chunk in _chunks(path, store=store):
        path_parts = chunk.entity_path.strip("/").split("/")
        batch = chunk.to_record_batch()
        names = set(batch.schema.names)
        if path_parts[0] == "view":
            v = views.setdefault(path_parts[1], {})
            if "ViewBlueprint:class_identifier" in names:
                v["class"] = _cell(batch, "ViewBlueprint:class_identifier")
                v["name"] = _cell(batch, "ViewBlueprint:display_name")
                v["origin"] = _cell(batch, "ViewBlueprint:space_origin")
            if "ViewContents:query" in names:
                v["query"] = batch.column("ViewContents:query").to_pylist()[-1]
            if "TimeAxis:view_range" in names:
                v["time_range"] = _cell(batch, "TimeAxis:view_range")
        elif path_parts[0] == "container":
            parts[path_parts[1]] = {n: _cell(batch, n) for n in names if n.startswith("ContainerBlueprint")}
        elif path_parts[0] == "time_panel":
            panel.update({n: _cell(batch, n) for n in names if n.startswith("TimePanelBlueprint:")})
    return views, parts, panel


def _style(path, entity, column):
    """The value of a series style column (``SeriesLines:names``, ``…:colors``) of an
    entity: static, or in the first row of its data chunk (a finished run's)."""
    for chunk in _chunks(path, entity):
        batch = chunk.to_record_batch()
        if column in batch.schema.names:
            cells = [c for c in batch.column(column).to_pylist() if c is not None]
            if cells:
                return cells[-1] if chunk.is_static else cells[0]
    return None


def _static_names(path):
    """{entity: [series names]} of every SeriesLines / SeriesPoints in the recording,
    static or in the first row of a data chunk."""
    out = {}
    for chunk in _chunks(path):
        batch = chunk.to_record_batch()
        for col in ("SeriesLines:names", "SeriesPoints:names"):
            if col in batch.schema.names:
                cells = [c for c in batch.column(col).to_pylist() if c is not None]
                if cells:
                    out[chunk.entity_path] = cells[-1] if chunk.is_static else cells[0]
    return out


def _resolve(view, entities):
    """The entities a view shows: its origin joined with its ``+ $origin/...`` queries."""
    out = []
    for q in view.get("query") or ["$origin/**"]:
        q = q.removeprefix("+ ").replace("$origin", view["origin"])
        if q.endswith("/**"):
            out += [e for e in entities if e == q[:-3] or e.startswith(q[:-2])]
        else:
            out += [e for e in entities if e == q]
    return out


def test_recording_has_the_entities_and_timelines(logged):
    path, run, _, _ = logged
    contents = rrlog.recording_contents(path)
    assert {"iteration", "sim_time"} <= set(contents["timelines"])
    for name in ("tracking/deg", "error/deg", "input/V", "signals/s"):
        assert f"{P}/{name}/trials" in contents["entities"], name
    assert f"{P}/metrics" in contents["entities"]
    assert f"{P}/scene/trials" in contents["entities"]
    assert f"{P}/scene/world" in contents["entities"]
    assert f"{P}/info" in contents["entities"]
    assert f"{P}/convergence/deg" in contents["entities"]
    assert len(rr.chunk.RrdReader(str(path)).blueprints()) == 1, "a file gets one blueprint"


def test_a_plot_is_one_chunk_of_columns_with_the_shown_trials_values(logged):
    path, run, _, _ = logged
    data = _chunks(path, f"{P}/tracking/deg/trials")
    assert len(data) == 1 and not data[0].is_static, "a plot's series and style: one send_columns chunk"
    chunk = data[0]
    assert chunk.num_rows == run.t.shape[0]
    assert chunk.timeline_names == ["sim_time"]
    values = np.array(chunk.to_record_batch().column("Scalars:scalars").to_pylist())
    # columns: the reference, then trials 1, 2, 3
    np.testing.assert_allclose(values, np.degrees(np.concatenate([run.y_d[:1], run.y])[:, :, 0]).T)


def test_series_stride_decimates_long_trials_and_keeps_short_ones():
    assert rrlog.series_stride(rrlog.MIN_SAMPLES, 0.002) == 1
    n = 20000  # a 40 s trial at 2 ms
    m = -(-n // rrlog.series_stride(n, 0.002))
    assert rrlog.MIN_SAMPLES <= m <= rrlog.MAX_SAMPLES


def test_metrics_are_one_row_per_iteration_on_the_iteration_timeline(logged):
    path, run, _, _ = logged
    rows = [c for c in _chunks(path, f"{P}/metrics") if not c.is_static]
    assert sum(c.num_rows for c in rows) == run.iterations
    assert all(c.timeline_names == ["iteration"] for c in rows)
    values = np.array(rows[0].to_record_batch().column("Scalars:scalars").to_pylist())
    np.testing.assert_allclose(values[:, 0], np.degrees(run.max_error[:, 0]))
    names = _static_names(path)[f"{P}/metrics"]
    assert names == [
        "max|e| servo_angle [deg]",
        "rms e servo_angle [deg]",
        "max|u| servo_voltage [V]",
        "tolerance servo_angle [deg]",
    ]


def test_every_run_opens_with_its_convergence_plot_drawn(logged):
    """The blueprint opens on sim_time; each run's convergence plot is a view of static
    data (shown on any timeline) with a line per output and the tolerance."""
    path, run, _, drone = logged
    views, _, panel = _blueprint(path)
    assert panel["TimePanelBlueprint:timeline"] == "sim_time"
    entities = rrlog.recording_contents(path)["entities"]
    static = {c.entity_path for c in _chunks(path) if c.is_static}
    for r, units in ((run, ["deg"]), (drone, ["m", "deg"])):
        prefix = rrlog.entity_prefix(r.task, r.controller)
        for u in units:
            conv = [v for v in views.values() if v.get("origin") == f"{prefix}/convergence/{u}"]
            assert len(conv) == 1 and conv[0]["class"] == "2D", (prefix, u)
            shown = _resolve(conv[0], entities)
            assert shown and set(shown) <= static, "convergence data must not depend on a timeline"
        outputs = [o for o, un in zip(r.outputs, r.display_units(), strict=True) if un == units[0]]
        plot = _chunks(path, f"{prefix}/convergence/{units[0]}")
        assert len(plot) == 1, "lines, dots and labels: one static chunk"
        batch = plot[0].to_record_batch()
        strips = batch.column("LineStrips2D:strips").to_pylist()[-1]
        # a max |e| and an RMS e line of K points per output (grid and dashes have 2)
        assert sum(len(s) == r.iterations for s in strips) == 2 * len(outputs)
        dots = [s for s in strips if len(s) == 2 and np.isclose(s[1][0] - s[0][0], rrlog.DOT_W)]
        assert len(dots) == r.iterations * len(outputs), "a max |e| dot per iteration and output"
        text = batch.column("Points2D:labels").to_pylist()[-1]
        assert any(t.startswith("tolerance ") for t in text)
        assert all(any(t.startswith(f"{o} ") for t in text) for o in outputs)


def test_series_names_are_unique_in_every_view_and_name_the_trials(logged):
    path, run, _, drone = logged
    views, _, _ = _blueprint(path)
    entities = rrlog.recording_contents(path)["entities"]
    names = _static_names(path)
    plots = [v for v in views.values() if v.get("class") == "TimeSeries"]
    assert plots
    for v in plots:
        shown = [n for e in _resolve(v, entities) for n in names.get(e, [])]
        assert shown, v["name"]
        assert len(shown) == len(set(shown)), (v["name"], shown)
    rigid = [v for v in plots if v["origin"] == P and v["name"].startswith("tracking")]
    assert len(rigid) == 1
    shown = [n for e in _resolve(rigid[0], entities) for n in names[e]]
    assert shown == ["reference", "trial 1", "trial 2", "trial 3"]
    error = [v for v in plots if v["origin"] == P and v["name"].startswith("error")]
    shown = [n for e in _resolve(error[0], entities) for n in names[e]]
    assert shown[:3] == ["trial 1", "trial 2", "trial 3"] and shown[3].startswith("+tolerance ")
    drone_p = rrlog.entity_prefix(drone.task, drone.controller)
    track_m = [v for v in plots if v["origin"] == drone_p and v["name"] == "tracking y_d, y [m]"]
    shown = {n for e in _resolve(track_m[0], entities) for n in names[e]}
    assert {"x trial 1", "z trial 4", "y reference"} <= shown


def test_trials_are_coloured_apart_and_the_reference_stands_out(logged):
    path, *_ = logged
    colours = _style(path, f"{P}/tracking/deg/trials", "SeriesLines:colors")
    widths = _style(path, f"{P}/tracking/deg/trials", "SeriesLines:widths")
    assert len(set(colours)) == 4  # reference, trials 1, 2, 3
    assert widths[0] > max(widths[1:]), "the reference is a wide band under the trials"
    assert colours[0] & 0xFF < 255, "… and translucent"


def test_time_axes_span_each_run_s_own_horizon(logged):
    """Every trial plot's x axis is its run's horizon (the drone's is shorter than the
    arm's here), not the longest run's: a plot has no x range of its own, so it fits its
    data, and the data of the entities it shows spans its run's horizon alone."""
    path, run, _, drone = logged
    views, _, _ = _blueprint(path)
    entities = rrlog.recording_contents(path)["entities"]
    horizons = set()
    for r in (run, drone):
        prefix = rrlog.entity_prefix(r.task, r.controller)
        plots = [v for v in views.values() if v.get("class") == "TimeSeries" and v["origin"] == prefix]
        assert plots
        horizon_ns = round(r.t.shape[0] * r.dt * 1e9)
        step_ns = round(rrlog.series_stride(r.t.shape[0], r.dt) * r.dt * 1e9)
        horizons.add(horizon_ns)
        for v in plots:
            assert "time_range" not in v, f"{v['name']}: an x range of its own"
            times = [
                t
                for e in _resolve(v, entities)
                for c in _chunks(path, e)
                if not c.is_static
                for t in c.to_record_batch().column("sim_time").cast("int64").to_pylist()
            ]
            assert times, v["name"]
            assert min(times) == 0 and horizon_ns - step_ns <= max(times) < horizon_ns, v["name"]
    assert len(horizons) == 2, "the two runs' horizons differ: a test that can tell them apart"


def test_runs_are_grouped_by_plant_then_task(logged):
    path, run, _, drone = logged
    _, containers, _ = _blueprint(path)
    names = {c.get("ContainerBlueprint:display_name") for c in containers.values()}
    assert {"srv02_rigid/sine · adaptive", "qdrone/xyz · ilc"} <= names
    tabs = [c for c in containers.values() if c.get("ContainerBlueprint:container_kind") == 1]
    assert len(tabs) == 1, "two plants, one run each: one strip of tabs"


def test_camera_frames_every_pose_of_the_scene(logged):
    _, _, env, _ = logged
    scene = env.scene()
    eye, target = (np.array(v) for v in rrlog.camera(scene))
    assert len(rr.chunk.RrdReader(str(logged[0])).recordings()) == 1
    g = scene.geometry
    for poses in scene.trials.values():
        for j in range(len(g.geom_names)):
            centre, _ = rrlog._geom_world(g, poses, j, g.geom_aabb[j, :3])
            # Every geom within the eye's 60° cone around the target.
            to_geom = centre - eye
            axis = (target - eye) / np.linalg.norm(target - eye)
            cos = to_geom @ axis / np.linalg.norm(to_geom, axis=1)
            assert np.all(cos > np.cos(np.radians(30))), g.geom_names[j]


def test_recording_blueprint_is_rebuilt_from_the_file_with_a_tab_active(logged):
    path, run, _, drone = logged
    views = rrlog.recording_views(path)
    assert [v.title for v in views] == ["srv02_rigid/sine · adaptive", "qdrone/xyz · ilc"]
    assert views[0].shown == (1, 2, 3) and views[0].eye is not None
    assert views[1].outputs == ("m", "deg") and views[1].inputs == ("N",)
    rrlog.recording_blueprint(path, active="qdrone/xyz · ilc")
    with pytest.raises(KeyError, match="no tab 'nope'"):
        rrlog.recording_blueprint(path, active="nope")


def test_scene_recorder_samples_chosen_trials_from_the_reset_state(logged):
    _, run, env, _ = logged
    assert sorted(env.scene().trials) == [1, 2, 3]
    poses = env.poses(1)
    assert poses.t[0] == 0.0 and np.all(np.diff(poses.t) > 0)
    assert poses.xpos.shape == (poses.t.shape[0], len(env.geometry.bodies), 3)
    assert np.allclose(np.linalg.norm(poses.xquat, axis=-1), 1.0)
    assert env.control_timestep() == run.dt  # every other attribute is the env's
    bar = env.geometry.body_names.index("bar")
    assert bar in env.geometry.bodies


def test_scene_round_trips_through_npz(logged, tmp_path):
    _, _, env, _ = logged
    scene = env.scene()
    loaded = rrlog.Scene.load(scene.save(tmp_path / "scene.npz"))
    assert loaded.geometry.geom_names == scene.geometry.geom_names
    np.testing.assert_allclose(loaded.trials[3].xpos, scene.trials[3].xpos, atol=1e-6)


def _scene_colours(path, entity):
    """The colours (RGBA as one int each) of a Boxes3D entity's static style."""
    return [
        v
        for c in _chunks(path, entity)
        if c.is_static and "Boxes3D:colors" in c.to_record_batch().schema.names
        for v in c.to_record_batch().column("Boxes3D:colors").to_pylist()[-1]
    ]


def test_run_rrd_writes_the_finished_run_with_earlier_trials_ghosted(tmp_path, capsys):
    """A file appears only when the run ends, so it holds the run as a bench logs it."""
    rrd = tmp_path / "live.rrd"
    args = ["run", TASK, "-c", "pd", "-k", "4", "--set", "horizon_steps=200", "--out", str(tmp_path)]
    assert main([*args, "--rrd", str(rrd)]) == 0
    assert f"recording {rrd}" in capsys.readouterr().out
    p = "/srv02_rigid/sine/pd"
    assert not list(tmp_path.glob(".*.tmp"))
    rows = [c for c in _chunks(rrd, f"{p}/metrics") if not c.is_static]
    assert sum(c.num_rows for c in rows) == 4, "every trial's metrics"
    names = _static_names(rrd)
    assert names[f"{p}/tracking/deg/trials"] == ["reference", "trial 1", "trial 2", "trial 4"]
    ghost = round(255 * rrlog.GHOST_ALPHA)
    alphas = [int(v) & 0xFF for v in _scene_colours(rrd, f"{p}/scene/trials")]
    n = len(alphas) // 3  # trials 1, 2, 4 side by side
    assert set(alphas[: 2 * n]) == {ghost} and ghost not in alphas[2 * n :]
    views, _, _ = _blueprint(rrd)
    scene = [v for v in views.values() if v.get("class") == "3D"]
    assert scene[0]["query"] == ["+ $origin/world/**", "+ $origin/trials/**"]


def test_a_viewer_gets_every_trial_as_it_ends_and_earlier_ones_ghosted(tmp_path):
    spec = ilc_mj.load_task(TASK, horizon_steps=200)
    live = rrlog.LiveRun(spec, "pd", path=tmp_path / "live.rrd", per_trial=True)
    run = run_controller(spec, "pd", 4, on_trial=live.on_trial, env=live.env)
    rrd = live.close(run)
    contents = rrlog.recording_contents(rrd)
    p = "/srv02_rigid/sine/pd"
    for trial in (1, 2, 3, 4):
        assert f"{p}/error/deg/trial_{trial:03d}" in contents["entities"]
        assert f"{p}/scene/trial_{trial:03d}/boxes" in contents["entities"]
    ghost = round(255 * rrlog.GHOST_ALPHA)
    alpha = {
        t: {int(v) & 0xFF for v in _scene_colours(rrd, f"{p}/scene/trial_{t:03d}/boxes")} for t in (1, 2, 4)
    }
    assert alpha[1] == alpha[2] == {ghost} and ghost not in alpha[4]
    views, _, _ = _blueprint(rrd)
    scene = [v for v in views.values() if v.get("class") == "3D"]
    assert scene[0]["query"] == ["+ $origin/world/**", *(f"+ $origin/trial_{i:03d}/**" for i in (1, 2, 4))]
    assert _static_names(rrd)[f"{p}/tracking/deg/trial_004"] == ["trial 4"]


def test_scene_poses_of_a_rollout_trial_are_those_of_the_per_step_loop():
    """The fast path keeps a watched feed-forward trial in its rollout (after_rollout):
    the poses are bitwise those the per-step loop samples (after_step)."""
    spec = ilc_mj.load_task(TASK, horizon_steps=333)

    class Stepping(rrlog.SceneRecorder):
        after_rollout = None  # the fast path then runs the trial in its per-step loop

    scenes = {}
    for kind in (rrlog.SceneRecorder, Stepping):
        env = kind(ilc_mj.make(spec), trials=(1, 3))
        run = run_controller(spec, "pd", 3, env=env)
        scenes[kind] = env.scene()
        # trial 2 is not watched: a rollout either way
        assert run.trial_path == ("fast:rollout" if kind is rrlog.SceneRecorder else "fast:lean+rollout")
    a, b = scenes[rrlog.SceneRecorder], scenes[Stepping]
    assert sorted(a.trials) == sorted(b.trials) == [1, 3]
    for i in a.trials:
        for field in ("t", "xpos", "xquat"):
            np.testing.assert_array_equal(getattr(a.trials[i], field), getattr(b.trials[i], field))


def test_sink_flags_are_exclusive(capsys):
    with pytest.raises(SystemExit):
        main(["run", TASK, "-c", "pd", "--rrd", "a.rrd", "--spawn"])
    assert "not allowed with" in capsys.readouterr().err


def _tab_tree(c):
    """(name, active tab, children) of a blueprint container, Tabs recursed."""
    kids = [_tab_tree(x) for x in c.contents] if isinstance(c, rr.blueprint.Tabs) else []
    return (c.name, c.active_tab if isinstance(c, rr.blueprint.Tabs) else None, kids)


def test_tabs_group_a_task_s_controllers_and_name_what_the_strip_does_not_say():
    def view(task, ctrl, order):
        return rrlog.RunView(task, ctrl, 8.0, (1, 2, 3), ("deg",), ("V",), order=order)

    views = [
        view("srv02_rigid/sine", "pd", 0),
        view("srv02_rigid/sine", "p", 1),
        view("srv02_flex/sine", "pd", 2),
        view("qdrone/x", "ilc", 3),
        view("qdrone/y", "ilc", 4),
    ]
    tree = _tab_tree(rrlog.blueprint_of(views, active="qdrone/y · ilc").root_container)
    assert tree == (
        None,
        2,
        [
            ("srv02_rigid/sine", 0, [("pd", None, []), ("p", None, [])]),
            ("srv02_flex/sine · pd", None, []),
            ("qdrone", 1, [("x · ilc", None, []), ("y · ilc", None, [])]),
        ],
    )
    first = _tab_tree(rrlog.blueprint_of(views).root_container)
    assert first[1] == 0 and first[2][0][1] == 0


# --- the overview: a tab per task --------------------------------------------------------------


@pytest.fixture(scope="module")
def overview(logged, tmp_path_factory):
    """An overview of two tasks: the rigid arm's sine with adaptive (the ``logged`` run), pd
    (its own tolerance) and a copy of pd that ended diverging (``p``), and the drone run
    (no scene); (path, runs, the arm's scene geometry)."""
    _, run, env, drone = logged
    spec = ilc_mj.load_task(TASK, horizon_steps=rrlog.MIN_SAMPLES)
    penv = rrlog.SceneRecorder(ilc_mj.make(spec), trials=rrlog.scene_trials(3))
    pd = run_controller(spec, "pd", 3, env=penv)
    p = dataclasses.replace(pd, controller="p", status="diverging")
    runs = [(pd, penv.scene()), (run, env.scene()), (p, penv.scene()), (drone, None)]
    path = tmp_path_factory.mktemp("overview") / "recording.rrd"
    names = ["srv02_rigid/sine/pd", "srv02_rigid/sine/adaptive", "srv02_rigid/sine/p", "qdrone/xyz/ilc"]
    rrlog.write_overview(path, runs, "test", directory="results/x", names=names)
    return path, [r for r, _ in runs], penv.geometry


def _task_views(path, task):
    views, _, _ = _blueprint(path)
    prefix = rrlog.task_prefix(task)
    return [v for v in views.values() if v.get("origin", "").startswith(prefix + "/")]


def test_overview_has_one_tab_per_task_grouped_by_plant(overview):
    path, runs, _ = overview
    _, containers, panel = _blueprint(path)
    assert panel["TimePanelBlueprint:timeline"] == "sim_time"
    tabs = [c for c in containers.values() if c.get("ContainerBlueprint:container_kind") == 1]
    assert len(tabs) == 1, "two plants, one task each: one strip of tabs"
    grids = {c.get("ContainerBlueprint:display_name") for c in containers.values() if c is not tabs[0]}
    assert grids == {"srv02_rigid/sine", "qdrone/xyz"}, "one container per task: its grid"
    assert [v.task for v in rrlog.recording_views(path)] == ["srv02_rigid/sine", "qdrone/xyz"]
    assert rrlog.recording_views(path)[0].controllers == ("pd", "adaptive", "p")
    rrlog.recording_blueprint(path, active="qdrone/xyz")
    with pytest.raises(KeyError, match="no tab 'qdrone/xyz · ilc'"):
        rrlog.recording_blueprint(path, active="qdrone/xyz · ilc")
    tree = _tab_tree(
        rrlog.overview_blueprint(rrlog.recording_views(path), active="qdrone/xyz").root_container
    )
    assert tree == (None, 1, [("srv02_rigid/sine", None, []), ("qdrone/xyz", None, [])])


def test_every_run_has_its_convergence_line_in_its_task_s_view_on_open(overview):
    """Each run's max |e| per iteration (the largest over the unit's channels) is a line of
    static data in its task's convergence view, in its controller's colour, on a log
    scale: the plot's y is one affine function of log10 max |e| for every run."""
    path, runs, _ = overview
    entities = rrlog.recording_contents(path)["entities"]
    static = {c.entity_path for c in _chunks(path) if c.is_static}
    for task, task_runs, unit in (("srv02_rigid/sine", runs[:3], "deg"), ("qdrone/xyz", runs[3:], "m")):
        conv = [v for v in _task_views(path, task) if v["origin"].endswith(f"/convergence/{unit}")]
        assert len(conv) == 1 and conv[0]["class"] == "2D", task
        shown = _resolve(conv[0], entities)
        assert shown and set(shown) <= static, "convergence data must not depend on a timeline"
        plot = _chunks(path, shown[0])
        assert len(plot) == 1, "lines, dots and labels: one static chunk"
        batch = plot[0].to_record_batch()
        strips = batch.column("LineStrips2D:strips").to_pylist()[-1]
        colours = batch.column("LineStrips2D:colors").to_pylist()[-1]
        labels = batch.column("Points2D:labels").to_pylist()[-1]
        logs, ys = [], []
        for rank, r in enumerate(task_runs):
            colour = rrlog._rgba(rrlog.controller_colour(rank))
            packed = int.from_bytes(bytes(colour), "big")
            lines = [
                s for s, c in zip(strips, colours, strict=True) if len(s) == r.iterations and c == packed
            ]
            assert len(lines) == 1, (task, r.controller)
            chans = [c for c, u in enumerate(r.display_units()) if u == unit]
            values = np.max(r.max_error[:, chans] * r.display_scale()[chans], axis=1)
            logs += list(np.log10(values))
            ys += [p[1] for p in lines[0]]
            assert r.controller in labels
        slope, offset = np.polyfit(logs, ys, 1)
        assert slope < 0, "larger errors higher up (2D y runs down)"
        np.testing.assert_allclose(np.array(ys), slope * np.array(logs) + offset, atol=1e-3)
        assert any(t.startswith("tol. ") for t in labels)


def test_overview_series_names_are_unique_per_view_and_name_the_controllers(overview):
    path, runs, _ = overview
    entities = rrlog.recording_contents(path)["entities"]
    names = _static_names(path)
    plots = [v for task in ("srv02_rigid/sine", "qdrone/xyz") for v in _task_views(path, task)]
    plots = [v for v in plots if v["class"] == "TimeSeries"]
    assert len(plots) == 3 + 5  # tracking, error, input per unit: (deg, V) and (m, deg, N)
    for v in plots:
        shown = [n for e in _resolve(v, entities) for n in names.get(e, [])]
        assert shown and len(shown) == len(set(shown)), (v["name"], shown)
    by_name = {
        (v["origin"].split("/")[1], v["name"]): [n for e in _resolve(v, entities) for n in names[e]]
        for v in plots
    }
    assert by_name[("srv02_rigid", "tracking y_d, y, last trial [deg]")] == [
        "pd",
        "adaptive",
        "p",
        "reference",
    ]
    error = by_name[("srv02_rigid", "error e = y_d − y, last trial [deg]")]
    assert error[:3] == ["pd", "adaptive", "p"]
    assert error[3:] == [
        "+tolerance 0.6 deg",
        "−tolerance 0.6 deg",
        "+tolerance 0.35 deg",
        "−tolerance 0.35 deg",
    ]
    assert {"x reference", "x ilc", "z ilc"} <= set(by_name[("qdrone", "tracking y_d, y, last trial [m]")])
    for kind in ("tracking", "error", "input"):
        for e in [e for e in entities if f"/{kind}/" in e]:
            assert len(_chunks(path, e)) == 1, f"{e}: values and style in one chunk"


def test_overview_plots_each_controller_s_last_trial_and_hides_a_diverging_one(overview):
    path, runs, _ = overview
    pd, adaptive, p, _ = runs
    chunk = _chunks(path, "/srv02_rigid/sine/error/deg")[0]
    values = np.array(chunk.to_record_batch().column("Scalars:scalars").to_pylist())
    stride = rrlog.series_stride(pd.t.shape[0], pd.dt)
    np.testing.assert_allclose(values[:, 0], np.degrees(pd.e[-1, ::stride, 0]))
    np.testing.assert_allclose(values[:, 1], np.degrees(adaptive.e[-1, ::stride, 0]))
    visible = _style(path, "/srv02_rigid/sine/error/deg", "SeriesLines:visible_series")
    assert visible == [True, True, False, True, True, True, True], "p (diverging) hidden"
    colours = _style(path, "/srv02_rigid/sine/tracking/deg", "SeriesLines:colors")
    assert len(set(colours)) == 4, "reference and each controller its own colour"
    reference = np.array(
        _chunks(path, "/srv02_rigid/sine/tracking/deg")[0]
        .to_record_batch()
        .column("Scalars:scalars")
        .to_pylist()
    )[:, -1]
    assert np.isnan(reference).any() and np.isfinite(reference[[0, -1]]).all(), "dashed: gaps, ends drawn"


def test_overview_time_axes_span_each_task_s_horizon(overview):
    path, runs, _ = overview
    entities = rrlog.recording_contents(path)["entities"]
    horizons = set()
    for task, r in (("srv02_rigid/sine", runs[0]), ("qdrone/xyz", runs[3])):
        horizon_ns = round(r.t.shape[0] * r.dt * 1e9)
        step_ns = round(rrlog.series_stride(r.t.shape[0], r.dt) * r.dt * 1e9)
        horizons.add(horizon_ns)
        plots = [v for v in _task_views(path, task) if v["class"] == "TimeSeries"]
        for v in plots:
            assert "time_range" not in v, f"{v['name']}: an x range of its own"
            times = [
                t
                for e in _resolve(v, entities)
                for c in _chunks(path, e)
                if not c.is_static
                for t in c.to_record_batch().column("sim_time").cast("int64").to_pylist()
            ]
            assert min(times) == 0 and horizon_ns - step_ns <= max(times) < horizon_ns, v["name"]
    assert len(horizons) == 2


def test_overview_scene_shows_each_controller_s_last_trial_in_its_colour(overview):
    """One chunk: every frame's poses, the style (sizes, colours, tip paths) in its first
    row; each controller's bodies in its colour (the best opaque), the world's after them
    in their own."""
    path, runs, g = overview
    chunks = _chunks(path, "/srv02_rigid/sine/scene/trials")
    assert len(chunks) == 1 and not chunks[0].is_static
    assert not _chunks(path, "/srv02_rigid/sine/scene/world"), "the world geoms are in the one entity"
    colours = [int(v) for v in _style(path, "/srv02_rigid/sine/scene/trials", "Boxes3D:colors")]
    moving = len(rrlog._moving_geoms(g)["boxes"])
    world = [j for j in np.flatnonzero(g.geom_body == 0) if rrlog._kind(g.geom_type[j]) == "boxes"]
    assert len(colours) == 3 * moving + len(world)  # pd, adaptive, p side by side, then the world
    rgb = [{c >> 8 for c in colours[i * moving : (i + 1) * moving]} for i in range(3)]
    assert rgb == [{int.from_bytes(bytes(rrlog.controller_colour(i)), "big")} for i in range(3)]
    alpha = [{c & 0xFF for c in colours[i * moving : (i + 1) * moving]} for i in range(3)]
    best = 1 if rrlog._score(runs[1]) < rrlog._score(runs[0]) else 0
    assert alpha[best] == {255}
    assert all(alpha[i] == {round(255 * rrlog.OVERVIEW_ALPHA)} for i in (0, 1, 2) if i != best)
    frames = chunks[0].num_rows
    assert _style(path, "/srv02_rigid/sine/scene/trials", "LineStrips3D:strips") is not None
    batch = chunks[0].to_record_batch()
    centers = [c for c in batch.column("Boxes3D:centers").to_pylist() if c is not None]
    assert len(centers) == frames and all(len(c) == len(colours) for c in centers)
    views = rrlog.recording_views(path)
    assert views[0].scene == ("pd", "adaptive", "p") and views[0].eye is not None
    assert views[1].scene == () and not [v for v in _task_views(path, "qdrone/xyz") if v["class"] == "3D"]


def test_overview_summary_tables_the_controllers_and_names_the_run_command(overview):
    path, runs, _ = overview
    chunk = _chunks(path, "/srv02_rigid/sine/info")[0]
    text = chunk.to_record_batch().column("TextDocument:text").to_pylist()[-1][0]
    for r in runs[:3]:
        assert f"| {r.controller} | {r.status} |" in text
    pd = runs[0]
    assert f"{np.degrees(pd.max_error[0, 0]):.4g} deg" in text
    assert "ilc-mj report results/x --run-recordings --run srv02_rigid/sine/pd" in text
    assert "p (diverging)" in text


def test_report_run_recordings_writes_a_run_s_own_recording(tmp_path, capsys):
    out = tmp_path / "cmp"
    args = ["compare", TASK, "--controllers", "qpd,pd,adaptive", "-k", "2", "--set", "horizon_steps=200"]
    assert main([*args, "--out", str(out), "--jobs", "1"]) == 0, capsys.readouterr().err
    overview = rrlog.recording_views(out / "recording.rrd")
    assert [type(v) for v in overview] == [rrlog.TaskView]
    # in the report's order: Table 3.2's laws before the variants, whatever the order asked
    assert overview[0].controllers == ("pd", "adaptive", "qpd")
    capsys.readouterr()
    assert main(["report", str(out), "--run-recordings", "--run", f"{TASK}/pd"]) == 0
    rrd = out / "recordings" / "srv02_rigid_sine__pd.rrd"
    assert capsys.readouterr().out.strip() == f"recording {rrd}"
    views = rrlog.recording_views(rrd)
    assert [v.title for v in views] == ["srv02_rigid/sine · pd"] and views[0].shown == (1, 2)
    assert _static_names(rrd)["/srv02_rigid/sine/pd/tracking/deg/trials"] == [
        "reference",
        "trial 1",
        "trial 2",
    ]
    assert main(["report", str(out), "--run-recordings", "--run", f"{TASK}/nope"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"{TASK}/pd" in err and f"{TASK}/adaptive" in err, err
