import numpy as np
import pytest

from ilc_mj.env import references
from ilc_mj.errors import ConfigError

TABLES = {
    "hold": {"type": "hold", "value": 0.7},
    "sine_hz": {"type": "sine", "amplitude": 1.0, "frequency": 0.125, "phase_deg": 90.0, "offset": -1.0},
    "sine_omega": {"type": "sine", "amplitude": 0.1, "omega": 1.5},
    "t5exp": {"type": "t5exp", "gain": 2.0, "rate": 2.0},
    "piecewise": {
        "type": "piecewise",
        "segments": [
            {"until": 10.0, "type": "sine", "amplitude": 0.3, "frequency": 0.05},
            {"type": "hold", "value": 0.0},
        ],
    },
}


@pytest.mark.parametrize("name", TABLES)
def test_derivatives_match_finite_differences(name):
    traj = references.build(TABLES[name], name)
    t = np.linspace(0.3, 19.7, 200)
    t = t[np.abs(t - 10.0) > 0.01]  # piecewise: away from the switch
    h = 1e-5
    for order in (1, 2):
        fd = (traj.evaluate(t + h, order - 1) - traj.evaluate(t - h, order - 1)) / (2 * h)
        np.testing.assert_allclose(
            traj.evaluate(t, order), fd, rtol=1e-5, atol=1e-6, err_msg=f"{name}: derivative of order {order}"
        )


def test_thesis_rigid_reference_is_sin_pi_t_over_4_plus_half_pi_minus_1():
    traj = references.build(TABLES["sine_hz"], "rigid")
    t = np.linspace(0, 8, 101)
    np.testing.assert_allclose(traj.evaluate(t), np.sin(np.pi * t / 4 + np.pi / 2) - 1, atol=1e-12)


def test_t5exp_is_eq_4_72():
    traj = references.build(TABLES["t5exp"], "x")
    t = np.linspace(0, 20, 50)
    np.testing.assert_allclose(traj.evaluate(t), 2 * t**5 * np.exp(-2 * t))


def test_piecewise_switches_after_until_at_absolute_time():
    traj = references.build(TABLES["piecewise"], "p")
    assert traj.evaluate(10.0) == pytest.approx(0.3 * np.sin(np.pi))  # t ≤ until: first
    assert traj.evaluate(10.5) == 0.0
    assert traj.evaluate(5.0) == pytest.approx(0.3)


def test_step():
    traj = references.build({"type": "step", "at": 0.5, "after": 1.0}, "s")
    assert traj.evaluate(0.4) == 0.0 and traj.evaluate(0.6) == 1.0


@pytest.mark.parametrize(
    "table, fragment",
    [
        ({"type": "spline"}, "unknown trajectory type 'spline'"),
        ({"type": "sine", "amplitude": 1.0}, "exactly one of 'frequency'"),
        ({"type": "sine", "amplitude": 1.0, "omega": -1.0}, "must be > 0"),
        ({"type": "sine", "amplitude": "1", "omega": 1.0}, "amplitude: must be a finite number"),
        ({"type": "hold", "value": 1.0, "vlaue": 2.0}, "vlaue: unknown key"),
        ({"type": "piecewise", "segments": [{"type": "hold"}, {"type": "hold"}]}, "until: is required"),
        (
            {
                "type": "piecewise",
                "segments": [
                    {"until": 2.0, "type": "hold"},
                    {"until": 1.0, "type": "hold"},
                    {"type": "hold"},
                ],
            },
            "must increase",
        ),
        ("sin(t)", "must be a trajectory table or a number"),
    ],
)
def test_bad_tables_are_rejected_in_one_line(table, fragment):
    with pytest.raises(ConfigError) as err:
        references.build(table, "tasks/x.toml: reference.y")
    message = str(err.value)
    assert fragment in message and "\n" not in message
