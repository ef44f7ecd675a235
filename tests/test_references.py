import dataclasses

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
        # a bare number is a hold: a non-finite one is rejected here, not built
        (float("inf"), "reference.y: its value is not finite at t = 0 s: inf"),
        (float("nan"), "reference.y: its value is not finite at t = 0 s: nan"),
    ],
)
def test_bad_tables_are_rejected_in_one_line(table, fragment):
    with pytest.raises(ConfigError) as err:
        references.build(table, "tasks/x.toml: reference.y")
    message = str(err.value)
    assert fragment in message and "\n" not in message


# --- multisine, minjerk, samples --------------------------------------------------------

MULTISINE = {
    "type": "multisine",
    "amplitudes": [0.6, 0.25, 0.1],
    "frequencies": [0.125, 0.375, 0.625],
    "phases_deg": [90.0, 90.0, 90.0],
    "offset": -0.95,
}
MINJERK = {"type": "minjerk", "from": 0.0, "to": -2.0, "at": 0.5, "duration": 2.0}


def _fd_check(traj, t, name, rtol=1e-5, atol=1e-6, h=1e-5):
    for order in (1, 2):
        fd = (traj.evaluate(t + h, order - 1) - traj.evaluate(t - h, order - 1)) / (2 * h)
        np.testing.assert_allclose(
            traj.evaluate(t, order), fd, rtol=rtol, atol=atol, err_msg=f"{name}: derivative of order {order}"
        )


def test_multisine_is_the_sum_of_its_sines_with_their_derivatives():
    traj = references.build(MULTISINE, "m")
    t = np.linspace(0.0, 8.0, 301)
    w = 2 * np.pi * np.array([0.125, 0.375, 0.625])[:, None]
    a = np.array([0.6, 0.25, 0.1])[:, None]
    np.testing.assert_allclose(traj.evaluate(t), (a * np.cos(w * t)).sum(0) - 0.95, atol=1e-12)
    np.testing.assert_allclose(traj.evaluate(t, 1), (-a * w * np.sin(w * t)).sum(0), atol=1e-12)
    np.testing.assert_allclose(traj.evaluate(t, 2), (-a * w**2 * np.cos(w * t)).sum(0), atol=1e-12)
    _fd_check(traj, t, "multisine")
    omegas = references.build(
        {**{k: v for k, v in MULTISINE.items() if k != "frequencies"}, "omegas": w[:, 0].tolist()}, "m"
    )
    np.testing.assert_allclose(omegas.evaluate(t), traj.evaluate(t), atol=1e-12)


def test_minjerk_closed_form_rest_to_rest():
    traj = references.build(MINJERK, "j")
    # before, at the ends and after: at rest on `from` / `to`
    for t, value in ((0.0, 0.0), (0.5, 0.0), (2.5, -2.0), (4.0, -2.0)):
        assert traj.evaluate(t) == pytest.approx(value)
        assert traj.evaluate(t, 1) == pytest.approx(0.0, abs=1e-12)
        assert traj.evaluate(t, 2) == pytest.approx(0.0, abs=1e-12)
    # the midpoint: half way, peak speed 15/8·Δ/D, zero acceleration
    assert traj.evaluate(1.5) == pytest.approx(-1.0)
    assert traj.evaluate(1.5, 1) == pytest.approx(15 / 8 * -2.0 / 2.0)
    assert traj.evaluate(1.5, 2) == pytest.approx(0.0, abs=1e-12)
    # peak acceleration 10/√3·Δ/D² at τ = (3 − √3)/6
    tau = (3 - np.sqrt(3)) / 6
    assert traj.evaluate(0.5 + 2.0 * tau, 2) == pytest.approx(10 / np.sqrt(3) * -2.0 / 4.0)
    t = np.linspace(0.0, 4.0, 401)
    _fd_check(traj, t[(np.abs(t - 0.5) > 1e-3) & (np.abs(t - 2.5) > 1e-3)], "minjerk")


def test_minjerk_segments_chain_in_a_piecewise_reference():
    table = {
        "type": "piecewise",
        "segments": [
            {"until": 3.0, **MINJERK},
            {"type": "minjerk", "from": -2.0, "to": 0.0, "at": 3.0, "duration": 1.0},
        ],
    }
    traj = references.build(table, "p")
    t = np.linspace(0.0, 5.0, 2001)
    y = traj.evaluate(t)
    assert np.max(np.abs(np.diff(y))) < 0.01  # continuous across the switch at t = 3 s
    assert traj.evaluate(5.0) == pytest.approx(0.0)


def _write_csv(path, t, columns, header=None):
    names = header or ["t", *columns]
    lines = ["# a comment line is skipped", ",".join(names)]
    lines += [",".join(repr(float(v)) for v in row) for row in zip(t, *columns.values(), strict=True)]
    path.write_text("\n".join(lines) + "\n")
    return path


def _samples(path, **extra):
    return {"type": "samples", "file": str(path), "column": "theta", **extra}


def test_samples_reproduce_a_quintic_polynomial_and_its_derivatives(tmp_path):
    # A not-a-knot spline of degree k reproduces every polynomial of degree ≤ k exactly
    t = np.linspace(0.0, 4.0, 41)
    p = np.polynomial.Polynomial([0.1, -0.5, 0.3, 0.2, -0.05, 0.004])
    path = _write_csv(tmp_path / "poly.csv", t, {"theta": p(t)})
    traj = references.build(_samples(path, ends="free"), "s")
    ts = np.linspace(0.01, 3.99, 97)  # off the knots
    for order in range(3):
        np.testing.assert_allclose(
            traj.evaluate(ts, order), p.deriv(order)(ts), atol=1e-9, err_msg=f"order {order}"
        )
    cubic = references.build(_samples(path, ends="free", interpolation="cubic"), "s")
    q = np.polynomial.Polynomial([0.1, -0.5, 0.3, 0.2])
    path3 = _write_csv(tmp_path / "cubic.csv", t, {"theta": q(t)})
    cubic = references.build(_samples(path3, ends="free", interpolation="cubic"), "s")
    np.testing.assert_allclose(cubic.evaluate(ts, 2), q.deriv(2)(ts), atol=1e-9)


@pytest.mark.parametrize("interpolation", ["quintic", "cubic"])
def test_samples_at_rest_ends_interpolate_and_hold(tmp_path, interpolation):
    # samples of a minimum-jerk move, at rest (velocity and acceleration 0) at both ends
    move = references.build({**MINJERK, "at": 0.0, "duration": 8.0}, "j")
    t = np.linspace(0.0, 8.0, 81)
    y = move.evaluate(t)
    path = _write_csv(tmp_path / "move.csv", t, {"theta": y})
    traj = references.build(_samples(path, interpolation=interpolation), "s")
    np.testing.assert_allclose(traj.evaluate(t), y, atol=1e-12)  # through every sample
    ts = np.linspace(0.05, 7.95, 80)
    for order, atol in ((0, 1e-6), (1, 1e-5), (2, 1e-3)):
        np.testing.assert_allclose(traj.evaluate(ts, order), move.evaluate(ts, order), atol=atol)
    _fd_check(traj, ts, f"samples {interpolation}", rtol=1e-4, atol=1e-5)
    # zero velocity (and, quintic, acceleration) at the ends: holding the end values
    # outside the samples keeps the derivatives continuous
    assert traj.evaluate(0.0, 1) == pytest.approx(0.0, abs=1e-12)
    assert traj.evaluate(8.0, 1) == pytest.approx(0.0, abs=1e-12)
    if interpolation == "quintic":
        assert traj.evaluate(8.0, 2) == pytest.approx(0.0, abs=1e-12)
    assert traj.evaluate(9.0) == pytest.approx(y[-1]) and traj.evaluate(-1.0) == pytest.approx(y[0])
    assert traj.evaluate(9.0, 1) == 0.0 and traj.evaluate(9.0, 2) == 0.0


def test_samples_from_npz_scale_and_offset(tmp_path):
    t = np.linspace(0.0, 2.0, 21)
    deg = 30.0 * np.sin(np.pi * t) ** 2
    path = tmp_path / "move.npz"
    np.savez(path, time=t, theta=deg)
    traj = references.build(_samples(path, time_column="time", scale=np.pi / 180, offset=0.5), "s")
    np.testing.assert_allclose(traj.evaluate(t), np.radians(deg) + 0.5, atol=1e-12)
    csv_twin = _write_csv(tmp_path / "move.csv", t, {"theta": deg}, header=["time", "theta"])
    twin = references.build(_samples(csv_twin, time_column="time", scale=np.pi / 180, offset=0.5), "s")
    ts = np.linspace(0.0, 2.0, 57)
    for order in range(3):
        np.testing.assert_allclose(traj.evaluate(ts, order), twin.evaluate(ts, order), atol=1e-9)
    # equal data compare equal (the spline itself takes no part); the source tells them apart
    assert traj == dataclasses.replace(twin, source=traj.source) and traj != twin


def test_samples_file_is_relative_to_the_task_file(tmp_path, monkeypatch):
    from ilc_mj.config import load_task

    folder = tmp_path / "mine"
    (folder / "data").mkdir(parents=True)
    t = np.linspace(0.0, 1.0, 11)
    _write_csv(folder / "data" / "move.csv", t, {"theta": 0.2 * t**2 * (3 - 2 * t)})
    (folder / "move.toml").write_text(
        'plant = "srv02_rigid"\nhorizon_steps = 500\ntolerance_deg = 1.0\n'
        '[reference]\nservo_angle = { type = "samples", file = "data/move.csv", column = "theta" }\n'
    )
    monkeypatch.chdir(tmp_path)  # not the task's folder
    spec = load_task(folder / "move.toml")
    assert spec.reference["servo_angle"].evaluate(1.0) == pytest.approx(0.2)
    assert spec.reference["servo_angle"].source == f"{folder / 'data' / 'move.csv'}:theta"


def _bad_files(tmp_path):
    t = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    y = [0.0] * 7
    cases = {}
    p = tmp_path / "repeat.csv"
    _write_csv(p, [0.0, 0.1, 0.2, 0.2, 0.4, 0.5, 0.6], {"theta": y})
    cases["repeat"] = (_samples(p), "time_column: 't' in", "must increase strictly: 0.2 at line 6 after 0.2")
    p = tmp_path / "nan.csv"
    _write_csv(p, t, {"theta": [0.0, 0.0, float("nan"), 0.0, 0.0, 0.0, 0.0]})
    cases["nan"] = (_samples(p), "column: 'theta'", "is not finite at line 5: nan")
    p = tmp_path / "ok.csv"
    _write_csv(p, t, {"theta": y})
    cases["column"] = ({**_samples(p), "column": "angle"}, "column: no column 'angle'", "(columns: t, theta)")
    cases["time"] = (_samples(p, time_column="time"), "time_column: no column 'time'", "columns: t, theta")
    cases["missing"] = (_samples(tmp_path / "none.csv"), "file: cannot read", "No such file")
    cases["suffix"] = (_samples(tmp_path / "data.txt"), "file: must be a .csv or .npz", "data.txt")
    cases["interp"] = (_samples(p, interpolation="linear"), "interpolation: must be one of", "'linear'")
    cases["ends"] = (_samples(p, ends="open"), "ends: must be one of rest, free", "'open'")
    cases["nocolumn"] = ({"type": "samples", "file": str(p)}, "column: is required", "")
    short = tmp_path / "short.csv"
    _write_csv(short, t[:4], {"theta": y[:4]})
    cases["short"] = (_samples(short), "file:", "needs 6 samples or more, got 4")
    text = tmp_path / "text.csv"
    text.write_text("t,theta\n0.0,0.0\n0.1,abc\n")
    cases["text"] = (_samples(text), "file:", "line 3: not a number")
    ragged = tmp_path / "ragged.csv"
    ragged.write_text("t,theta\n0.0,0.0\n0.1\n")
    cases["ragged"] = (_samples(ragged), "file:", "line 3: 1 values, the header names 2")
    twice = tmp_path / "twice.csv"
    twice.write_text("t,t\n0.0,0.0\n")
    cases["twice"] = (_samples(twice), "file:", "must name every column once")
    npz = tmp_path / "bad.npz"
    np.savez(npz, t=np.zeros((3, 2)), theta=np.zeros(3))
    cases["npz2d"] = (_samples(npz), "file:", "array 't' must be 1-D")
    broken = tmp_path / "broken.npz"
    broken.write_bytes(b"PK\x03\x04 not a zip")
    cases["broken"] = (_samples(broken), "file: cannot read", "broken.npz")
    return cases


def test_bad_sample_files_are_one_line_errors_naming_key_and_value(tmp_path):
    for name, (table, key_part, fragment) in _bad_files(tmp_path).items():
        with pytest.raises(ConfigError) as err:
            references.build(table, "tasks/x.toml: reference.servo_angle")
        message = str(err.value)
        assert message.startswith("tasks/x.toml: reference.servo_angle: "), (name, message)
        assert key_part in message and fragment in message and "\n" not in message, (name, message)


@pytest.mark.parametrize(
    "table, fragment",
    [
        ({"type": "multisine", "amplitudes": [1.0], "frequencies": [0.1, 0.2]}, "must have 1 entries"),
        ({"type": "multisine", "amplitudes": [1.0]}, "exactly one of 'frequencies'"),
        ({"type": "multisine", "amplitudes": [], "omegas": []}, "amplitudes: must be a non-empty list"),
        ({"type": "multisine", "amplitudes": [1.0], "omegas": [-1.0]}, "omegas: must be > 0"),
        ({"type": "minjerk", "from": 0.0, "to": 1.0}, "duration: is required"),
        ({"type": "minjerk", "from": 0.0, "to": 1.0, "duration": 0.0}, "duration: must be > 0"),
        ({"type": "minjerk", "to": 1.0, "duration": 1.0}, "from: is required"),
    ],
)
def test_bad_multisine_and_minjerk_tables(table, fragment):
    with pytest.raises(ConfigError) as err:
        references.build(table, "tasks/x.toml: reference.y")
    assert fragment in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize(
    "table",
    [
        {"type": "sine", "amplitude": 0.6, "frequency": 0.1, "offset": 1.0, "fade_in": 5.0},
        {**MULTISINE, "fade_in": 2.0},
    ],
    ids=["sine", "multisine"],
)
def test_fade_in_starts_at_rest_and_is_the_oscillation_after_it(table):
    faded = references.build(table, "f")
    plain = references.build({k: v for k, v in table.items() if k != "fade_in"}, "p")
    offset = table.get("offset", 0.0)
    assert faded.evaluate(0.0) == pytest.approx(offset)  # at rest at the offset
    assert faded.evaluate(0.0, 1) == pytest.approx(0.0, abs=1e-12)
    assert faded.evaluate(0.0, 2) == pytest.approx(0.0, abs=1e-12)
    after = np.linspace(table["fade_in"], 20.0, 50)
    for order in range(3):
        np.testing.assert_allclose(faded.evaluate(after, order), plain.evaluate(after, order), atol=1e-12)
    t = np.linspace(0.01, 20.0, 400)
    _fd_check(faded, t[np.abs(t - table["fade_in"]) > 1e-3], "fade_in")
    # in between: the oscillation times the minimum-jerk ramp, the offset outside it
    ramp = references.build({"type": "minjerk", "from": 0.0, "to": 1.0, "duration": table["fade_in"]}, "r")
    inside = np.linspace(0.0, table["fade_in"], 30)
    expected = offset + ramp.evaluate(inside) * (plain.evaluate(inside) - offset)
    np.testing.assert_allclose(faded.evaluate(inside), expected, atol=1e-12)


def test_fade_in_must_be_positive():
    with pytest.raises(ConfigError, match="fade_in: must be > 0"):
        references.build({"type": "sine", "amplitude": 1.0, "omega": 1.0, "fade_in": 0.0}, "f")
