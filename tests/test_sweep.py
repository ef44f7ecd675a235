"""Batched runs (ilc_mj.run.batch) and sweeps (ilc_mj.bench.sweep, ``ilc-mj sweep``)."""

import json
import sys

import mujoco
import numpy as np
import pytest

import ilc_mj
from ilc_mj.bench import report
from ilc_mj.bench import sweep as sw
from ilc_mj.bench.layout import RUNS, SUMMARY, read_summary
from ilc_mj.cli import main
from ilc_mj.config import load_task
from ilc_mj.errors import ConfigError, IlcError
from ilc_mj.plants import plant_module
from ilc_mj.run.batch import LockstepRollout, Member, feedforward, run_batch
from ilc_mj.run.runner import run_controller

TASK = "srv02_rigid/sine"
HORIZON = 300  # control steps per trial: short; the second and third trials run on what was learned
TRIALS = 3
SETS = {"horizon_steps": HORIZON}


def short(**overrides):
    return load_task(TASK, horizon_steps=HORIZON, **overrides)


def assert_same_run(a, b):
    """Bitwise: every array, the status and the message."""
    assert (a.status, a.message, a.trial_path, a.iterations) == (
        b.status,
        b.message,
        b.trial_path,
        b.iterations,
    )
    for key in ("t", "y_d", "y", "e", "u"):
        assert np.array_equal(getattr(a, key), getattr(b, key)), key
    assert a.signals.keys() == b.signals.keys()
    for key in a.signals:
        assert np.array_equal(a.signals[key], b.signals[key]), key


# --- parsing and plans -------------------------------------------------------------------


def test_grid_items_parse_ranges_and_lists():
    assert sw.parse_grid(["gamma=0.2:1.2:6", "r=-0.1,0"]) == [
        ("gamma", np.linspace(0.2, 1.2, 6).tolist()),
        ("r", [-0.1, 0.0]),
    ]


@pytest.mark.parametrize(
    "item, words",
    [("gamma", "expected NAME"), ("gamma=0:1", "START:STOP:COUNT"), ("gamma=0:1:x", "not an integer"),
     ("gamma=a,1", "not a number"), ("gamma=0:1:1", "need ≥ 2")],
)  # fmt: skip
def test_bad_grid_items_are_one_line_errors(item, words):
    with pytest.raises(ConfigError, match=words) as err:
        sw.parse_grid([item])
    assert "\n" not in str(err.value) and "--grid" in str(err.value)


def test_perturb_items_parse_percent_and_fraction():
    assert sw.parse_perturb(["mass=10%", "gain=0.2"]) == [("mass", 0.1), ("gain", 0.2)]
    for bad in ("mass=0%", "mass=100%", "mass", "mass=x%"):
        with pytest.raises(ConfigError, match="--perturb"):
            sw.parse_perturb([bad])


def test_grid_plan_is_the_product_in_order_with_typed_validated_gains():
    sweep = sw.Sweep(TASK, "pd", sets=SETS, grid=(("gamma", (0.4, 0.8)), ("r", (-0.3, -0.1, 0.0))))
    points = sw.plan_points(sweep)
    assert [p.gains for p in points[:4]] == [
        {"gamma": 0.4, "r": -0.3},
        {"gamma": 0.4, "r": -0.1},
        {"gamma": 0.4, "r": 0.0},
        {"gamma": 0.8, "r": -0.3},
    ]
    assert [p.stem for p in points[:2]] == ["srv02_rigid_sine__pd__g0000", "srv02_rigid_sine__pd__g0001"]
    assert sweep.spec(points[3].gains).controllers["pd"].gains.gamma == 0.8
    lead = sw.plan_points(sw.Sweep(TASK, "p", sets=SETS, grid=(("lead", (0.0, 2.0)),)))
    assert [p.gains["lead"] for p in lead] == [0, 2] and isinstance(lead[1].gains["lead"], int)


@pytest.mark.parametrize(
    "grid, words",
    [((("gain_x", (1.0,)),), "no gain 'gain_x' in PDGains"), ((("gamma", (-1.0,)),), "gamma"),
     ((), "either --grid or --perturb")],
)  # fmt: skip
def test_bad_grid_gains_are_config_errors(grid, words):
    with pytest.raises(ConfigError, match=words):
        sw.plan_points(sw.Sweep(TASK, "pd", sets=SETS, grid=grid))


def test_perturb_plan_is_seeded_and_within_the_spread():
    sweep = sw.Sweep(TASK, "pd", sets=SETS, perturb=(("mass", 0.1), ("gain", 0.2)), samples=16, seed=3)
    a, b = sw.plan_points(sweep), sw.plan_points(sweep)
    assert a == b and len(a) == 16
    f = np.array([[p.factors["mass"], p.factors["gain"]] for p in a])
    assert np.all(np.abs(f - 1) <= [0.1, 0.2]) and np.ptp(f[:, 0]) > 0.05
    other = sw.plan_points(
        sw.Sweep(TASK, "pd", sets=SETS, perturb=(("mass", 0.1), ("gain", 0.2)), samples=16)
    )
    assert other != a
    with pytest.raises(ConfigError, match="not a parameter of srv02_rigid"):
        sw.plan_points(sw.Sweep(TASK, "pd", sets=SETS, perturb=(("wind", 0.1),), samples=2))


@pytest.mark.parametrize("plant", sorted(sw.PARAMETERS))
def test_every_parameter_names_parts_of_its_plant_and_scales_them(plant):
    model = plant_module(plant).build_model()
    names = list(sw.PARAMETERS[plant])
    nominal = sw.nominal_values(model, plant, names)
    assert all(v > 0 for v in nominal.values()), nominal
    data = mujoco.MjData(model)
    sw.scale_plant(model, data, plant, {n: 1.5 for n in names})
    scaled = sw.nominal_values(model, plant, names)
    for n in names:
        factor = 1.5 * 1.5 if n == "inertia" and "mass" in names else 1.5  # mass scales inertia too
        assert scaled[n] == pytest.approx(nominal[n] * factor, rel=1e-12), n


def test_a_mass_sample_changes_the_plant_not_the_controllers_model():
    spec = short()
    env = ilc_mj.make(spec)
    bar = mujoco.mj_name2id(env.physics.model.ptr, mujoco.mjtObj.mjOBJ_BODY, "bar")
    before = float(env.physics.model.ptr.body_mass[bar])
    change = sw._PlantChange("srv02_rigid", {"mass": 1.25})
    run = run_controller(spec, "norm_optimal", 1, env=env, plant_change=change)
    assert run.status == "complete"
    assert env.physics.model.ptr.body_mass[bar] == pytest.approx(1.25 * before, rel=1e-15)


# --- batched == alone --------------------------------------------------------------------


def test_feedforward_laws_batch_and_feedback_laws_do_not():
    spec = short()
    assert feedforward(spec, "pd") and feedforward(spec, "p") and feedforward(spec, "norm_optimal")
    assert not feedforward(spec, "adaptive")


def test_a_batch_plays_each_trial_of_every_member_in_one_rollout_call_and_equals_each_run_alone():
    specs = [short(**{"controllers.pd.gamma": g}) for g in (0.5, 0.8, 1.1)]
    mass = sw._PlantChange("srv02_rigid", {"mass": 0.8, "gain": 1.1})
    members = [Member(s, "pd", TRIALS) for s in specs] + [Member(specs[1], "pd", TRIALS, mass)]
    lockstep = LockstepRollout(nthread=2)
    try:
        batched = run_batch(members, lockstep=lockstep)
    finally:
        lockstep.close()
    # lockstep: one rollout call per trial, every member in it
    assert (lockstep.calls, lockstep.rolls) == (TRIALS, TRIALS * len(members))
    for member, run in zip(members, batched, strict=True):
        alone = run_controller(member.spec, "pd", TRIALS, plant_change=member.plant_change)
        assert_same_run(run, alone)
        assert run.trial_path == "fast:rollout"
    assert not np.array_equal(batched[1].y, batched[3].y)  # the plant change took effect


def test_feedback_and_variant_members_in_a_batch_equal_their_runs_alone():
    spec = short()
    members = [Member(spec, c, 2) for c in ("adaptive", "norm_optimal", "qpd")]
    for member, run in zip(members, run_batch(members, threads=2), strict=True):
        assert_same_run(run, run_controller(spec, member.controller, 2))


def test_a_member_mujoco_flags_diverges_as_alone_and_the_others_carry_on():
    def blow_up(env):  # a motor of 1e300 N·m/V: mjWARN_BADQACC at the first nonzero input (trial 2)
        env.physics.model.ptr.actuator_gainprm[0, 0] = 1e300

    spec = short()
    bad, good = run_batch([Member(spec, "pd", TRIALS, blow_up), Member(spec, "pd", TRIALS)], threads=2)
    alone = run_controller(spec, "pd", TRIALS, plant_change=blow_up)
    assert bad.status == "diverged" and "mjWARN_BADQACC" in bad.message
    assert_same_run(bad, alone)
    assert_same_run(good, run_controller(spec, "pd", TRIALS))


def test_a_member_that_fails_is_handed_back_and_does_not_stall_the_batch():
    def broken(env):
        raise ValueError("no such plant")

    spec = short()
    failed, ok = run_batch([Member(spec, "pd", TRIALS, broken), Member(spec, "pd", TRIALS)])
    assert isinstance(failed, ValueError) and ok.status == "complete" and ok.iterations == TRIALS


# --- sweeps on disk --------------------------------------------------------------------------


def _table(directory):
    return sw.table(read_summary(directory))


def test_a_grid_sweep_writes_runs_summary_map_and_report(tmp_path):
    sweep = sw.Sweep(TASK, "pd", iterations=2, sets=SETS, grid=(("gamma", (0.6, 0.9)), ("r", (-0.2, 0.0))))
    out = sw.execute_sweep(sweep, tmp_path, workers=2, batch=3)
    assert out.exit_code == 0 and not out.interrupted
    summary = json.loads((tmp_path / SUMMARY).read_text())
    assert summary["kind"] == "sweep" and summary["status"] == "complete"
    assert [e["status"] for e in summary["jobs"]] == ["complete"] * 4
    run = ilc_mj.Run.load(tmp_path / RUNS / "srv02_rigid_sine__pd__g0003.json")
    assert run.gains["gamma"] == 0.9 and run.gains["r"] == 0.0 and run.iterations == 2
    assert (tmp_path / "figures" / "sweep_map.png").is_file()
    text = report.build(tmp_path).read_text()
    assert "## Sweep" in text and "sweep_map.png" in text
    alone = run_controller(sweep.spec({"gamma": 0.9, "r": 0.0}), "pd", 2)
    assert np.array_equal(run.y, alone.y)


def test_a_sweep_resumes_only_the_points_not_finished(tmp_path):
    sweep = sw.Sweep(TASK, "pd", iterations=2, sets=SETS, perturb=(("mass", 0.2),), samples=4, seed=1)
    sw.execute_sweep(sweep, tmp_path, workers=1, batch=2)
    full = _table(tmp_path)
    # as an interrupted sweep leaves it: two runs not saved, their entries incomplete
    summary = json.loads((tmp_path / SUMMARY).read_text())
    for e in summary["jobs"][1:3]:
        (tmp_path / RUNS / f"{e['stem']}.json").unlink()
        e["status"] = "incomplete"
    (tmp_path / SUMMARY).write_text(json.dumps(summary))
    pending = []
    out = sw.execute_sweep(sweep, tmp_path, workers=1, resume=True, on_start=lambda n, w: pending.append(n))
    assert pending == [2] and out.exit_code == 0
    assert _table(tmp_path) == full
    assert (tmp_path / "figures" / "sweep_histograms.png").is_file()


def test_a_feedback_sweep_in_processes_equals_one_in_this_process(tmp_path):
    sweep = sw.Sweep(TASK, "adaptive", iterations=2, sets=SETS, perturb=(("damping", 0.3),), samples=2)
    sw.execute_sweep(sweep, tmp_path / "one", workers=1)
    sw.execute_sweep(sweep, tmp_path / "two", workers=2)
    assert _table(tmp_path / "one") == _table(tmp_path / "two")


def test_the_cli_sweeps_and_reports_bad_input_in_one_line(tmp_path, capsys):
    out = tmp_path / "s"
    args = [
        "sweep",
        TASK,
        "-c",
        "pd",
        "-k",
        "2",
        "--set",
        f"horizon_steps={HORIZON}",
        "--out",
        str(out),
        "-q",
    ]
    assert main([*args, "--perturb", "mass=10%", "--samples", "2"]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    assert main(["sweep", "--resume", str(out), "-q"]) == 0  # nothing left to do
    for bad, words in (
        (["--grid", "gammma=0:1:2"], "no gain 'gammma'"),
        (["--perturb", "wind=5%"], "not a parameter"),
        (["--grid", "gamma=0.5:1:2", "--perturb", "mass=5%"], "one kind of sweep"),
    ):
        assert main([*args[:-3], "--out", str(tmp_path / "x"), *bad]) == 2
        err = capsys.readouterr().err.strip()
        assert words in err and "\n" not in err


def test_the_ray_backend_without_ray_is_a_one_line_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray: ImportError
    with pytest.raises(IlcError, match=r"pip install 'ilc_mj\[ray\]'"):
        sw.import_ray()


def test_the_ray_backend_gives_the_local_backends_table(tmp_path):
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'ilc_mj[ray]')")
    sweep = sw.Sweep(TASK, "pd", iterations=2, sets=SETS, perturb=(("mass", 0.2), ("gain", 0.1)), samples=4)
    sw.execute_sweep(sweep, tmp_path / "local", workers=2)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        out = sw.execute_sweep(sweep, tmp_path / "ray", backend="ray", batch=2)
    finally:
        ray.shutdown()
    assert out.exit_code == 0
    assert _table(tmp_path / "ray") == _table(tmp_path / "local")
    assert all(r["status"] == "complete" for r in _table(tmp_path / "ray"))


def test_a_point_whose_error_grows_is_finished_saved_and_mapped(tmp_path):
    sweep = sw.Sweep(TASK, "pd", iterations=4, sets=SETS, grid=(("gamma", (0.8, 3.0)),))
    out = sw.execute_sweep(sweep, tmp_path, workers=1)
    statuses = [r["status"] for r in sw.table(out.summary)]
    assert statuses == ["complete", "diverging"] and out.exit_code == 0
    assert (tmp_path / RUNS / "srv02_rigid_sine__pd__g0001.npz").is_file()
    assert "diverging (the error grows): 1" in "\n".join(sw.report_lines(out.summary, tmp_path))


def test_what_on_run_raises_reaches_the_caller_after_every_member_ended():
    ended = []

    def save(i, run):
        ended.append(i)
        if i == 0:
            raise OSError("disk full")

    spec = short()
    with pytest.raises(OSError, match="disk full"):
        run_batch([Member(spec, "pd", 2), Member(spec, "pd", 2)], on_run=save)
    assert sorted(ended) == [0, 1]


def test_members_dealt_to_lockstep_groups_equal_their_runs_alone():
    specs = [short(**{"controllers.pd.gamma": g}) for g in (0.5, 0.8, 1.1)]
    members = [Member(s, "pd", TRIALS) for s in specs]
    for member, run in zip(members, run_batch(members, groups=2), strict=True):
        assert_same_run(run, run_controller(member.spec, "pd", TRIALS))


def test_a_batch_too_large_for_one_call_is_played_in_several(monkeypatch):
    import ilc_mj.run.batch as batch

    spec = short()
    model = ilc_mj.make(spec).physics.model.ptr
    width = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS) + model.nsensordata
    one_roll = 8 * (HORIZON * 2 + 1) * width  # a trial's states and sensors (2 substeps, 1 extra)
    monkeypatch.setattr(batch, "MAX_CALL_BYTES", one_roll)
    lockstep = LockstepRollout()
    runs = run_batch([Member(spec, "pd", 2)] * 3, lockstep=lockstep)
    assert lockstep.calls == 2 * 3 and lockstep.rolls == 2 * 3
    for run in runs:
        assert_same_run(run, run_controller(spec, "pd", 2))
