"""Fault injection (issue 14, items 2-12): every bad input, failed write and interrupt ends
in one line naming what was wrong and where, with the documented exit code (2 bad input,
1 run failure, 130/143 interrupted), no traceback, and no finished trial lost."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ilc_mj import cli
from ilc_mj.config import load_task
from ilc_mj.errors import ConfigError

TASK = "srv02_rigid/sine"
SHORT = ["--set", "horizon_steps=200", "-k", "2"]  # a run of 2 trials of 0.4 s

GOOD = """
plant = "srv02_rigid"
control_timestep = 0.002
horizon_steps = 100
tolerance_deg = 0.6
[reference.servo_angle]
type = "sine"
amplitude = 1.0
frequency = 0.125
[controllers.pd]
law = "pd"
"""

DRONE = """
plant = "qdrone"
horizon_steps = 100
tolerance = 0.05
[reference]
z = 1.0
"""


def write(tmp_path, text: str, name: str = "case.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_line(err: str, *fragments: str) -> str:
    """Asserts ``err`` is one ``ilc-mj:`` line holding every fragment; returns it."""
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ilc-mj: "), err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


# --- item 8: task files that are not UTF-8 TOML, or nested too deep ---------------------


@pytest.mark.parametrize(
    "content",
    [
        'plant = "srv02_rigid"\n'.encode("utf-16"),
        'title = "caf\xe9"\nplant = "srv02_rigid"\n'.encode("latin-1"),
        bytes(range(256)),
        ("x = " + "[" * 50_000 + "]" * 50_000 + "\n").encode(),
    ],
    ids=["utf16", "latin1", "binary", "nested"],
)
def test_unreadable_task_file_is_one_line_exit_2(tmp_path, capsys, content):
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    with pytest.raises(ConfigError, match="bad.toml"):
        load_task(path)
    code, _, err = run_cli(capsys, "show", path)
    assert code == 2
    one_line(err, "bad.toml")


# --- item 6: a key set and keys inside it set too --------------------------------------


@pytest.mark.parametrize(
    "sets",
    [["deadzone=false", "deadzone.b_r=0.3"], ["deadzone.b_r=0.3", "deadzone=false"]],
    ids=["value-then-inner", "inner-then-value"],
)
def test_set_a_key_and_inside_it_is_one_line(capsys, sets):
    code, _, err = run_cli(capsys, "show", "srv02_flex/sine", *(x for s in sets for x in ("--set", s)))
    assert code == 2
    one_line(err, "--set", "deadzone")


# --- item 4: non-finite numbers --------------------------------------------------------


@pytest.mark.parametrize(
    "override, key",
    [
        ({"tolerance_deg": float("inf")}, "tolerance_deg"),
        ({"tolerance_deg": float("nan")}, "tolerance_deg"),
        ({"reference.servo_angle": float("nan")}, "reference.servo_angle"),
        ({"reference.servo_angle": float("inf")}, "reference.servo_angle"),
        # finite parameters whose value overflows
        (
            {
                "reference.servo_angle.amplitude": 1e308,
                "reference.servo_angle.offset": 1e308,
                "reference.servo_angle.phase_deg": 90.0,
            },
            "reference.servo_angle",
        ),
        ({"reference.servo_angle.frequency": 1e306}, "reference.servo_angle"),
        ({"controllers.pd.gamma": float("inf")}, "controllers.pd.gamma"),
        ({"open_loop.servo_voltage": float("nan")}, "open_loop.servo_voltage"),
    ],
)
def test_non_finite_input_is_a_config_error(tmp_path, override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_task(write(tmp_path, GOOD), **override)


@pytest.mark.parametrize(
    "table, key",
    [
        ('type = "payload"\nbody = "qdrone"\nmass = inf', "disturbances[0].mass"),
        ('type = "payload"\nbody = "qdrone"\nmass = nan', "disturbances[0].mass"),
        ('type = "actuator_gain"\nactuator = "rotor_1"\nscale = inf', "disturbances[0].scale"),
        ('type = "force"\nbody = "qdrone"\nx = nan', "disturbances[0].x"),
    ],
)
def test_non_finite_disturbance_is_a_config_error(tmp_path, table, key):
    path = write(tmp_path, DRONE + f"[[disturbances]]\n{table}\n")
    with pytest.raises(ConfigError, match=key.replace(".", r"\.").replace("[", r"\[").replace("]", r"\]")):
        load_task(path)


# --- item 10: what a task file may not say ---------------------------------------------


def test_disabled_disturbance_is_still_validated(tmp_path):
    path = write(
        tmp_path, DRONE + '[[disturbances]]\ntype = "payload"\nbody = "nobody"\nmass = 0.1\nenabled = false\n'
    )
    with pytest.raises(ConfigError, match=r"disturbances\[0\]\.body: unknown body 'nobody'"):
        load_task(path)
    path = write(
        tmp_path, DRONE + '[[disturbances]]\ntype = "payload"\nbody = "qdrone"\nmass = -1\nenabled = false\n'
    )
    with pytest.raises(ConfigError, match=r"disturbances\[0\]\.mass"):
        load_task(path)


def test_drone_task_rejects_tolerance_in_degrees(tmp_path):
    text = DRONE.replace("tolerance = 0.05", "tolerance_deg = 3")
    with pytest.raises(ConfigError, match="case.toml: tolerance_deg: only where every output is an angle"):
        load_task(write(tmp_path, text))
    with pytest.raises(ConfigError, match="tolerance_deg"):
        load_task("qdrone/x", tolerance_deg=3.0)
    assert load_task("gimbal/roll", tolerance_deg=3.0).tolerance == pytest.approx(np.radians(3.0))


@pytest.mark.parametrize(
    "actuators, message",
    [([], "is empty"), (["servo_voltage", "servo_voltage"], "'servo_voltage' twice")],
)
def test_deadzone_actuators_empty_or_twice(actuators, message):
    with pytest.raises(ConfigError, match=f"deadzone.actuators: .*{message}"):
        load_task("srv02_flex/sine", **{"deadzone.actuators": actuators})


# --- item 9: controller names are file names -------------------------------------------


@pytest.mark.parametrize("name", ["..", "../up", "a/b", "x\x07y", "-dash", "n" * 65, ""])
def test_unsafe_controller_name_is_a_config_error(tmp_path, name):
    text = GOOD.replace("[controllers.pd]", f"[controllers.{json.dumps(name)}]")
    with pytest.raises(ConfigError, match="case.toml: controllers.*controller names are file names"):
        load_task(write(tmp_path, text))


def test_unsafe_controller_name_from_set_writes_nothing(tmp_path, capsys):
    code, _, err = run_cli(
        capsys, "run", TASK, "-c", "../../x", "--set", "controllers.../../x.law=pd", "--out", tmp_path / "o"
    )
    assert code == 2
    one_line(err)
    assert not list(tmp_path.rglob("*.json"))


# --- item 12: the Python API's numbers -------------------------------------------------


def test_numpy_integers_are_integers():
    spec = load_task(TASK, horizon_steps=np.int64(200), **{"controllers.pd.iterations": np.int32(3)})
    assert spec.horizon_steps == 200 and type(spec.horizon_steps) is int
    assert spec.controllers["pd"].iterations == 3
    assert load_task("srv02_rigid/sine", **{"controllers.pd.gamma": np.float32(0.5)}).controllers[
        "pd"
    ].gains.gamma == pytest.approx(0.5)
