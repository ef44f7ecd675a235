"""Trial-varying conditions (ilc_mj.env.conditions): seeded draws, both trial paths, what is
recorded, and the loader's checks."""

import functools
import json

import numpy as np
import pytest
from scipy import signal

import ilc_mj
from ilc_mj.cli import main
from ilc_mj.config import load_task
from ilc_mj.env.conditions import band_limited, effect_rng, format_conditions, trial_draw
from ilc_mj.errors import ConfigError
from ilc_mj.run.runner import MEASUREMENT_NOISE, run_controller

HORIZON = 300  # control steps: short, and long enough for the laws' leads and filters
TRIALS = 3  # the third trial runs on what the policy learned from two noisy ones

#: one condition of each kind, per plant (override keys as --condition gives them)
ARM = {
    "noise": {"noise.servo_angle.std": 0.0015, "noise.servo_angle.rate_std": 0.02},
    "coloured_noise": {"noise.servo_angle.std": 0.002, "noise.servo_angle.bandwidth_hz": 20.0},
    "encoder": {"noise.servo_angle.std": 0.0015, "noise.servo_angle.rate": "difference"},
    "disturbances": {"disturbances.amplitude": 0.3, "disturbances.delay": 0.2},
    "random_signals": {"random_input.servo_voltage.std": 0.1, "random_input.servo_voltage.bandwidth_hz": 2.0,
                       "random_force.bar": 0.02},
    "initial_state": {"initial_state.servo": 0.02, "initial_state.distribution": "uniform"},
    "plant": {"plant.mass.bar": 0.2, "plant.gain.servo_voltage": 0.1},
}  # fmt: skip
DRONE = {
    "noise": {"noise.x": 0.002, "noise.z.std": 0.003, "noise.z.bandwidth_hz": 5.0,
              "noise.yaw.rate_std": 0.01},
    "disturbances": {"disturbances.amplitude": 0.3, "random_force.qdrone.std": 0.1,
                     "random_force.qdrone.bandwidth_hz": 1.0},
    "initial_state": {"initial_state.root": 0.02},
    "plant": {"plant.mass.qdrone": 0.1, "plant.gain.rotor_1": 0.05},
}  # fmt: skip


def _task(name: str, conditions: dict, **more):
    keys = {f"conditions.{k}": v for k, v in conditions.items()}
    return load_task(name, horizon_steps=HORIZON, **keys, **more)


def _bits(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float).view(np.int64)


def _same_run(a, b) -> list[str]:
    """Returns what differs between two runs, bitwise."""
    out = [
        k
        for k in ("t", "y_d", "y", "e", "u")
        if not np.array_equal(_bits(getattr(a, k)), _bits(getattr(b, k)))
    ]
    if set(a.signals) != set(b.signals):
        return [*out, "signal names"]
    return out + [k for k in a.signals if not np.array_equal(_bits(a.signals[k]), _bits(b.signals[k]))]


@functools.cache
def _nominal_input(task: str, controller: str) -> np.ndarray:
    """Returns the last trial's input of the run without conditions."""
    return run_controller(load_task(task, horizon_steps=HORIZON), controller, TRIALS, path="fast").u[-1]


CASES = [("srv02_rigid/sine_realistic", c, name) for c in ("pd", "adaptive") for name in ARM] + [
    ("qdrone/x", "ilc", name) for name in DRONE
]


@pytest.mark.parametrize("task, controller, condition", CASES, ids=[f"{t}:{c}:{n}" for t, c, n in CASES])
def test_fast_path_equals_the_dm_control_path_under_each_condition(task, controller, condition):
    spec = _task(task, (DRONE if task.startswith("qdrone") else ARM)[condition])
    ref = run_controller(spec, controller, TRIALS, path="dm_control")
    fast = run_controller(spec, controller, TRIALS, path="fast")
    name = f"{task} · {controller} · {condition}"
    assert ref.status == fast.status == "complete", (name, ref.message, fast.message)
    assert fast.trial_path.startswith("fast:") and ref.trial_path == "dm_control", name
    assert _same_run(ref, fast) == [], name
    assert not np.array_equal(_nominal_input(task, controller), fast.u[-1]), (
        f"{name}: the condition changes nothing"
    )
    assert fast.conditions and fast.conditions == ref.conditions, name


def test_same_seed_is_the_same_run_and_another_seed_another():
    spec = _task("srv02_rigid/sine", ARM["noise"] | ARM["plant"] | ARM["initial_state"])
    first, again = (run_controller(spec, "pd", TRIALS) for _ in range(2))
    assert _same_run(first, again) == []
    other = run_controller(
        _task("srv02_rigid/sine", ARM["noise"] | ARM["plant"], **{"conditions.seed": 1}), "pd", 2
    )
    assert not np.array_equal(other.signals[MEASUREMENT_NOISE][0], first.signals[MEASUREMENT_NOISE][0])
    assert not np.array_equal(other.y[0], first.y[0])


def test_a_trials_draw_depends_on_its_number_alone():
    spec = _task("srv02_rigid/sine", ARM["noise"] | ARM["random_signals"] | ARM["plant"])
    third = trial_draw(spec, 3)
    for k in (1, 2, 5):  # other trials drawn in between change nothing
        trial_draw(spec, k)
    again = trial_draw(spec, 3)
    assert np.array_equal(third.noise, again.noise) and np.array_equal(third.noise_rate, again.noise_rate)
    assert third.mass == again.mass and third.gain == again.gain
    assert np.array_equal(third.random_force[0][1], again.random_force[0][1])
    assert not np.array_equal(third.noise, trial_draw(spec, 2).noise)
    assert not np.array_equal(third.noise, trial_draw(spec, 3, probe=1).noise)
    # one more effect leaves the others' draws as they were
    more = _task(
        "srv02_rigid/sine", ARM["noise"] | ARM["random_signals"] | ARM["plant"] | ARM["initial_state"]
    )
    assert np.array_equal(trial_draw(more, 3).noise, third.noise)
    # in a run, trial k saw trial_draw(k), whatever ran before it
    run = run_controller(spec, "pd", TRIALS, path="fast")
    for k in range(TRIALS):
        assert np.array_equal(run.signals[MEASUREMENT_NOISE][k], trial_draw(spec, k + 1).noise[:HORIZON]), k


def test_probe_trials_do_not_shift_the_iterations_draws():
    # the model-free gradient runs an extra experiment (a probe) between iterations
    spec = _task("srv02_rigid/sine", ARM["noise"])
    run = run_controller(spec, "model_free", 2, path="fast")
    assert run.extra_experiments >= 1, run.trial_kinds
    for k in range(2):
        assert np.array_equal(run.signals[MEASUREMENT_NOISE][k], trial_draw(spec, k + 1).noise[:HORIZON]), k
    ref = run_controller(spec, "model_free", 2, path="dm_control")
    assert _same_run(ref, run) == []
    assert np.array_equal(ref.probes["u"], run.probes["u"])


def test_recorded_output_is_the_plants_and_the_law_learns_from_the_noisy_one():
    noisy = run_controller(_task("srv02_rigid/sine", ARM["noise"]), "pd", 2)
    calm = run_controller(load_task("srv02_rigid/sine", horizon_steps=HORIZON), "pd", 2)
    # trial 1 plays u = 0 whatever it measures: the plant did the same, and y says so
    assert np.array_equal(noisy.y[0], calm.y[0]) and np.array_equal(noisy.e[0], calm.e[0])
    assert np.array_equal(noisy.e, noisy.y_d - noisy.y)
    assert not np.array_equal(noisy.u[1], calm.u[1])  # it learned from e − n
    n = noisy.signals[MEASUREMENT_NOISE]
    assert n.shape == (2, HORIZON, 1) and 0.0012 < n.std() < 0.0018
    assert MEASUREMENT_NOISE not in calm.signals and calm.conditions == {}


def test_noise_is_in_the_observation_the_law_reads():
    spec = _task("srv02_rigid/sine", ARM["noise"])
    env = ilc_mj.make(spec)
    env.task.set_trial(4)
    obs = env.reset().observation
    n = trial_draw(spec, 4)
    assert np.array_equal(obs["output"], obs["true_output"] + n.noise[0])
    assert np.array_equal(obs["error"], obs["reference"] - obs["output"])
    assert np.array_equal(obs["true_error"], obs["reference"] - obs["true_output"])
    assert np.array_equal(obs["output_rate"] - n.noise_rate[0], env.physics.output_rates())
    plain = env.reset().observation  # a reset no set_trial chose: the nominal trial
    assert np.array_equal(plain["output"], plain["true_output"])


def test_noise_has_its_std_and_its_band():
    dt, n = 0.002, 400_000
    white = band_limited(effect_rng(0, 1, 0, "test"), n, 0.002, 0.0, dt)
    coloured = band_limited(effect_rng(0, 1, 0, "test"), n, 0.002, 5.0, dt)
    for x in (white, coloured):
        assert abs(x.std() / 0.002 - 1.0) < 0.03 and abs(x.mean()) < 3e-4
    f, p_white = signal.welch(white, fs=1 / dt, nperseg=8192)
    _, p_col = signal.welch(coloured, fs=1 / dt, nperseg=8192)
    total = np.sum(p_col)
    assert np.sum(p_col[f > 15.0]) / total < 1e-3  # 4th-order low-pass: −38 dB at 3× the cut-off
    assert np.sum(p_col[f < 5.0]) / total > 0.7
    low, high = p_white[(f > 1) & (f < 100)].mean(), p_white[(f > 150) & (f < 249)].mean()
    assert abs(low / high - 1.0) < 0.1  # white: flat
    forces = band_limited(effect_rng(0, 1, 0, "test"), 500_000, 0.1, 1.0, dt, width=3)  # 1000 s
    assert forces.shape == (500_000, 3) and np.all(np.abs(forces.std(axis=0) / 0.1 - 1.0) < 0.1)
    assert abs(np.corrcoef(forces.T)[0, 1]) < 0.1  # the axes are independent


def test_a_differenced_rate_carries_the_backward_difference_of_the_outputs_noise():
    spec = load_task("srv02_rigid/sine", **{f"conditions.{k}": v for k, v in ARM["encoder"].items()})
    draw = trial_draw(spec, 1)
    n, dt = spec.horizon_steps + 1, spec.control_timestep
    assert draw.noise.shape == draw.noise_rate.shape == (n, 1)
    # ṅ_k = (n_k − n_{k−1})/Δ: from t_1 on it is the difference of the samples drawn for y
    assert np.array_equal(draw.noise_rate[1:, 0], np.diff(draw.noise[:, 0]) / dt)
    # white y noise of std σ: its difference has std √2·σ/Δ (1.06 rad/s at one encoder count)
    assert abs(draw.noise_rate.std() / (np.sqrt(2) * 0.0015 / dt) - 1.0) < 0.05
    assert "rate differenced from y" in " ".join(format_conditions(spec.conditions))


def test_initial_state_error_moves_the_start():
    spec = _task("srv02_rigid/sine", ARM["initial_state"])
    run = run_controller(spec, "pd", 2)
    calm = run_controller(load_task("srv02_rigid/sine", horizon_steps=HORIZON), "pd", 1)
    for k in range(2):
        ((_, offset),) = trial_draw(spec, k + 1).initial_state
        assert abs(offset[0]) <= 0.02 and offset[0] != 0.0
        assert run.y[k, 0, 0] - calm.y[0, 0, 0] == pytest.approx(offset[0], abs=1e-12), k
    drone = _task("qdrone/x", DRONE["initial_state"])
    run = run_controller(drone, "ilc", 1)
    ((_, offset),) = trial_draw(drone, 1).initial_state
    start = np.array([float(drone.reference[c].evaluate(0.0)) for c in ("x", "y", "z")])
    np.testing.assert_allclose(run.y[0, 0, :3], start + offset, atol=1e-12)


@pytest.mark.parametrize("path", ["dm_control", "fast"])
def test_plant_variation_acts_and_is_restored_bitwise(path):
    spec = _task("qdrone/x", DRONE["plant"])
    env = ilc_mj.make(spec)
    model = env.physics.model.ptr
    fields = ("body_mass", "body_inertia", "actuator_gainprm", "actuator_biasprm")
    nominal = {f: getattr(model, f).copy() for f in fields}
    seen = []

    def during(run):  # called after each trial: the model is nominal again
        seen.append({f: getattr(model, f).copy() for f in fields})

    env.task.set_trial(2)
    env.reset()  # the draw applies at the reset
    body = model.body("qdrone").id
    draw = trial_draw(spec, 2)
    assert model.body_mass[body] == nominal["body_mass"][body] * draw.mass[0][1] != nominal["body_mass"][body]
    env.task.restore_nominal()
    run = run_controller(spec, "ilc", 2, env=env, path=path, on_trial=during)
    assert run.status == "complete"
    for state in [*seen, {f: getattr(model, f) for f in fields}]:
        for f in fields:
            assert np.array_equal(_bits(state[f]), _bits(nominal[f])), f


def test_disturbance_variation_scales_and_shifts_the_tasks_own():
    spec = _task("qdrone/x", {"disturbances.amplitude": 0.3, "disturbances.delay": 0.5})
    force = next(j for j, d in enumerate(spec.disturbances) if d.type == "force")
    grid = np.arange(HORIZON + 1) * spec.control_timestep
    scales = []
    for k in range(1, 6):
        draw = trial_draw(spec, k)
        s, tau = draw.scale[force], draw.delay[force]
        assert 0.7 <= s <= 1.3 and -0.5 <= tau <= 0.5
        x = spec.disturbances[force].signals["x"].evaluate(grid - tau)
        np.testing.assert_array_equal(draw.forces[0][:, 0], s * x)
        scales.append(s)
    assert len(set(scales)) == 5
    assert (
        trial_draw(spec, 1).scale[next(j for j, d in enumerate(spec.disturbances) if d.type == "payload")]
        == 1.0
    )


def test_no_conditions_and_all_zero_conditions_are_the_default():
    assert load_task("srv02_rigid/sine").conditions is None
    zero = {"conditions.seed": 5, "conditions.noise.servo_angle": 0.0,
            "conditions.disturbances.amplitude": 0.0, "conditions.initial_state.servo": 0.0,
            "conditions.plant.mass.bar": 0.0}  # fmt: skip
    spec = load_task("srv02_rigid/sine", horizon_steps=HORIZON, **zero)
    assert spec.conditions is None
    env = ilc_mj.make(spec)
    assert "true_output" not in env.reset().observation
    ref = run_controller(load_task("srv02_rigid/sine", horizon_steps=HORIZON), "adaptive", 2)
    assert _same_run(ref, run_controller(spec, "adaptive", 2)) == []
    assert trial_draw(spec, 1).noise is None


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("noise.theta", 0.01, "conditions.noise.theta: unknown output 'theta' (known: servo_angle)"),
        ("noise.servo_angle", -0.01, "conditions.noise.servo_angle: must be >= 0.0, got -0.01"),
        (
            "noise.servo_angle.std",
            float("nan"),
            "conditions.noise.servo_angle.std: must be a finite number, got nan",
        ),
        (
            "noise.servo_angle.rate_std",
            float("inf"),
            "conditions.noise.servo_angle.rate_std: must be a finite",
        ),
        ("noise.servo_angle.bandwidth_hz", 300.0, "bandwidth_hz: must be below the Nyquist frequency"),
        ("noise.servo_angle.colour", 1.0, "conditions.noise.servo_angle.colour: unknown key"),
        ("noise.servo_angle.rate", "tacho", "noise.servo_angle.rate: must be one of sensor, difference"),
        ("disturbances.amplitude", 1.5, "conditions.disturbances.amplitude: must be <= 1.0, got 1.5"),
        ("disturbances.delay", -1.0, "conditions.disturbances.delay: must be >= 0.0, got -1.0"),
        ("random_input.motor", 0.1, "conditions.random_input.motor: unknown actuator 'motor'"),
        ("random_force.arm", 0.1, "conditions.random_force.arm: unknown body 'arm' (known: hub, bar)"),
        ("initial_state.hinge", 0.1, "conditions.initial_state.hinge: unknown joint 'hinge' (known: servo)"),
        ("initial_state.distribution", "cauchy", "must be one of normal, uniform, got 'cauchy'"),
        ("plant.mass.bar", 1.0, "conditions.plant.mass.bar: must be >= 0.0 and < 1.0, got 1.0"),
        ("plant.gain.rotor_1", 0.1, "conditions.plant.gain.rotor_1: unknown actuator 'rotor_1'"),
        ("plant.inertia", 0.1, "conditions.plant.inertia: unknown key"),
        ("seed", -3, "conditions.seed: must be an integer >= 0, got -3"),
        ("wind", 0.1, "conditions.wind: unknown key"),
    ],
)
def test_bad_conditions_name_file_key_and_value(key, value, message):
    with pytest.raises(ConfigError, match="^tasks/srv02_rigid/sine.toml: ") as err:
        load_task("srv02_rigid/sine", **{f"conditions.{key}": value})
    assert message in str(err.value) and "\n" not in str(err.value)


def test_a_differenced_rate_with_a_rate_std_of_its_own_is_refused():
    keys = {"conditions.noise.servo_angle.std": 0.001, "conditions.noise.servo_angle.rate_std": 0.1,
            "conditions.noise.servo_angle.rate": "difference"}  # fmt: skip
    with pytest.raises(ConfigError, match="noise.servo_angle.rate: a differenced rate carries y's noise"):
        load_task("srv02_rigid/sine", **keys)


def test_condition_option_is_set_conditions(tmp_path, capsys):
    argv = ["run", "srv02_rigid/sine", "-c", "pd", "-k", "2", "--set", f"horizon_steps={HORIZON}", "-q"]
    assert main([*argv, "--condition", "noise.servo_angle=0.0015", "--out", str(tmp_path / "a")]) == 0
    assert main([*argv, "--set", "conditions.noise.servo_angle=0.0015", "--out", str(tmp_path / "b")]) == 0
    (a,), (b,) = (tmp_path / "a").glob("*.json"), (tmp_path / "b").glob("*.json")
    saved = json.loads(a.read_text())
    assert saved["conditions"]["noise"]["servo_angle"]["std"] == 0.0015
    with np.load(a.with_suffix(".npz")) as x, np.load(b.with_suffix(".npz")) as y:
        assert x[f"signal__{MEASUREMENT_NOISE}"].shape == (2, HORIZON, 1)
        assert all(np.array_equal(x[k], y[k]) for k in x.files)
    assert ilc_mj.Run.load(a).conditions == saved["conditions"]
    capsys.readouterr()
    assert main(["show", "srv02_rigid/sine", "--condition", "initial_state.servo=0.01"]) == 0
    assert "conditions: initial_state.servo: + N(0, 0.01²)" in capsys.readouterr().out
    assert main([*argv, "--condition", "noise.servo=0.1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "conditions.noise.servo: unknown output 'servo'" in err


_TASK_FILE = """
plant = "srv02_rigid"
title = "test: conditions declared in the task file"
horizon_steps = 300
tolerance_deg = 0.6
[reference.servo_angle]
type = "sine"
amplitude = 1.0
frequency = 0.125
phase_deg = 90.0
offset = -1.0
[conditions]
seed = 7
noise.servo_angle = 0.002
[conditions.initial_state]
servo = 0.01
distribution = "uniform"
[conditions.plant]
mass.bar = 0.1
gain.servo_voltage = 0.05
[controllers.pd]
"""


def test_conditions_table_in_a_task_file_and_overrides_over_it(tmp_path):
    path = tmp_path / "noisy.toml"
    path.write_text(_TASK_FILE)
    spec = load_task(str(path))
    c = spec.conditions
    assert c.seed == 7 and c.noise["servo_angle"].std == 0.002 and c.noise["servo_angle"].bandwidth_hz == 0.0
    assert c.initial_state.offsets == {"servo": 0.01} and c.initial_state.distribution == "uniform"
    assert c.plant.mass == {"bar": 0.1} and c.plant.gain == {"servo_voltage": 0.05}
    # an override reaches into the table; a table replaces the shorthand number as a whole
    keys = {"conditions.noise.servo_angle.bandwidth_hz": 10.0}
    assert "servo_angle" not in load_task(str(path), **keys).conditions.noise
    table = load_task(str(path), **keys, **{"conditions.noise.servo_angle.std": 0.001}).conditions
    assert table.noise["servo_angle"].bandwidth_hz == 10.0 and table.noise["servo_angle"].std == 0.001
    assert table.seed == 7 and table.plant.mass == {"bar": 0.1}
    off = load_task(str(path), **{"conditions.noise.servo_angle": 0.0, "conditions.plant.mass.bar": 0.0})
    assert "servo_angle" not in off.conditions.noise and off.conditions.plant.mass == {}
