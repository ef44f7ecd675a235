"""Hierarchical adaptive ILC for the QDrone and the gimbal (thesis §4.2, Table 4.1).

Unit tests of the mixer and the learning law, and the end-to-end claims (marked slow:
they fly every Chapter 4 task for 10 trials; CI runs them). The converged-at pins of
every ``[expect]`` table, ``ilc_param`` included, are also run by tests/test_convergence.py.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from conftest import run_group

from ilc_mj.config import load_task, task_names
from ilc_mj.control.laws import classic as laws
from ilc_mj.control.laws.hierarchical import sliding_ilc_update
from ilc_mj.control.policies.quadrotor import _SlidingILC, nominal_airframe
from ilc_mj.plants.qdrone import allocation_matrix, build_model, mix, mix_list
from ilc_mj.run.runner import run_controller

SPIN = {1: "CW", 2: "CCW", 3: "CCW", 4: "CW"}  # models/README.md
ROTOR_XY = {1: (-0.0879, -0.1068), 2: (0.0879, -0.1068), 3: (-0.0879, 0.1068), 4: (0.0879, 0.1068)}
YAW_PER_THRUST = 0.01234
LO, HI = build_model().actuator_ctrlrange.T  # each rotor's thrust range (N), from the model
_AIRFRAME = nominal_airframe("qdrone")
HOVER_TOTAL = _AIRFRAME.mass * _AIRFRAME.gravity  # m·g (N) of models/qdrone.xml

DRONE_TASKS = [n for n in task_names() if n.startswith("qdrone/")]
GIMBAL_TASKS = [n for n in task_names() if n.startswith("gimbal/")]


def _commanded(spec) -> list[int]:
    """Returns the output channels the task's reference moves (the commanded axes)."""
    t = np.arange(spec.horizon_steps + 1) * spec.control_timestep
    return [i for i, ch in enumerate(spec.outputs) if np.ptp(spec.reference[ch].evaluate(t)) > 0]


@pytest.fixture(scope="module")
def allocation():
    a = allocation_matrix(build_model())
    return a, np.linalg.inv(a)


# --------------------------------------------------------------------------- mixer


def test_allocation_matrix_matches_the_model_geometry_and_spin(allocation):
    a, _ = allocation
    reaction = {"CW": YAW_PER_THRUST, "CCW": -YAW_PER_THRUST}
    expected = np.array(
        [
            [1, 1, 1, 1],
            [ROTOR_XY[i][1] for i in range(1, 5)],
            [-ROTOR_XY[i][0] for i in range(1, 5)],
            [reaction[SPIN[i]] for i in range(1, 5)],
        ]
    )
    assert a == pytest.approx(expected, abs=1e-12), f"allocation from the model:\n{a}"
    assert np.linalg.matrix_rank(a) == 4


def test_mix_round_trip_inside_the_rotor_range(allocation):
    a, a_inv = allocation
    rng = np.random.default_rng(0)
    for _ in range(50):
        u = np.array([HOVER_TOTAL, 0, 0, 0]) + rng.uniform(-1, 1, 4) * [3.0, 0.1, 0.1, 0.02]
        f = mix(u, a_inv, LO, HI)
        assert np.all((f >= 0) & (f <= 5.5)), f"mix({u}) left the range: {f}"
        assert a @ f == pytest.approx(u, abs=1e-12), f"A·mix(U) != U for U = {u}"


def test_mix_gives_up_yaw_first_at_saturation(allocation):
    a, a_inv = allocation
    u = np.array([HOVER_TOTAL, 0.05, -0.03, 0.5])  # yaw far beyond the rotors' range
    f = mix(u, a_inv, LO, HI)
    assert np.all((f >= 0) & (f <= 5.5)), f"saturated mix out of range: {f}"
    achieved = a @ f
    assert achieved[:3] == pytest.approx(u[:3], abs=1e-12), (
        f"thrust/roll/pitch must be kept when only yaw saturates: {achieved} vs {u}"
    )
    assert 0 < achieved[3] < u[3], f"yaw must be reduced, same sign: {achieved[3]}"
    # Beyond what any yaw scaling fixes: every rotor is clipped to its range.
    f = mix(np.array([40.0, 0.0, 0.0, 0.0]), a_inv, LO, HI)
    assert f == pytest.approx(HI), f"a 40 N thrust demand must clip every rotor to 5.5 N: {f}"


def _mix_by_rotor(u, rows, lo, hi) -> list[float]:
    """The mixer as a plain loop over the rotors (the form mix_list unrolls)."""
    rest = [r[0] * u[0] + r[1] * u[1] + r[2] * u[2] for r in rows]
    yaw = [r[3] * u[3] for r in rows]
    f = [a + b for a, b in zip(rest, yaw, strict=True)]
    if all(lo[j] <= f[j] <= hi[j] for j in range(4)):
        return f
    scale = 1.0
    for j in range(4):
        if yaw[j] > 0.0 and f[j] > hi[j]:
            scale = min(scale, max(hi[j] - rest[j], 0.0) / yaw[j])
        elif yaw[j] < 0.0 and f[j] < lo[j]:
            scale = min(scale, max(rest[j] - lo[j], 0.0) / -yaw[j])
    return [min(max(rest[j] + scale * yaw[j], lo[j]), hi[j]) for j in range(4)]


def test_mix_list_is_the_per_rotor_mixer_bitwise(allocation):
    """The unrolled per-step mixer gives the loop's floats bit for bit: inside the range,
    with yaw given up, every rotor clipped, and a NaN demand (which takes the clipping path)."""
    _, a_inv = allocation
    rows, lo, hi = a_inv.tolist(), LO.tolist(), HI.tolist()
    rng = np.random.default_rng(1)
    nan = float("nan")
    demands = [
        [HOVER_TOTAL, 0.0, 0.0, 0.0],
        [40.0, 0.0, 0.0, 0.0],
        [HOVER_TOTAL, 0.05, -0.03, 0.5],
        [-1.0, 0.0, 0.0, -0.5],
        [nan, 0.0, 0.0, 0.0],
        [HOVER_TOTAL, 0.0, 0.0, nan],
    ]
    demands += (np.array([HOVER_TOTAL, 0, 0, 0]) + rng.normal(size=(300, 4)) * [8.0, 0.3, 0.3, 0.2]).tolist()
    saturated = 0
    for u in demands:
        got, want = mix_list(u, rows, lo, hi), _mix_by_rotor(u, rows, lo, hi)
        assert type(got) is list and all(type(v) is float for v in got), got
        assert np.array_equal(np.array(got).view(np.int64), np.array(want).view(np.int64)), f"mix_list({u})"
        assert np.array_equal(mix(u, a_inv, LO, HI), np.array(got), equal_nan=True)
        free = _mix_by_rotor(u, rows, [-np.inf] * 4, [np.inf] * 4)  # A⁻¹·U
        saturated += not all(lo[j] <= free[j] <= hi[j] for j in range(4))
    assert saturated > 50, "the random demands must reach the saturation branch"


@pytest.mark.parametrize("param", [False, True])
def test_sliding_loop_step_is_the_per_channel_formula_bitwise(param):
    """The sliding loop's per-sample law (three channels unrolled, H and Θ̂ read from the
    tables' flat views) is u_c = Θ̂_c(k)·Y_c + (β·L_c + β·Γ_c·Y_c²)·s_c + H_c(k) per channel,
    bit for bit, with s and Y recorded for the update."""
    rng = np.random.default_rng(2)
    n = 40
    gamma = np.array([0.4, 0.2, 0.1]) if param else np.zeros(3)
    loop = _SlidingILC(n, np.array([1.1, 0.9, 1.3]), 0.7, np.array([2.0, 3.0, 0.5]), gamma, 10.0, 5.0)
    loop.h, loop.theta = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    loop._rows()
    bl = (0.7 * np.array([2.0, 3.0, 0.5])).tolist()
    bg = (0.7 * np.array([0.4, 0.2, 0.1])).tolist()
    for k in range(n):
        s, y = rng.normal(size=3).tolist(), rng.normal(size=3).tolist()
        h, th = loop.h[k].tolist(), loop.theta[k].tolist()
        if param:
            want = [th[c] * y[c] + (bl[c] + bg[c] * y[c] * y[c]) * s[c] + h[c] for c in range(3)]
        else:
            want = [th[c] * y[c] + bl[c] * s[c] + h[c] for c in range(3)]
        got = loop.control(k, s, y)
        assert np.array_equal(np.array(got).view(np.int64), np.array(want).view(np.int64)), k
        assert loop._s_rows[k] is s and loop._y_rows[k] is y


@pytest.mark.parametrize("axis,index", [("roll", 1), ("pitch", 2), ("yaw", 3)])
def test_mixed_torque_turns_the_drone_the_same_way_in_the_model(allocation, axis, index):
    """A positive U₂/U₃/U₄, mixed and applied from hover, turns the drone positively about
    body x/y/z and about nothing else (the yaw sign is the one Menagerie's X2 got wrong)."""
    _, a_inv = allocation
    model = build_model()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    u = np.array([HOVER_TOTAL, 0.0, 0.0, 0.0])
    u[index] = 0.02 if axis == "yaw" else 0.01
    data.ctrl[:] = mix(u, a_inv, LO, HI)
    mujoco.mj_step(model, data, nstep=100)  # 0.2 s
    gyro = data.sensor("imu_gyro").data
    assert gyro[index - 1] > 0.05, f"+U{index + 1} gave body rates {gyro}"
    others = np.delete(gyro, index - 1)
    assert np.max(np.abs(others)) < 1e-6 * gyro[index - 1], f"+U{index + 1} leaked: {gyro}"


def test_yaw_column_signs_follow_the_spin_directions(allocation):
    _, a_inv = allocation
    column = a_inv[:, 3]  # rotor thrusts per N·m of yaw command
    for i, spin in SPIN.items():
        # a CW rotor's reaction torque is +z: a positive yaw needs more CW thrust
        assert np.sign(column[i - 1]) == (1 if spin == "CW" else -1), (
            f"rotor_{i} ({spin}): yaw column {column}"
        )


# --------------------------------------------------------------------------- learning law


def test_sliding_ilc_update_is_the_thesis_law_without_lead_filter_or_rate():
    rng = np.random.default_rng(1)
    h, theta, s, y = (rng.normal(size=(50, 3)) for _ in range(4))
    gain_l, gamma = np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.2, 0.0])
    h1, th1 = sliding_ilc_update(h, theta, s, y, 0.5, gain_l, gamma, 2.0, 1.5)
    assert h1 == pytest.approx(np.clip(h + 0.5 * gain_l * s, -2.0, 2.0))  # eqs. 4.13-4.14
    assert th1 == pytest.approx(np.clip(theta + 0.5 * gamma * y * s, -1.5, 1.5))  # 4.26-4.27


def test_sliding_ilc_update_lead_and_rate():
    s = np.zeros((20, 1))
    s[10] = 1.0
    h1, _ = sliding_ilc_update(
        np.zeros((20, 1)), np.zeros((20, 1)), s, np.ones((20, 1)), 1.0, 2.0, 0.0, 10.0, 10.0, lead=3, rho=0.5
    )
    assert np.flatnonzero(h1[:, 0]).tolist() == [7] and h1[7, 0] == pytest.approx(1.0)


def test_zero_phase_lowpass_keeps_constants_and_ramps_without_lag():
    t = np.arange(1000)[:, None] * 0.01
    x = np.hstack([np.full_like(t, 1.121), 0.3 * t])
    out = laws.zero_phase_lowpass(x, 0.8, 0.01)
    assert out[:, 0] == pytest.approx(x[:, 0], abs=1e-12), "Q must pass constants unchanged"
    inner = slice(200, 800)  # ramps: without lag away from the ends
    assert out[inner, 1] == pytest.approx(x[inner, 1], abs=1e-4), "Q delays a ramp"


def test_learning_off_is_a_plain_feedback_baseline():
    spec = load_task("qdrone/z3")
    run = run_controller(spec, "feedback", iterations=2)
    assert run.status == "complete"
    assert np.array_equal(run.y[0], run.y[1]), "learning = false must repeat the trial exactly"
    ilc = run_controller(spec, "ilc", iterations=1)
    assert np.array_equal(ilc.y[0], run.y[0]), "trial 1 of the ILC must be the feedback baseline"


def test_controller_uses_its_nominal_mass_not_the_payload():
    spec = load_task("qdrone/z3")
    gains = spec.controllers["ilc"].gains
    assert gains.mass == pytest.approx(1.121), "the nominal mass is the controller's own"
    assert any(d.type == "payload" for d in spec.disturbances), "z3 declares its payload"


# --------------------------------------------------------------------------- end to end


@pytest.mark.slow
@pytest.mark.parametrize("task", [pytest.param(t, marks=run_group(t)) for t in DRONE_TASKS + GIMBAL_TASKS])
def test_ilc_converges_and_beats_the_feedback_baseline(runs, task):
    """The pinned converged-at iteration; final trial ≥ 3× better than feedback alone on
    the commanded axes; every other axis within ±0.05 (m or rad) in the final trial. The
    run is the one tests/test_convergence.py pins (its K trials: 10 in every task file),
    made once in this worker."""
    spec = load_task(task)
    run = runs.converges(task, "ilc")
    assert run.iterations == 10, f"{task} · ilc: {run.iterations} trials, not 10"
    base = run_controller(spec, "feedback", iterations=1)
    commanded = _commanded(spec)
    assert commanded, f"{task}: the reference moves no channel"
    if task.startswith("gimbal/"):
        # an uncommanded gimbal axis stays within ±0.05 rad in every trial, feedback included
        for other in (i for i in range(len(spec.outputs)) if i not in commanded):
            assert np.all(run.max_error[:, other] <= 0.05), (
                f"{task}: {spec.outputs[other]} left ±0.05 rad: {run.max_error[:, other]}"
            )
        first = run.max_error[0, commanded]
    else:
        first = base.max_error[0, commanded]
    last = run.max_error[-1]
    ratio = first / last[commanded]
    assert np.all(ratio >= 3.0), (
        f"{task}: final max|e| {last[commanded]} vs feedback {first}: ratio {ratio} < 3"
    )
    assert np.all(last <= 0.05), f"{task}: final max|e| per channel {last} beyond ±0.05"
