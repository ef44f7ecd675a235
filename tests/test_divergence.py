"""Divergence: non-finite controls (caught before the dead-zone hides them) and learning
runs whose error grows (status ``diverging``)."""

import dataclasses
import json

import numpy as np
import pytest

import ilc_mj
from ilc_mj.bench import report, score
from ilc_mj.bench.execute import execute
from ilc_mj.bench.plan import plan
from ilc_mj.cli import main
from ilc_mj.config import controller_overrides
from ilc_mj.control.registry import make_policy
from ilc_mj.run import metrics
from ilc_mj.run.results import Run, write_json
from ilc_mj.run.runner import run_controller, run_trials

#: issue 14's case: the adaptive law with a huge φ on the flexible link drives its estimate
#: to NaN in trial 3; the dead-zone maps a NaN control to 0 V, so only the control shows it
NAN_TASK, NAN_CONTROLLER = "srv02_flex/sine", "adaptive_dz"
NAN_SETS = {"horizon_steps": 500, "phi": 1e5}


def _all_finite(run: Run) -> bool:
    arrays = [run.y_d, run.y, run.e, run.u, *run.signals.values()]
    return all(np.all(np.isfinite(a)) for a in arrays)


@pytest.mark.parametrize("path", ["fast", "dm_control"])
def test_a_nan_control_behind_the_dead_zone_diverges_the_run(path):
    spec = ilc_mj.load_task(NAN_TASK, horizon_steps=500, **{f"controllers.{NAN_CONTROLLER}.phi": 1e5})
    run = run_controller(spec, NAN_CONTROLLER, 3, path=path)
    assert run.status == "diverged", (path, run.status, run.message)
    assert run.message.startswith("diverged at trial 3, t = "), run.message
    assert "control [nan] non-finite" in run.message, run.message
    assert run.iterations == 2 and _all_finite(run), path
    assert run.converged_at is None


@pytest.mark.parametrize("controller", ["pd", "adaptive_dz"])  # rollout and lean loop
def test_a_poisoned_control_on_a_dead_zone_task_is_the_same_divergence_on_both_paths(controller):
    results = []
    for path in ("dm_control", "fast"):
        spec = ilc_mj.load_task("srv02_flex/sine", horizon_steps=100)
        env = ilc_mj.make(spec)
        policy = make_policy(spec.controllers[controller], env)
        if controller == "pd":

            def poison(run, policy=policy):  # a NaN feed-forward input from sample 40 of trial 2
                if run.iterations == 1:
                    policy.u_ff[40:] = np.nan
        else:
            original = policy.act_arrays

            def act(k, *args, original=original, policy=policy):
                u, signals = original(k, *args)
                return ([np.nan] if policy.iteration == 2 and k == 40 else u), signals

            policy.act_arrays = act
            poison = None
        run = run_trials(env, policy, 3, outputs=spec.outputs, on_trial=poison, path=path)
        results.append((run.status, run.message, run.iterations, _all_finite(run)))
    assert results[0] == results[1], results
    assert results[1] == (
        "diverged",
        "diverged at trial 2, t = 0.08 s (step 40): control [nan] non-finite",
        1,
        True,
    )


def test_a_non_finite_signal_diverges_the_run():
    spec = ilc_mj.load_task("srv02_rigid/sine", horizon_steps=100)
    env = ilc_mj.make(spec)
    policy = make_policy(spec.controllers["adaptive"], env)
    original = policy.act_arrays

    def act(k, *args):
        u, signals = original(k, *args)
        return u, (([np.inf],) if policy.iteration == 2 and k == 7 else signals)

    policy.act_arrays = act
    run = run_trials(env, policy, 3, outputs=spec.outputs, path="fast")
    assert run.status == "diverged" and run.iterations == 1, run.message
    assert run.message == "diverged at trial 2, t = 0.014 s (step 7): signal s [inf] non-finite"


def test_the_cli_run_of_a_nan_control_saves_finite_trials_and_exits_1(tmp_path, capsys):
    sets = [a for k, v in NAN_SETS.items() for a in ("--set", f"{k}={v}")]
    code = main(["run", NAN_TASK, "-c", NAN_CONTROLLER, "-k", "3", *sets, "--out", str(tmp_path), "-q"])
    out = capsys.readouterr().out
    assert code == 1, out
    assert "diverged at trial 3" in out and "nan" not in out.split("status:")[0].lower()
    (saved,) = tmp_path.glob("*.json")
    summary = json.loads(saved.read_text())
    assert summary["status"] == "diverged" and summary["iterations"] == 2
    assert _all_finite(Run.load(saved))


def test_a_bench_job_of_a_nan_control_is_diverged_with_finite_arrays(tmp_path):
    jobs = plan([NAN_TASK], [NAN_CONTROLLER], 3, NAN_SETS)
    (entry,) = execute(jobs, tmp_path, workers=1, figures=False).summary["jobs"]
    assert entry["status"] == "diverged" and "control [nan] non-finite" in entry["message"], entry
    assert _all_finite(Run.load(tmp_path / entry["file"]))


def test_json_never_holds_nan(tmp_path):
    path = tmp_path / "x.json"
    write_json(
        path,
        {"a": float("nan"), "b": [1.0, float("inf")], "c": np.array([np.nan, 2.0]), "d": np.float64("-inf")},
    )
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"a": None, "b": [1.0, None], "c": [None, 2.0], "d": None}


# --- learning that diverges: status "diverging" ------------------------------------------
#: a PD-type gain 6× the thesis' on the rigid arm: max |e| 16.7° → 109° → 590° (±10 V)
DIVERGING_TASK, DIVERGING_SETS = "srv02_rigid/sine", {"horizon_steps": 500, "gamma": 5.0}


def _diverging_spec():
    return ilc_mj.load_task(DIVERGING_TASK, **controller_overrides("pd", dict(DIVERGING_SETS)))


def test_diverging_rule_growth_past_trial_1():
    tol, none = 1.0, np.zeros(4, dtype=bool)
    assert metrics.diverging([[2.0], [3.0], [5.0]], tol, none[:3]) == metrics.Diverging("growth", 0, 1, 3)
    # one bump above trial 1 is not enough: the last GROWTH_TRIALS trials must all be above
    assert metrics.diverging([[2.0], [3.0], [1.5], [2.5]], tol, none) is None
    assert metrics.diverging([[2.0], [3.0]], tol, none[:2]) is None  # too few trials
    # within the tolerance nothing diverges, whatever it does
    assert metrics.diverging([[0.1], [0.5], [0.9]], tol, none[:3]) is None
    # channels apart: only the one above its tolerance counts
    assert metrics.diverging([[0.1, 2.0], [0.5, 2.5], [0.9, 3.0]], tol, none[:3]).channel == 1


def test_diverging_rule_rising_with_the_input_saturated():
    errors = [[9.0], [3.0], [4.0], [5.0], [6.0]]  # below trial 1's, rising for 3 trials
    sat = np.array([False, True, True, True, True])
    assert metrics.diverging(errors, 1.0, sat) == metrics.Diverging("rising", 0, 2, 5)
    assert metrics.diverging(errors, 1.0, ~sat | (np.arange(5) == 4)) is None  # not saturated
    assert metrics.diverging([[9.0], [3.0], [4.0], [3.5], [6.0]], 1.0, sat) is None  # not rising


def test_saturated_is_an_input_at_its_limit():
    u = np.zeros((3, 4, 2))
    u[1, 2, 0], u[2, 0, 1] = 10.0, -9.999
    assert metrics.saturated(u, -10.0, 10.0).tolist() == [False, True, True]


def test_a_learning_run_whose_error_grows_is_diverging():
    run = run_controller(_diverging_spec(), "pd", 6)
    scale = run.display_scale()[0]
    assert run.status == "diverging", run.message
    assert run.iterations == 6 and run.converged_at is None
    assert run.message.startswith("max |e| of servo_angle grew from 16.7° in trial 1 to ")
    assert run.max_error[-1, 0] * scale > 100.0


def test_stop_diverging_ends_the_run_at_the_first_diverging_trial():
    run = run_controller(_diverging_spec(), "pd", 8, stop_diverging=True)
    assert run.status == "diverging" and run.iterations == 3, run.message
    assert run.message.endswith("; stopped after trial 3") and run.requested_iterations == 8


class _Growing:
    """A dm_control policy whose constant input doubles every trial (1, 2, 4 … V)."""

    def __init__(self, learning: bool):
        self.learning, self.trial = learning, 0

    def __call__(self, time_step):
        if time_step.first():
            self.trial += 1
        return np.array([2.0 ** (self.trial - 1)])

    def end_trial(self):
        pass


@pytest.mark.parametrize("learning", [True, False])
def test_only_a_learning_policy_can_be_diverging(learning):
    spec = ilc_mj.load_task("srv02_rigid/sine", horizon_steps=100)
    env = ilc_mj.make(spec)
    run = run_trials(env, _Growing(learning), 4, outputs=spec.outputs, tolerance=1e-3, horizon=100)
    assert run.max_error[-1, 0] > 2 * run.max_error[0, 0]
    assert run.status == ("diverging" if learning else "complete"), run.message


def test_a_diverging_baseline_controller_is_complete():
    spec = ilc_mj.load_task(DIVERGING_TASK, horizon_steps=500)
    assert spec.controllers["adaptive_off"].baseline
    assert run_controller(spec, "adaptive_off", 4).status == "complete"


def test_cli_run_names_diverging_in_its_table_and_exits_1(tmp_path, capsys):
    sets = [a for k, v in DIVERGING_SETS.items() for a in ("--set", f"{k}={v}")]
    argv = ["run", DIVERGING_TASK, "-c", "pd", "-k", "8", *sets, "--out", str(tmp_path), "-q"]
    assert main([*argv, "--stop-diverging"]) == 1
    out = capsys.readouterr().out
    assert "diverging: max |e| of servo_angle grew" in out and "stopped after trial 3" in out
    summary = json.loads((tmp_path / "srv02_rigid_sine__pd.json").read_text())
    assert summary["status"] == "diverging" and summary["iterations"] == 3


def test_bench_summary_and_report_name_a_diverging_run(tmp_path):
    jobs = [
        dataclasses.replace(j, stop_diverging=True) for j in plan([DIVERGING_TASK], ["pd"], 8, DIVERGING_SETS)
    ]
    outcome = execute(jobs, tmp_path, workers=1, figures=False)
    (entry,) = outcome.summary["jobs"]
    assert entry["status"] == "diverging" and "stopped after trial 3" in entry["message"]
    assert outcome.summary["counts"] == {"diverging": 1}
    assert outcome.exit_code == 0  # a result of the controller, not a failure of the bench
    text = report.build(tmp_path, figures=False).read_text()
    assert "| diverging: max \\|e\\| of servo_angle grew" in text
    assert "## Not finished" not in text  # diverging is a finished result


def test_report_expect_cell_follows_the_run_status():
    # a run whose finished trials are all within tolerance, but it diverged in the next one
    spec = ilc_mj.load_task("srv02_rigid/sine", horizon_steps=50)
    run = run_controller(spec, "adaptive", 2)
    assert np.all(run.max_error <= run.tolerance)
    expect = {"converged_within": 2}
    for status in ("diverged", "diverging"):
        diverged = dataclasses.replace(run, status=status, message="diverged at trial 3: …")
        entry = {"task": run.task, "controller": "adaptive", "status": status, "expect": expect}
        cell = report._expect_cell(entry, diverged)
        assert cell == f"**no** (≤ 2; {status})", cell
    assert report._expect_cell({**entry, "status": "complete"}, run) == "yes (≤ 2)"


def test_a_scorecard_counts_a_diverging_run_as_not_converged():
    row = {"controller": "p", "law": "p", "scored": True, "baseline": False, "converged_at": None}
    (totals,) = score._totals([{**row, "status": "diverging"}, {**row, "status": "complete"}])
    assert (totals["tasks"], totals["not_converged"], totals["diverged"], totals["failed"]) == (2, 2, 0, 0)
