"""What a user would hit: one test per defect that once slipped past the suite (issue 14,
item 15), each on the path a user takes, on short horizons (seconds in all).

* the reference observed one sample late (y_d(t_{k+1}) shown at t_k);
* the policy no longer clipping its action to the actuator range;
* RMS without the square root;
* the report's expect cell "yes" for a run that did not converge (or did not complete);
* ``--resume`` treating any saved run JSON as finished, whatever its status;
* rerun metrics logged one iteration off;
* unknown keys in a ``[[disturbances]]`` table accepted.

(A task's reference changed in its TOML is caught by tests/test_thesis_tasks.py, which
checks every thesis task against the thesis' equations.)
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import rerun as rr

import ilc_mj
from ilc_mj.bench import execute, layout, plan, report, rrlog
from ilc_mj.errors import ConfigError
from ilc_mj.run import metrics
from ilc_mj.run.results import Run
from ilc_mj.run.runner import run_controller

RIGID = "srv02_rigid/sine"
STEPS = 40  # 80 ms: enough samples to see a shift, a clip or a square root


@pytest.fixture(scope="module")
def rigid():
    return ilc_mj.load_task(RIGID, horizon_steps=STEPS)


# --- the reference at t_k -------------------------------------------------------------------


def _y_d(t):
    """Thesis §3.3's rigid-arm reference θ_d = sin(πt/4 + π/2) − 1 (rad)."""
    return np.sin(np.pi * np.asarray(t) / 4 + np.pi / 2) - 1


def test_the_observation_at_t_k_holds_the_reference_at_t_k(rigid):
    """The policy sees y_d(t_k), ẏ_d(t_k) with the output at t_k: not the next sample's."""
    env = ilc_mj.make(rigid)
    step = env.reset()
    ref = rigid.reference["servo_angle"]
    for k in range(6):
        obs = step.observation
        t = float(obs["time"][0])
        assert t == pytest.approx(k * rigid.control_timestep, abs=1e-12)
        assert float(obs["reference"][0]) == pytest.approx(_y_d(t), abs=1e-12)
        assert float(obs["reference_rate"][0]) == pytest.approx(float(ref.evaluate(t, 1)), abs=1e-12)
        assert float(obs["error"][0]) == pytest.approx(_y_d(t) - float(obs["output"][0]), abs=1e-12)
        step = env.step(np.zeros(1))


@pytest.mark.parametrize("path", ["dm_control", "fast"])
def test_a_run_records_the_reference_at_its_sample_times(rigid, path):
    """A run's t is k·Δ and its y_d is θ_d(k·Δ), on either trial path."""
    run = run_controller(rigid, "adaptive", 1, path=path)
    np.testing.assert_allclose(run.t, np.arange(STEPS) * rigid.control_timestep, rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.y_d[0, :, 0], _y_d(run.t), rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.e, run.y_d - run.y, rtol=0, atol=0)


# --- the actuator range ---------------------------------------------------------------------


@pytest.mark.parametrize("path", ["dm_control", "fast"])
@pytest.mark.parametrize(
    "controller, gains",
    [("p", {"p": 1e7}), ("adaptive", {"gain_l": 1e7})],  # feed-forward (rollout) and feedback (lean loop)
    ids=["feed-forward", "feedback"],
)
def test_the_policy_clips_its_action_to_the_actuator_range(controller, gains, path):
    """A law asking for more than the servo's ±10 V gets ±10 V: the recorded input reaches
    the limit and never passes it."""
    sets = {f"controllers.{controller}.{k}": v for k, v in gains.items()}
    spec = ilc_mj.load_task(RIGID, horizon_steps=STEPS, **sets)
    env = ilc_mj.make(spec)
    lo, hi = env.action_spec().minimum, env.action_spec().maximum
    run = run_controller(spec, controller, 2, env=env, path=path)
    assert np.all(run.u >= lo) and np.all(run.u <= hi)
    assert float(np.max(np.abs(run.u))) == pytest.approx(max(abs(float(lo[0])), float(hi[0])))


# --- RMS ------------------------------------------------------------------------------------


def test_rms_is_the_root_of_the_mean_square():
    x = np.array([[[3.0], [-3.0], [3.0], [-3.0]], [[0.5], [0.5], [0.5], [0.5]]])  # (trial, time, 1)
    np.testing.assert_allclose(metrics.rms(x), [[3.0], [0.5]])
    e = np.array([[[1.0, 2.0], [3.0, 4.0]]])
    np.testing.assert_allclose(metrics.rms(e), [[math.sqrt(5.0), math.sqrt(10.0)]])


def test_a_run_s_rms_error_is_in_the_error_s_unit(rigid):
    """RMS e of a run is √(mean e²) per trial: below max |e| and of its unit (not its square)."""
    run = run_controller(rigid, "adaptive", 2)
    expected = np.sqrt(np.mean(run.e**2, axis=1))
    np.testing.assert_allclose(run.rms_error, expected, rtol=1e-12)
    assert np.all(run.rms_error <= run.max_error)


# --- the report's expect cell ---------------------------------------------------------------


def _run(max_errors, status="complete", tolerance=0.01):
    """A run of len(max_errors) trials whose max |e| per trial are those given."""
    n = 5
    e = np.array([[[m], [0.0], [-m / 2], [0.0], [m / 3]] for m in max_errors])
    k = len(max_errors)
    return Run(
        task="srv02_rigid/sine",
        controller="pd",
        law="pd",
        dt=0.002,
        outputs=("servo_angle",),
        actuators=("servo_voltage",),
        angular=(True,),
        tolerance=tolerance,
        t=np.arange(n) * 0.002,
        y_d=np.zeros((k, n, 1)),
        y=-e,
        e=e,
        u=np.zeros((k, n, 1)),
        status=status,
    )


def _expect_cell(run, status="complete", within=3):
    entry = {
        "task": run.task,
        "controller": run.controller,
        "law": run.law,
        "status": status,
        "message": "",
        "expect": {"converged_within": within},
        "thesis": {},
    }
    header, rows = report.table_rows([(entry, run)])
    return rows[0][header.index("expect")]


def test_the_expect_cell_says_yes_only_for_a_run_that_converged_in_time():
    assert _expect_cell(_run([0.1, 0.005, 0.004, 0.003])).startswith("yes")  # converged at 2 ≤ 3
    assert _expect_cell(_run([0.1, 0.05, 0.03, 0.02])).startswith("**no**")  # never within 0.01
    assert _expect_cell(_run([0.1, 0.05, 0.03, 0.005])).startswith("**no**")  # converged at 4 > 3
    assert _expect_cell(_run([0.1, 0.005, 0.02, 0.005])).startswith("**no**")  # left the band at 3


@pytest.mark.parametrize("status", ["diverged", "diverging", "interrupted"])
def test_the_expect_cell_follows_the_run_s_status(status):
    """A run that did not complete never reads "yes", even if its finished trials were
    within the tolerance."""
    run = _run([0.1, 0.005, 0.004], status=status)
    assert not _expect_cell(run, status=status).startswith("yes")


# --- --resume -------------------------------------------------------------------------------


def test_resume_redoes_a_saved_run_that_did_not_finish(tmp_path):
    """A run saved as interrupted is not finished: --resume runs it again; a complete one
    is kept."""
    job = plan.make_job(RIGID, "pd", 2, {"horizon_steps": STEPS})
    execute.execute([job], tmp_path, workers=1, figures=False)
    saved = tmp_path / layout.RUNS / f"{job.stem}.json"
    assert json.loads(saved.read_text())["status"] == "complete"
    assert layout.run_finished(tmp_path, job.stem) is not None

    pending: list = []
    execute.execute(
        [job], tmp_path, workers=1, figures=False, resume=True, on_start=lambda j, *_: pending.extend(j)
    )
    assert pending == [], "a complete run is kept"

    for status in ("interrupted", "incomplete", "failed"):
        data = json.loads(saved.read_text())
        data["status"] = status
        saved.write_text(json.dumps(data))
        assert layout.run_finished(tmp_path, job.stem) is None, status
        pending.clear()
        execute.execute(
            [job], tmp_path, workers=1, figures=False, resume=True, on_start=lambda j, *_: pending.extend(j)
        )
        assert [j.stem for j in pending] == [job.stem], f"a run saved {status} is redone"
        assert json.loads(saved.read_text())["status"] == "complete"


# --- rerun metrics on the iteration timeline ------------------------------------------------


def _metric_rows(path, entity):
    """(iteration, first scalar) of every non-static metrics row of ``entity`` in an .rrd."""
    out = []
    for chunk in rr.chunk.RrdReader(str(path)).store().stream().to_chunks():
        if chunk.entity_path == entity and not chunk.is_static:
            batch = chunk.to_record_batch()
            values = np.array(batch.column("Scalars:scalars").to_pylist())
            out += list(zip(batch.column("iteration").to_pylist(), values[:, 0], strict=True))
    return sorted(out)


def test_rerun_metrics_of_trial_k_are_logged_at_iteration_k(rigid, tmp_path):
    """Iteration k's row holds trial k's max |e|, in a bench's recording (the whole run at
    once) and in a live one (trial by trial)."""
    entity = f"/{RIGID}/adaptive/metrics"
    env = rrlog.SceneRecorder(ilc_mj.make(rigid), trials=rrlog.scene_trials(3))
    run = run_controller(rigid, "adaptive", 3, env=env)
    rrlog.write_recording(tmp_path / "bench.rrd", [(run, env.scene())], "test")
    expected = [(k + 1, pytest.approx(math.degrees(m))) for k, m in enumerate(run.max_error[:, 0])]
    assert _metric_rows(tmp_path / "bench.rrd", entity) == expected

    live = rrlog.LiveRun(rigid, "adaptive", path=tmp_path / "live.rrd", per_trial=True)
    run = run_controller(rigid, "adaptive", 3, on_trial=live.on_trial, env=live.env)
    rrd = live.close(run)
    expected = [(k + 1, pytest.approx(math.degrees(m))) for k, m in enumerate(run.max_error[:, 0])]
    assert _metric_rows(rrd, entity) == expected


# --- [[disturbances]] keys ------------------------------------------------------------------


@pytest.mark.parametrize(
    "table, key",
    [
        ({"type": "payload", "body": "qdrone", "mass": 0.1, "masss": 0.2}, "masss"),
        ({"type": "force", "body": "qdrone", "x": 0.1, "amplitude": 1.0}, "amplitude"),
        ({"type": "payload", "body": "qdrone", "mass": 0.1, "enabled": False, "oops": 1}, "oops"),
    ],
)
def test_an_unknown_key_in_a_disturbance_is_an_error_naming_it(table, key):
    with pytest.raises(ConfigError, match=rf"disturbances\[0\]\.{key}: unknown key"):
        ilc_mj.load_task("qdrone/x", disturbances=[table])


def test_an_unknown_key_in_a_task_file_s_disturbance_names_the_file(tmp_path):
    path = tmp_path / "wind.toml"
    path.write_text(
        'plant = "qdrone"\nhorizon_steps = 10\ntolerance = 0.05\n'
        '[[disturbances]]\ntype = "force"\nbody = "qdrone"\nx = 0.1\nstrength = 2.0\n'
    )
    with pytest.raises(ConfigError, match=r"wind\.toml: disturbances\[0\]\.strength: unknown key"):
        ilc_mj.load_task(path)
