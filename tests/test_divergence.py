"""Divergence: non-finite controls (caught before the dead-zone hides them) and learning
runs whose error grows (status ``diverging``)."""

import json

import numpy as np
import pytest

import ilc_mj
from ilc_mj.cli import main
from ilc_mj.control.registry import make_policy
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


def test_json_never_holds_nan(tmp_path):
    path = tmp_path / "x.json"
    write_json(
        path,
        {"a": float("nan"), "b": [1.0, float("inf")], "c": np.array([np.nan, 2.0]), "d": np.float64("-inf")},
    )
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"a": None, "b": [1.0, None], "c": [None, 2.0], "d": None}
