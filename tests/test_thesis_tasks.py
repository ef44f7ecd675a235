"""Every thesis task of the catalogue against the thesis: its reference (value and rate) at
sample times t_k = k·Δ, its horizon and its disturbances, from closed forms written here
from the thesis' equations (docs/thesis_notes.md says where a printed equation has a typo
and what we use). A changed number in a task file (a frequency, an offset, a horizon)
fails here. Loading only: no simulation."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ilc_mj

pi = math.pi


def _sine(a, w, phase=0.0, offset=0.0):
    """(value, rate) of a·sin(w t + phase) + offset."""
    return (lambda t: a * np.sin(w * t + phase) + offset, lambda t: a * w * np.cos(w * t + phase))


def _until(t_switch, first, then):
    """(value, rate) of ``first`` for t ≤ t_switch, else ``then``."""
    return tuple(
        (lambda t, f=f, g=g: np.where(np.asarray(t) <= t_switch, f(t), g(t)))
        for f, g in zip(first, then, strict=True)
    )


def _hold(c):
    return (
        lambda t: np.full_like(np.asarray(t, dtype=float), c),
        lambda t: np.zeros_like(np.asarray(t, dtype=float)),
    )


ZERO = _hold(0.0)
# eq. 4.72: x_d = R t⁵ e^{−2t}, R = 2
T5EXP = (lambda t: 2 * t**5 * np.exp(-2 * t), lambda t: 2 * np.exp(-2 * t) * (5 * t**4 - 2 * t**5))
# eq. 4.71, read as 1 + 0.3 sin(πt/5) after 10 s (the printed "− 1" jumps 2 m at t = 10)
EQ_4_71 = _until(10.0, _hold(1.0), _sine(0.3, pi / 5, offset=1.0))
HALF_SINE_10 = _sine(0.5, pi / 10)  # eqs. 4.75, 4.76, 4.80, 4.81: 0.5 sin(πt/10)
# eqs. 4.73, 4.74: 0.3 sin(πt/10) for t ≤ 10, then 0
ROLL_YAW = _until(10.0, _sine(0.3, pi / 10), ZERO)

#: task: (T in s, {channel: (value, rate)}; channels left out are checked to hold 0), the
#: thesis place
THESIS_TASKS = {
    # eq. 3.84, t = 8 s (§3.3.1; §3.3.2 the same, eq. 3.87)
    "srv02_rigid/sine": (8.0, {"servo_angle": _sine(1.0, pi / 4, pi / 2, -1.0)}),
    # §3.4.2: θ̄_d = sin(πT/10 + π/2) − 1, T = 40 s
    "srv02_flex/sine": (40.0, {"servo_angle": _sine(1.0, pi / 10, pi / 2, -1.0)}),
    "gimbal/roll": (20.0, {"roll": ROLL_YAW}),  # eq. 4.73, yaw 0
    "gimbal/yaw": (20.0, {"yaw": ROLL_YAW}),  # eq. 4.74, roll 0
    # §4.3 simulations, T = 20 s, hovering at 1 m (eq. 4.71's first branch)
    "qdrone/sim_z": (20.0, {"z": EQ_4_71}),
    "qdrone/sim_x": (20.0, {"x": T5EXP, "z": _hold(1.0)}),
    "qdrone/sim_y": (20.0, {"y": T5EXP, "z": _hold(1.0)}),  # "all parameters as in X"
    "qdrone/sim_yaw": (20.0, {"yaw": EQ_4_71, "z": _hold(1.0)}),  # "the same as in Z"
    # §4.4.2 free flight, Table 4.1, hovering at 1 m after take-off
    "qdrone/x": (20.0, {"x": HALF_SINE_10, "z": _hold(1.0)}),  # eq. 4.75
    "qdrone/y": (20.0, {"y": HALF_SINE_10, "z": _hold(1.0)}),  # eq. 4.76
    "qdrone/z1": (20.0, {"z": _until(10.0, _sine(0.3, pi / 10, offset=0.8), _hold(0.8))}),  # eq. 4.77
    "qdrone/z2": (20.0, {"z": _sine(0.3, pi / 10, offset=0.8)}),  # eq. 4.78
    "qdrone/z3": (10.0, {"z": _sine(0.3, pi / 5, offset=0.8)}),  # eq. 4.79, T ∈ (0, 10]
    "qdrone/xy": (20.0, {"x": HALF_SINE_10, "y": HALF_SINE_10, "z": _hold(1.0)}),  # eq. 4.80
    "qdrone/xyz": (  # eq. 4.81
        20.0,
        {"x": HALF_SINE_10, "y": HALF_SINE_10, "z": _sine(0.3, pi / 10, offset=1.0)},
    ),
}


@pytest.fixture(scope="module", params=sorted(THESIS_TASKS))
def thesis_task(request):
    return request.param, ilc_mj.load_task(request.param)


def _sample_times(spec):
    """Sample times t_k = k·Δ: the start, a few inside, both sides of t = 10 s, the last."""
    n, dt = spec.horizon_steps, spec.control_timestep
    ks = {0, 1, n // 7, n // 3, n // 2 - 1, n // 2, n // 2 + 1, (2 * n) // 3, n - 1, n}
    ks |= {k for k in (round(10.0 / dt) - 1, round(10.0 / dt), round(10.0 / dt) + 1) if 0 <= k <= n}
    return np.array(sorted(ks)) * dt


def test_the_catalogue_has_every_thesis_task():
    assert set(THESIS_TASKS) <= set(ilc_mj.config.task_names())


def test_the_horizon_is_the_thesis_trial_length(thesis_task):
    name, spec = thesis_task
    duration, _ = THESIS_TASKS[name]
    assert spec.horizon_steps * spec.control_timestep == pytest.approx(duration, rel=1e-12)
    assert spec.duration == pytest.approx(duration, rel=1e-12)


def test_the_reference_is_the_thesis_equation_at_sample_times(thesis_task):
    name, spec = thesis_task
    _, channels = THESIS_TASKS[name]
    t = _sample_times(spec)
    for ch in spec.outputs:
        value, rate = channels.get(ch, ZERO)
        traj = spec.reference[ch]
        np.testing.assert_allclose(traj.evaluate(t), value(t), rtol=0, atol=1e-12, err_msg=f"{name} {ch}")
        np.testing.assert_allclose(
            traj.evaluate(t, 1), rate(t), rtol=0, atol=1e-9, err_msg=f"{name} {ch} rate"
        )


def _signal(d, key):
    return d.signals[key]


def test_the_disturbances_are_the_thesis_ones(thesis_task):
    """The rigid-arm simulations (§3.3) have none; the flexible arm (§3.4.2) has 0.1 sin(1.5t)
    V in the actuated channel. The rotorcraft's disturbance U_a (eq. 4.4) is unknown and
    repetitive in the thesis, given no profile; ours are the repetitive ones the task files
    state (a wind-force profile and a payload on the drone, weaker rotors on the gimbal),
    identical every trial."""
    name, spec = thesis_task
    t = _sample_times(spec)
    kinds = [(d.type, d.target) for d in spec.disturbances]
    if name == "srv02_rigid/sine":
        assert kinds == []
    elif name == "srv02_flex/sine":
        assert kinds == [("input", "servo_voltage")]
        np.testing.assert_allclose(
            _signal(spec.disturbances[0], "signal").evaluate(t), 0.1 * np.sin(1.5 * t), rtol=0, atol=1e-12
        )
        assert spec.deadzone is not None and spec.deadzone.actuators == ("servo_voltage",)
    elif name.startswith("qdrone/"):
        # the yaw case adds a worn CW rotor pair (a yaw torque) to the wind and payload
        worn = (
            [("actuator_gain", "rotor_1"), ("actuator_gain", "rotor_4")] if name == "qdrone/sim_yaw" else []
        )
        assert kinds == [("force", "qdrone"), ("payload", "qdrone"), *worn]
        wind, payload = spec.disturbances[:2]
        assert [d.value for d in spec.disturbances[2:]] == pytest.approx([0.92] * len(worn))
        np.testing.assert_allclose(
            wind.signals["x"].evaluate(t), 0.4 * np.sin(pi * t / 10), rtol=0, atol=1e-12
        )
        np.testing.assert_allclose(
            wind.signals["y"].evaluate(t), 0.4 * np.sin(pi * t / 5), rtol=0, atol=1e-12
        )
        assert "z" not in wind.signals
        assert payload.value == pytest.approx(0.15)
    else:
        scales = {d.target: d.value for d in spec.disturbances}
        assert {d.type for d in spec.disturbances} == {"actuator_gain"}
        expected = (
            {"rotor_2": 0.95}
            if name == "gimbal/roll"
            else {"rotor_2": 0.95, "rotor_1": 0.92, "rotor_4": 0.92}
        )
        assert scales == pytest.approx(expected)
