"""The task-file loader (ilc_mj/config.py) as a user meets it, pinned closely enough that
a changed message, bound, default or source label fails a test (issue 14, mutation
testing: `make mutation MUTATE='ilc_mj.config.*'`).

Every error case is a (bad input, whole message) row: the message is what a user reads,
one line naming the file, the key and the value. No physics runs here: tasks are loaded
and validated only (100 samples of 2 ms), so the file takes well under a second.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import shutil
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pytest

from ilc_mj import config
from ilc_mj.config import (
    LAW_DEFAULT,
    OVERRIDE,
    Layer,
    TaskLayers,
    condition_note,
    condition_overrides,
    condition_sets,
    controller_overrides,
    describe_task,
    load_task,
    merge_layers,
    parse_set,
    read_layers,
    read_toml,
    robustness_plan,
    task_names,
    task_path,
)
from ilc_mj.control.registry import get_law, law_names
from ilc_mj.env import references
from ilc_mj.env.conditions import format_conditions
from ilc_mj.errors import ConfigError, UnknownTaskError
from ilc_mj.plants import nominal_keyframe
from ilc_mj.resources import tasks_dir

#: a rigid-arm task of our own (outside the catalogue): one controller, none shared
BASE = """
plant = "srv02_rigid"
control_timestep = 0.002
horizon_steps = 100
tolerance_deg = 0.6
shared_controllers = []
[reference.servo_angle]
type = "sine"
amplitude = 1.0
frequency = 0.125
[controllers.mine]
law = "pd"
"""

#: a drone task of our own: its outputs are not all angles
DRONE = """
plant = "qdrone"
horizon_steps = 100
tolerance = 0.05
shared_controllers = []
[reference]
z = 1.0
[controllers.mine]
law = "drone_ilc"
"""

PAYLOAD = {"type": "payload", "body": "bar", "mass": 0.1}
INPUT = {"type": "input", "actuator": "servo_voltage", "signal": 1.0}


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("tasks")
    out = {}
    for name, text in (("base", BASE), ("drone", DRONE)):
        out[name] = folder / f"{name}.toml"
        out[name].write_text(text)
    return out


def error(path: Path, **overrides) -> str:
    """The one-line message loading ``path`` with ``overrides`` raises, the file as {f}."""
    with pytest.raises(ConfigError) as err:
        load_task(path, **overrides)
    text = str(err.value)
    assert "\n" not in text, text
    return text.replace(str(path), "{f}")


# --- every error of a task file: (overrides, whole message) ----------------------------

LAWS = ", ".join(law_names())
TYPES = ", ".join(references.TYPES)
NAME_RULE = (
    "controller names are file names: letters, digits, _ and - (starting with a letter or digit), "
    "at most 64 characters, got"
)

RIGID_ERRORS = [
    (
        {"plant": "srv03"},
        "{f}: plant: unknown plant 'srv03' (known: gimbal, qdrone, srv02_flex, srv02_rigid)",
    ),
    ({"title": 3}, "{f}: title: must be a string, got 3"),
    ({"thesis": 3}, "{f}: thesis: must be a string, got 3"),
    ({"description": 3}, "{f}: description: must be a string, got 3"),
    (
        {"horizon": 3},
        "{f}: horizon: unknown key (allowed: conditions, control_timestep, controllers, "
        "deadzone, description, disturbances, horizon_steps, model, open_loop, plant, reference, sensing, "
        "thesis, title, tolerance, tolerance_deg)",
    ),
    ({"control_timestep": 0}, "{f}: control_timestep: must be a number in (0, 1] s, got 0"),
    ({"control_timestep": 1.0000001}, "{f}: control_timestep: must be a number in (0, 1] s, got 1.0000001"),
    ({"control_timestep": True}, "{f}: control_timestep: must be a number in (0, 1] s, got True"),
    ({"control_timestep": "x"}, "{f}: control_timestep: must be a number in (0, 1] s, got 'x'"),
    ({"horizon_steps": 0}, "{f}: horizon_steps: must be an integer in [1, 10000000], got 0"),
    ({"horizon_steps": 10_000_001}, "{f}: horizon_steps: must be an integer in [1, 10000000], got 10000001"),
    ({"horizon_steps": 1.0}, "{f}: horizon_steps: must be an integer in [1, 10000000], got 1.0"),
    ({"horizon_steps": True}, "{f}: horizon_steps: must be an integer in [1, 10000000], got True"),
    ({"model.nope": 1}, "{f}: model.nope: unknown key (allowed: coulomb_friction)"),
    ({"sensing.encoder_counts": 1}, "{f}: sensing.encoder_counts: must be >= 2, got 1"),
    ({"reference": 3}, "{f}: reference: must be a table, got 3"),
    ({"reference.theta": 1.0}, "{f}: reference.theta: unknown key (allowed: servo_angle)"),
    ({"open_loop": 3}, "{f}: open_loop: must be a table, got 3"),
    ({"open_loop.motor": 1.0}, "{f}: open_loop.motor: unknown key (allowed: servo_voltage)"),
    # finite at every sample, derivatives of the reference too
    (
        {"reference.servo_angle": math.nan},
        "{f}: reference.servo_angle: its value is not finite at t = 0 s: nan",
    ),
    (
        {"open_loop.servo_voltage": -math.inf},
        "{f}: open_loop.servo_voltage: its value is not finite at t = 0 s: -inf",
    ),
    (
        {"reference.servo_angle.amplitude": 1e300, "reference.servo_angle.frequency": 1e10},
        "{f}: reference.servo_angle: its rate is not finite at t = 0 s: inf",
    ),
    (
        {
            "reference.servo_angle": {
                "type": "piecewise",
                "segments": [
                    {"type": "hold", "value": 0.0, "until": 0.05},
                    {"type": "sine", "amplitude": 1e300, "frequency": 1e4, "phase_deg": 90.0},
                ],
            }
        },
        "{f}: reference.servo_angle: its acceleration is not finite at t = 0.052 s: -inf",
    ),
    (  # A·ω² overflows to inf, times sin(0) = 0: numpy's "invalid value" (no warning shown)
        {"reference.servo_angle.amplitude": 1e300, "reference.servo_angle.frequency": 1e4},
        "{f}: reference.servo_angle: its acceleration is not finite at t = 0 s: nan",
    ),
    (
        {"reference.servo_angle.frequency": 1e306},
        "{f}: reference.servo_angle: its acceleration overflows (a parameter too large)",
    ),
    # the dead-zone
    ({"deadzone.actuators": []}, "{f}: deadzone.actuators: is empty: name the actuators it acts on"),
    (
        {"deadzone.actuators": ["servo_voltage", "servo_voltage"]},
        "{f}: deadzone.actuators: lists 'servo_voltage' twice, got ['servo_voltage', 'servo_voltage']",
    ),
    (
        {"deadzone.actuators": ["motor"]},
        "{f}: deadzone.actuators: unknown actuator 'motor' (known: servo_voltage)",
    ),
    (
        {"deadzone.actuators": ["servo_voltage"], "deadzone.enabled": False, "deadzone.b_r": -1.0},
        "{f}: deadzone.b_r: must be >= 0.0, got -1.0",
    ),
    # disturbances
    ({"disturbances": 3}, "{f}: disturbances: must be an array of tables, got 3"),
    ({"disturbances": [3]}, "{f}: disturbances[0]: must be a table, got 3"),
    (
        {"disturbances": [PAYLOAD, {"type": "wind"}]},
        "{f}: disturbances[1].type: unknown disturbance type 'wind' "
        "(known: input, force, payload, actuator_gain)",
    ),
    (
        {"disturbances": [{"type": ["input"]}]},
        "{f}: disturbances[0].type: unknown disturbance type ['input'] (known: input, force, payload, "
        "actuator_gain)",
    ),
    (
        {"disturbances": [{**INPUT, "mass": 1.0}]},
        "{f}: disturbances[0].mass: unknown key (allowed: actuator, enabled, note, signal, type)",
    ),
    (
        {"disturbances": [{**PAYLOAD, "enabled": 1}]},
        "{f}: disturbances[0].enabled: must be true or false, got 1",
    ),
    ({"disturbances": [{**PAYLOAD, "note": 1}]}, "{f}: disturbances[0].note: must be a string, got 1"),
    (
        {"disturbances": [{**INPUT, "actuator": 3}]},
        "{f}: disturbances[0].actuator: must name an actuator, got 3",
    ),
    ({"disturbances": [{**PAYLOAD, "body": None}]}, "{f}: disturbances[0].body: must name a body, got None"),
    (
        {"disturbances": [{**INPUT, "actuator": "motor"}]},
        "{f}: disturbances[0].actuator: unknown actuator 'motor' (known: servo_voltage)",
    ),
    (
        {"disturbances": [{"type": "actuator_gain", "actuator": "motor", "scale": 0.5}]},
        "{f}: disturbances[0].actuator: unknown actuator 'motor' (known: servo_voltage)",
    ),
    (
        {"disturbances": [{**PAYLOAD, "body": "tip"}]},
        "{f}: disturbances[0].body: unknown body 'tip' (known: hub, bar)",
    ),
    (
        {"disturbances": [{"type": "force", "body": "tip", "x": 1.0}]},
        "{f}: disturbances[0].body: unknown body 'tip' (known: hub, bar)",
    ),
    (
        {"disturbances": [{"type": "input", "actuator": "servo_voltage"}]},
        "{f}: disturbances[0].signal: is required",
    ),
    (
        {"disturbances": [{"type": "force", "body": "bar"}]},
        "{f}: disturbances[0]: a force needs at least one of x, y, z",
    ),
    (
        {"disturbances": [{**PAYLOAD, "mass": 0}]},
        "{f}: disturbances[0].mass: must be a number > 0 and finite, got 0",
    ),
    (
        {"disturbances": [{**PAYLOAD, "mass": math.inf}]},
        "{f}: disturbances[0].mass: must be a number > 0 and finite, got inf",
    ),
    (
        {"disturbances": [{**PAYLOAD, "mass": True}]},
        "{f}: disturbances[0].mass: must be a number > 0 and finite, got True",
    ),
    (
        {"disturbances": [{"type": "actuator_gain", "actuator": "servo_voltage"}]},
        "{f}: disturbances[0].scale: must be a number > 0 and finite, got None",
    ),
    (
        {"disturbances": [{**INPUT, "signal": math.nan}]},
        "{f}: disturbances[0].signal: its value is not finite at t = 0 s: nan",
    ),
    (
        {"disturbances": [{**INPUT, "signal": {"type": "sine", "amplitude": 1.0}}]},
        "{f}: disturbances[0].signal: frequency: give exactly one of 'frequency' (Hz) or 'omega' (rad/s)",
    ),
    (
        {"disturbances": [{"type": "force", "body": "bar", "z": {"type": "cosine"}}]},
        f"{{f}}: disturbances[0].z: type: unknown trajectory type 'cosine' (known: {TYPES})",
    ),
    (
        {"disturbances": [{"type": "force", "body": "bar", "y": math.inf}]},
        "{f}: disturbances[0].y: its value is not finite at t = 0 s: inf",
    ),
    # a disabled disturbance is validated all the same
    (
        {"disturbances": [{**INPUT, "enabled": False, "actuator": "motor"}]},
        "{f}: disturbances[0].actuator: unknown actuator 'motor' (known: servo_voltage)",
    ),
    # tolerances
    ({"tolerance_deg": 0}, "{f}: tolerance_deg: must be a number > 0 and finite, got 0"),
    ({"tolerance_deg": math.inf}, "{f}: tolerance_deg: must be a number > 0 and finite, got inf"),
    ({"tolerance_deg": math.nan}, "{f}: tolerance_deg: must be a number > 0 and finite, got nan"),
    # > 0 in degrees but 0 once in radians: a tolerance no run can meet
    ({"tolerance_deg": 5e-324}, "{f}: tolerance_deg: must be a number > 0 and finite, got 5e-324"),
    ({"tolerance_deg": "x"}, "{f}: tolerance_deg: must be a number > 0 and finite, got 'x'"),
    ({"tolerance_deg": False}, "{f}: tolerance_deg: must be a number > 0 and finite, got False"),
    ({"tolerance": -1e-9}, "{f}: tolerance: must be a number > 0 and finite, got -1e-09"),
    # controllers
    ({"controllers": 3}, "{f}: controllers: must be a table, got 3"),
    ({"controllers.mine": 3}, "{f}: controllers.mine: must be a table, got 3"),
    (
        {"controllers.mine.law": "pdd"},
        f"{{f}}: controllers.mine.law: unknown law 'pdd' (known: {LAWS}; closest: pd, qpd)",
    ),
    (
        {"controllers.mine.law": "gimbal_inv"},  # the 3 closest of 4
        f"{{f}}: controllers.mine.law: unknown law 'gimbal_inv' (known: {LAWS}; "
        "closest: gimbal_ilc, gimbal_inversion, gimbal_gradient)",
    ),
    ({"controllers.mine.law": 3}, f"{{f}}: controllers.mine.law: unknown law 3 (known: {LAWS})"),
    (
        {"controllers.mine.law": "zzzzzz"},
        f"{{f}}: controllers.mine.law: unknown law 'zzzzzz' (known: {LAWS})",
    ),
    (
        {"controllers.mine.law": "nomodule:"},
        "{f}: controllers.mine.law: law 'nomodule:': expected package.module:Name",
    ),
    (
        {"controllers.mine.law": "drone_ilc"},
        "{f}: controllers.mine.law: law 'drone_ilc' applies to qdrone, not to plant 'srv02_rigid'",
    ),
    ({"controllers.mine.gamma": -1}, "{f}: controllers.mine.gamma: must be > 0.0, got -1.0"),
    ({"controllers.mine.iterations": 0}, "{f}: controllers.mine.iterations: must be an integer >= 1, got 0"),
    (
        {"controllers.mine.iterations": 1.0},
        "{f}: controllers.mine.iterations: must be an integer >= 1, got 1.0",
    ),
    (
        {"controllers.mine.iterations": True},
        "{f}: controllers.mine.iterations: must be an integer >= 1, got True",
    ),
    ({"controllers.mine.table": 3}, "{f}: controllers.mine.table: must be a string, got 3"),
    (
        {"controllers.mine.thesis": 3},
        "{f}: controllers.mine.thesis: must be a table of finite numbers and strings, got 3",
    ),
    (
        {"controllers.mine.thesis.x": math.nan},
        "{f}: controllers.mine.thesis: must be a table of finite numbers and strings, got {'x': nan}",
    ),
    (
        {"controllers.mine.thesis.x": True},
        "{f}: controllers.mine.thesis: must be a table of finite numbers and strings, got {'x': True}",
    ),
    (
        {"controllers.mine.thesis.x": [1]},
        "{f}: controllers.mine.thesis: must be a table of finite numbers and strings, got {'x': [1]}",
    ),
    ({"controllers.mine.baseline": 1}, "{f}: controllers.mine.baseline: must be true or false, got 1"),
    (
        {"controllers.mine.tolerance": 0.01, "controllers.mine.tolerance_deg": 0.5},
        "{f}: controllers.mine.tolerance: give 'tolerance' or 'tolerance_deg', not both",
    ),
    (
        {"controllers.mine.tolerance": 0},
        "{f}: controllers.mine.tolerance: must be a number > 0 and finite, got 0",
    ),
    ({"controllers.mine.expect": 3}, "{f}: controllers.mine.expect: must be a table, got 3"),
    (
        {"controllers.mine.expect.converged_within": 0},
        "{f}: controllers.mine.expect.converged_within: must be >= 1, got 0",
    ),
    (
        {"controllers.mine.expect.tolerance": 0.1},
        "{f}: controllers.mine.expect.converged_within: is required",
    ),
    (
        {"controllers.mine.expect.converged_within": 3, "controllers.mine.expect.tolerance_deg": -1},
        "{f}: controllers.mine.expect.tolerance_deg: must be a number > 0 and finite, got -1",
    ),
    (
        {
            "controllers.mine.expect.converged_within": 3,
            "controllers.mine.expect.tolerance_deg": 1,
            "controllers.mine.expect.tolerance": 1,
        },
        "{f}: controllers.mine.expect.tolerance: give 'tolerance' or 'tolerance_deg', not both",
    ),
    ({"controllers.a/b.law": "pd"}, f"{{f}}: controllers.a/b: {NAME_RULE} 'a/b'"),
    ({"controllers._x.law": "pd"}, f"{{f}}: controllers._x: {NAME_RULE} '_x'"),
    ({f"controllers.{'a' * 65}.law": "pd"}, f"{{f}}: controllers.{'a' * 65}: {NAME_RULE} '{'a' * 65}'"),
    # overrides
    ({"controllers..law": "pd"}, "--set: controllers..law: empty part in a dotted key"),
    (
        {"deadzone": False, "deadzone.b_r": 0.3},
        "--set: deadzone.b_r: deadzone is also set to <object>: set deadzone or keys inside it, not both",
    ),
    (
        {"controllers.mine.gamma": 0.5, "controllers.mine": 1},
        "--set: controllers.mine: keys inside controllers.mine are also set: set controllers.mine or keys "
        "inside it, not both",
    ),
    (
        {"controllers.mine": 1, "controllers.mine.gamma.x": 0.5},
        "--set: controllers.mine.gamma.x: controllers.mine is also set to 1: set controllers.mine or keys "
        "inside it, not both",
    ),
]


@pytest.mark.filterwarnings("error")  # one line: no numpy overflow warning beside it
@pytest.mark.parametrize(
    "overrides, message", RIGID_ERRORS, ids=[m.split(": ", 2)[1] for _, m in RIGID_ERRORS]
)
def test_every_error_is_one_line_naming_file_key_and_value(files, overrides, message):
    text = error(files["base"], **overrides)
    if "<object>" in message:  # the marker of a removed key has no stable repr
        head, tail = message.split("<object>")
        assert text.startswith(head) and text.endswith(tail), text
    else:
        assert text == message


DRONE_ERRORS = [
    (
        {"deadzone.actuators": ["motor"]},
        "{f}: deadzone.actuators: unknown actuator 'motor' (known: rotor_1, rotor_2, rotor_3, rotor_4)",
    ),
    (
        {"open_loop.rotor_2": {"type": "cosine"}},
        f"{{f}}: open_loop.rotor_2: type: unknown trajectory type 'cosine' (known: {TYPES})",
    ),
    (
        {"tolerance_deg": 1.0},
        "{f}: tolerance_deg: only where every output is an angle (not every one is here); "
        "use 'tolerance', got 1.0",
    ),
    (
        {"controllers.mine.tolerance_deg": 2.0},
        "{f}: controllers.mine.tolerance_deg: only where every output is an angle (not every one is here); "
        "use 'tolerance', got 2.0",
    ),
    ({"tolerance": None}, "{f}: tolerance: must be a number > 0 and finite, got None"),
    (
        {"disturbances": [{"type": "force", "body": "rotor", "z": 1.0}]},
        "{f}: disturbances[0].body: unknown body 'rotor' (known: qdrone)",
    ),
    (
        {"controllers.mine.law": "pd"},
        "{f}: controllers.mine.law: law 'pd' applies to srv02_rigid, srv02_flex, not to plant 'qdrone'",
    ),
]


@pytest.mark.parametrize("overrides, message", DRONE_ERRORS)
def test_drone_errors(files, overrides, message):
    assert error(files["drone"], **overrides) == message


def test_a_tolerance_is_required(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text(DRONE.replace("tolerance = 0.05\n", ""))
    assert error(path) == "{f}: tolerance: is required"


# --- the values a valid file gives -----------------------------------------------------


def test_defaults_of_a_minimal_task(files):
    spec = load_task(files["base"])
    assert (spec.name, spec.source, spec.plant) == ("base", str(files["base"]), "srv02_rigid")
    assert (spec.title, spec.thesis, spec.description) == ("base", "", "")
    assert spec.control_timestep == 0.002 and type(spec.control_timestep) is float
    assert spec.horizon_steps == 100 and type(spec.horizon_steps) is int
    assert spec.tolerance == math.radians(0.6)
    assert spec.deadzone is None and spec.disturbances == () and spec.conditions is None
    assert spec.outputs == ("servo_angle",) and spec.angular == (True,)
    assert spec.layers == ("tasks/srv02_rigid/defaults.toml", str(files["base"]))
    mine = spec.controllers["mine"]
    assert list(spec.controllers) == ["mine"]
    assert (mine.name, mine.law, mine.iterations, mine.table, mine.baseline) == ("mine", "pd", 10, "", False)
    assert mine.tolerance == spec.tolerance and mine.expect is None and dict(mine.thesis) == {}
    where = str(files["base"])
    assert dict(mine.sources) == {
        "gamma": LAW_DEFAULT,
        "r": LAW_DEFAULT,
        "law": where,
        "iterations": "default (10)",
        "tolerance": f"the task's tolerance ({where})",
        "table": "default",
        "baseline": "default",
        "expect": "none",
        "thesis": "none",
    }


def test_values_and_sources_of_a_full_controller(files):
    where = str(files["base"])
    spec = load_task(
        files["base"],
        title="T",
        thesis="§3",
        description="d",
        control_timestep=1.0,
        horizon_steps=np.int64(3),
        tolerance=np.float64(0.01),
        **{
            "controllers.mine.gamma": 0.5,
            "controllers.mine.iterations": np.int64(2),
            "controllers.mine.tolerance_deg": 2.0,
            "controllers.mine.table": "3.2",
            "controllers.mine.baseline": True,
            "controllers.mine.thesis": {"max_error_deg": 0.6, "claim": "x"},
            "controllers.mine.expect": {"converged_within": 2, "monotone_iterations": 1},
        },
    )
    assert (spec.title, spec.thesis, spec.description) == ("T", "§3", "d")
    assert (spec.control_timestep, spec.horizon_steps, spec.tolerance) == (1.0, 3, 0.01)
    assert type(spec.horizon_steps) is int
    mine = spec.controllers["mine"]
    assert (mine.gains.gamma, mine.iterations, mine.table, mine.baseline) == (0.5, 2, "3.2", True)
    assert type(mine.iterations) is int
    assert mine.tolerance == math.radians(2.0)
    assert (mine.expect.converged_within, mine.expect.monotone_iterations) == (2, 1)
    assert mine.expect.tolerance == mine.tolerance  # expect's tolerance defaults to the controller's
    assert dict(mine.thesis) == {"max_error_deg": 0.6, "claim": "x"}
    for key in ("gamma", "law", "iterations", "tolerance", "table", "baseline", "expect", "thesis"):
        assert mine.sources[key] == (OVERRIDE if key != "law" else where), key
    assert mine.sources["r"] == LAW_DEFAULT
    # the task's tolerance, named by where it was set
    assert load_task(files["base"], tolerance=0.01).controllers["mine"].sources["tolerance"] == (
        f"the task's tolerance ({OVERRIDE})"
    )


def test_expect_tolerance_in_degrees_and_its_boundaries(files):
    exp = (
        load_task(files["base"], **{"controllers.mine.expect": {"converged_within": 1, "tolerance_deg": 0.5}})
        .controllers["mine"]
        .expect
    )
    assert (exp.converged_within, exp.tolerance, exp.monotone_iterations) == (1, math.radians(0.5), 0)
    exp = (
        load_task(files["base"], **{"controllers.mine.expect": {"converged_within": 1, "tolerance": 0.002}})
        .controllers["mine"]
        .expect
    )
    assert exp.tolerance == 0.002
    assert load_task(files["base"], tolerance=5e-324).tolerance == 5e-324  # > 0 is all it takes
    assert load_task(files["base"], tolerance=1e308).tolerance == 1e308


def test_numbers_of_numpy_types_are_numbers_and_numpy_bools_are_not(files):
    assert load_task(files["base"], control_timestep=np.float32(0.5)).control_timestep == 0.5
    assert error(files["base"], horizon_steps=np.bool_(True)) == (
        "{f}: horizon_steps: must be an integer in [1, 10000000], got np.True_"
    )
    assert error(files["base"], control_timestep=np.bool_(True)).startswith(
        "{f}: control_timestep: must be a number in (0, 1] s, got "
    )


def test_one_iteration_is_enough(files):
    assert load_task(files["base"], **{"controllers.mine.iterations": 1}).controllers["mine"].iterations == 1


def test_horizon_bound_is_inclusive(files, monkeypatch):
    monkeypatch.setattr(config, "MAX_HORIZON_STEPS", 5)
    assert load_task(files["base"], horizon_steps=5).horizon_steps == 5
    assert load_task(files["base"], horizon_steps=1).horizon_steps == 1
    assert error(files["base"], horizon_steps=6) == "{f}: horizon_steps: must be an integer in [1, 5], got 6"


def test_longest_controller_name(files):
    name = "A1_-" * 16
    assert list(load_task(files["base"], **{f"controllers.{name}.law": "pd"}).controllers) == ["mine", name]
    assert config.check_controller_name("x", "w") == "x"
    with pytest.raises(ConfigError) as err:
        config.check_controller_name(3, "w")
    assert str(err.value) == f"w: controllers: {NAME_RULE} 3"


def test_reference_and_open_loop_defaults(files):
    drone = load_task(files["drone"])
    hover = nominal_keyframe("qdrone").ctrl
    assert set(hover) == set(drone.open_loop) and min(hover.values()) > 0
    for rotor, thrust in hover.items():
        assert drone.open_loop[rotor].evaluate(0.0) == thrust  # the hover keyframe
    assert drone.reference["z"].evaluate(0.0) == 1.0
    assert drone.reference["x"].evaluate(3.0) == 0.0  # a channel left out holds 0
    assert drone.tolerance == 0.05 and drone.angular == (False, False, False, True)
    held = load_task(files["drone"], **{"open_loop.rotor_1": 2.0})
    assert held.open_loop["rotor_1"].evaluate(1.0) == 2.0
    assert held.open_loop["rotor_2"].evaluate(1.0) == hover["rotor_2"]


def test_without_a_keyframe_an_actuator_holds_zero(files, monkeypatch):
    monkeypatch.setattr(config, "nominal_keyframe", lambda plant: None)
    drone = load_task(files["drone"])
    assert {rotor: traj.evaluate(1.0) for rotor, traj in drone.open_loop.items()} == dict.fromkeys(
        ("rotor_1", "rotor_2", "rotor_3", "rotor_4"), 0.0
    )


def test_disturbances_as_specs(files):
    dists = [
        {"type": "input", "actuator": "servo_voltage", "signal": 0.5, "note": "n"},
        {"type": "force", "body": "bar", "x": 1.0, "z": 2.0},
        {"type": "payload", "body": "hub", "mass": 1},
        {"type": "actuator_gain", "actuator": "servo_voltage", "scale": 0.5, "enabled": True},
        {"type": "payload", "body": "bar", "mass": 2.0, "enabled": False},
    ]
    spec = load_task(files["base"], disturbances=dists)
    got = [(d.type, d.target, sorted(d.signals), d.value, d.note) for d in spec.disturbances]
    assert got == [
        ("input", "servo_voltage", ["signal"], 0.0, "n"),
        ("force", "bar", ["x", "z"], 0.0, ""),
        ("payload", "hub", [], 1.0, ""),
        ("actuator_gain", "servo_voltage", [], 0.5, ""),
    ]
    assert type(spec.disturbances[2].value) is float
    assert spec.disturbances[0].signals["signal"].evaluate(1.0) == 0.5
    assert spec.disturbances[1].signals["z"].evaluate(1.0) == 2.0


def test_deadzone_on_and_off(files):
    assert load_task(files["base"], deadzone=False).deadzone is None  # off where there is none
    spec = load_task(files["base"], **{"deadzone.actuators": ["servo_voltage"], "deadzone.b_r": 0.3})
    assert spec.deadzone.actuators == ("servo_voltage",) and spec.deadzone.b_r == 0.3
    off = load_task(files["base"], **{"deadzone.actuators": ["servo_voltage"], "deadzone.enabled": False})
    assert off.deadzone is None
    assert load_task("srv02_flex/sine", deadzone=False).deadzone is None
    assert load_task("srv02_flex/sine", disturbances=False).disturbances == ()


def test_the_oracle_reads_the_dead_zone_and_where_each_value_came_from(tmp_path):
    text = (tasks_dir() / "srv02_flex" / "sine.toml").read_text()
    assert 'actuators = ["servo_voltage"]' in text and "\nb_r" not in text
    path = tmp_path / "flex.toml"
    path.write_text(
        text.replace('actuators = ["servo_voltage"]', 'actuators = ["servo_voltage"]\nb_r = 0.25', 1)
    )
    oracle = load_task(path, **{"deadzone.m_l": 0.9}).controllers["adaptive_oracle"]
    assert (oracle.gains.oracle_b_r, oracle.gains.oracle_m_l) == (0.25, 0.9)
    assert oracle.sources["oracle_b_r"] == f"deadzone.b_r ({path})"
    assert oracle.sources["oracle_m_l"] == f"deadzone.m_l ({OVERRIDE})"
    assert oracle.sources["oracle_m_r"] == "deadzone.m_r (DeadZoneSpec default)"


# --- layers and overrides --------------------------------------------------------------


def test_merge_layers_lays_each_layer_over_the_one_before():
    low = Layer(
        "low",
        "low.toml",
        {
            "tolerance": 0.1,
            "controllers": {"a": {"law": "pd", "gamma": 0.5}, "b": {"law": "p"}},
            "reference": {"x": {"type": "sine", "amplitude": 1.0}},
            "deadzone": {"b_r": 0.2},
        },
        "defaults",
    )
    top = Layer(
        "top",
        "top.toml",
        {
            "tolerance_deg": 1.0,
            "controllers": {"a": {"gamma": 0.7}},
            "reference": {"x": {"type": "hold", "value": 2.0}},
            "shared_controllers": ["a"],
        },
    )
    over = Layer(OVERRIDE, "top.toml", config._nest({"deadzone": False, "controllers.a.r": -0.1}), "override")
    raw, sources = merge_layers(TaskLayers("t", "top.toml", "srv02_rigid", (low, top, over)))
    assert raw == {
        "tolerance_deg": 1.0,
        "controllers": {"a": {"law": "pd", "gamma": 0.7, "r": -0.1}},
        "reference": {"x": {"type": "hold", "value": 2.0}},  # a trajectory replaces as a whole
    }
    assert sources == {
        ("tolerance_deg",): "top",
        ("controllers",): OVERRIDE,
        ("controllers", "a"): OVERRIDE,
        ("controllers", "a", "law"): "low",
        ("controllers", "a", "gamma"): "top",
        ("controllers", "a", "r"): OVERRIDE,
        ("reference",): "top",
        ("reference", "x"): "top",
        ("reference", "x", "type"): "top",
        ("reference", "x", "value"): "top",
        ("deadzone",): OVERRIDE,
    }
    # the layers themselves are not touched
    assert low.table["controllers"]["a"] == {"law": "pd", "gamma": 0.5} and "tolerance" in low.table


def test_merged_values_are_copies():
    values = [1.0, {"k": [2.0]}]
    layer = Layer("l", "l.toml", {"model": {"v": values}})
    raw, _ = merge_layers(TaskLayers("t", "l.toml", "srv02_rigid", (layer,)))
    raw["model"]["v"][1]["k"].append(3.0)
    assert values == [1.0, {"k": [2.0]}]


@pytest.mark.parametrize(
    "shared, table, message",
    [
        ("x", {}, "w.toml: shared_controllers: must be a list of controller names, got 'x'"),
        ([1], {}, "w.toml: shared_controllers: must be a list of controller names, got [1]"),
        (["c"], {}, "w.toml: shared_controllers: no shared controller 'c' (shared: a, b)"),
        (
            ["a"],
            {"controllers": {"b": {"law": "p"}}},
            "w.toml: controllers.b: is a shared controller that shared_controllers leaves out: "
            "list it there or rename it",
        ),
    ],
)
def test_shared_controllers_errors(shared, table, message):
    low = Layer("low", "d.toml", {"controllers": {"a": {"law": "pd"}, "b": {"law": "p"}}}, "defaults")
    top = Layer("top", "w.toml", {"shared_controllers": shared, **table})
    with pytest.raises(ConfigError) as err:
        merge_layers(TaskLayers("t", "w.toml", "srv02_rigid", (low, top)))
    assert str(err.value) == message


def test_shared_controllers_with_no_plant_layer():
    top = Layer("top", "w.toml", {"shared_controllers": ["a"]})
    with pytest.raises(ConfigError) as err:
        merge_layers(TaskLayers("t", "w.toml", "srv02_rigid", (top,)))
    assert str(err.value) == "w.toml: shared_controllers: no shared controller 'a' (shared: none)"
    raw, sources = merge_layers(
        TaskLayers(
            "t",
            "w.toml",
            "srv02_rigid",
            (
                Layer("low", "d.toml", {"controllers": {"a": {"law": "pd"}, "b": {"law": "p"}}}, "defaults"),
                Layer("top", "w.toml", {"shared_controllers": ["b"], "controllers": {"c": {"law": "p"}}}),
            ),
        )
    )
    assert list(raw["controllers"]) == ["b", "c"]
    assert not any(path[:2] == ("controllers", "a") for path in sources)
    assert sources[("controllers", "b", "law")] == "low"


def test_a_plant_layer_without_controllers():
    low = Layer("low", "d.toml", {"control_timestep": 0.01}, "defaults")
    top = Layer("top", "w.toml", {"shared_controllers": [], "controllers": {"c": {"law": "p"}}})
    raw, sources = merge_layers(TaskLayers("t", "w.toml", "srv02_rigid", (low, top)))
    assert raw == {"control_timestep": 0.01, "controllers": {"c": {"law": "p"}}}
    assert sources[("control_timestep",)] == "low" and sources[("controllers", "c", "law")] == "top"


def test_nest_and_switches():
    assert config._nest({"a.b.c": 1, "a.d": 2, "e": 3}) == {"a": {"b": {"c": 1}, "d": 2}, "e": 3}
    assert config._nest({"disturbances": False}) == {"disturbances": []}
    assert config._nest({"disturbances": True}) == {"disturbances": True}
    assert config._nest({"deadzone": False}) == {"deadzone": config._REMOVE}
    assert config._nest({"deadzone": 0}) == {"deadzone": 0}
    assert config._nest({"a.b": {"c": 1}}) == {"a": {"b": {"c": 1}}}
    for key in (".a", "a.", "a..b"):
        with pytest.raises(ConfigError) as err:
            config._nest({key: 1})
        assert str(err.value) == f"--set: {key}: empty part in a dotted key"


def test_controller_overrides_map_gains_onto_the_chosen_controller():
    sets = {"gamma": 0.5, "deadzone.b_r": 0.3, "horizon_steps": 10, "controllers.x.law": "p", "a.b": 1}
    assert controller_overrides("pd", sets) == {
        "controllers.pd.gamma": 0.5,
        "deadzone.b_r": 0.3,
        "horizon_steps": 10,
        "controllers.x.law": "p",
        "controllers.pd.a.b": 1,
    }


def test_parse_set():
    got = parse_set(["a=0.8", " b =true", 'c="x y"', "d=word", "e=", "f=[1, 2]", "g.h=a=b"])
    assert got == {"a": 0.8, "b": True, "c": "x y", "d": "word", "e": "", "f": [1, 2], "g.h": "a=b"}
    for item in ("novalue", "=3"):
        with pytest.raises(ConfigError) as err:
            parse_set([item])
        assert str(err.value) == f"--set: {item!r}: expected key=value"


# --- files -----------------------------------------------------------------------------


def test_read_toml_errors(tmp_path):
    cases = [
        (b"plant = \n", "{f}: invalid TOML: Invalid value (at line 1, column 9)"),
        (b"title = 'caf\xe9'\n", "{f}: not UTF-8 text (byte 12: b'\\xe9')"),
        (b"x = " + b"[" * 5000 + b"]" * 5000, "{f}: invalid TOML: nested too deep"),
    ]
    for content, message in cases:
        path = tmp_path / "bad.toml"
        path.write_bytes(content)
        with pytest.raises(ConfigError) as err:
            read_toml(path)
        assert str(err.value).replace(str(path), "{f}") == message
        assert (err.value.where, err.value.key) == (str(path), "")  # the whole file is blamed
    with pytest.raises(ConfigError) as err:
        read_toml(tmp_path / "none.toml")
    assert str(err.value) == f"{tmp_path / 'none.toml'}: cannot read: No such file or directory"
    assert err.value.key == ""
    (tmp_path / "ok.toml").write_text("a = 1\n[b]\nc = 'x'\n")
    assert read_toml(tmp_path / "ok.toml") == {"a": 1, "b": {"c": "x"}}


def test_catalogue_names_and_paths():
    names = task_names()
    assert names == sorted(names) and "srv02_rigid/sine" in names and "qdrone/x" in names
    assert not any(n.endswith(("/defaults", "/conditions")) for n in names)
    assert task_path("srv02_rigid/sine") == tasks_dir() / "srv02_rigid" / "sine.toml"
    assert config.defaults_path("qdrone") == tasks_dir() / "qdrone" / "defaults.toml"
    assert config.conditions_path("qdrone") == tasks_dir() / "qdrone" / "conditions.toml"
    with pytest.raises(UnknownTaskError) as err:
        task_path("qdrone/xx")
    assert err.value.close == ["qdrone/x", "qdrone/xy", "qdrone/xyz"]  # the 3 closest of 4 or more
    with pytest.raises(UnknownTaskError) as err:
        task_path("sine")  # as close as 0.4 (difflib's ratio) counts
    assert (
        str(err.value)
        == "unknown task 'sine'; closest: srv02_flex/sine, srv02_rigid/sine (ilc-mj list shows all)"
    )
    with pytest.raises(UnknownTaskError) as err:
        task_path("zzzzzzzzzzzzzzzz")
    assert err.value.close == []


def test_read_layers_names_and_labels(files, tmp_path):
    layers = read_layers("qdrone/x")
    assert (layers.name, layers.where, layers.plant) == ("qdrone/x", "tasks/qdrone/x.toml", "qdrone")
    assert [(la.label, la.where, la.kind) for la in layers.layers] == [
        ("tasks/qdrone/defaults.toml", "tasks/qdrone/defaults.toml", "defaults"),
        ("tasks/qdrone/x.toml", "tasks/qdrone/x.toml", "task"),
    ]
    by_path = read_layers(tasks_dir() / "qdrone" / "x.toml", horizon_steps=3)
    assert (by_path.name, by_path.where) == ("qdrone/x", "tasks/qdrone/x.toml")
    assert [(la.label, la.where, la.kind) for la in by_path.layers][2] == (
        OVERRIDE,
        "tasks/qdrone/x.toml",
        "override",
    )
    assert by_path.layers[2].table == {"horizon_steps": 3}
    own = read_layers(str(files["base"]))
    assert (own.name, own.where) == ("base", str(files["base"]))
    # a file in a folder named after a plant, outside the catalogue
    folder = tmp_path / "qdrone"
    folder.mkdir()
    shutil.copy(files["drone"], folder / "mine.toml")
    assert read_layers(folder / "mine.toml").name == "qdrone/mine"
    # the plant may come from the overrides
    assert read_layers(files["base"], plant="qdrone").plant == "qdrone"


@pytest.mark.parametrize(
    "source, overrides, message",
    [
        (
            "tasks/qdrone/defaults.toml",
            {},
            "tasks/qdrone/defaults.toml: a plant's defaults.toml is not a task",
        ),
        (
            "tasks/qdrone/conditions.toml",
            {},
            "tasks/qdrone/conditions.toml: a plant's conditions.toml is not a task",
        ),
        (
            "tasks/qdrone/x.toml",
            {"plant": "gimbal"},
            "tasks/qdrone/x.toml: plant: 'gimbal', but the file is in tasks/qdrone/",
        ),
        (
            "tasks/qdrone/x.toml",
            {"plant": "nope"},
            "tasks/qdrone/x.toml: plant: unknown plant 'nope' "
            "(known: gimbal, qdrone, srv02_flex, srv02_rigid)",
        ),
    ],
)
def test_read_layers_errors(source, overrides, message):
    with pytest.raises(ConfigError) as err:
        read_layers(tasks_dir().parent / source, **overrides)
    assert str(err.value) == message
    assert (err.value.where, err.value.key) == (source, "" if "not a task" in message else "plant")


# --- errors blamed on the file their key came from -------------------------------------


@pytest.fixture
def catalogue(tmp_path, monkeypatch) -> Path:
    """A scratch copy of tasks/srv02_rigid/ that the loader reads instead."""
    root = tmp_path / "tasks"
    shutil.copytree(tasks_dir() / "srv02_rigid", root / "srv02_rigid")
    monkeypatch.setattr(config, "tasks_dir", lambda: root)
    return root / "srv02_rigid"


@pytest.mark.parametrize(
    "addition, message",
    [
        (
            '[[disturbances]]\ntype = "input"\nactuator = "servo_voltage"\nsignal = { type = "cosine" }\n',
            "tasks/srv02_rigid/defaults.toml: disturbances[0].signal: type: "
            "unknown trajectory type 'cosine' ",
        ),
        (
            '[[disturbances]]\ntype = "payload"\nbody = "bar"\nmass = -1.0\n',
            "tasks/srv02_rigid/defaults.toml: disturbances[0].mass: "
            "must be a number > 0 and finite, got -1.0",
        ),
        (
            "[model]\ncoulomb_friction = -1.0\n",
            "tasks/srv02_rigid/defaults.toml: model.coulomb_friction: must be >= 0.0, got -1.0",
        ),
    ],
)
def test_an_error_from_defaults_toml_names_that_file(catalogue, addition, message):
    with open(catalogue / "defaults.toml", "a") as f:
        f.write("\n" + addition)
    with pytest.raises(ConfigError) as err:
        load_task("srv02_rigid/sine")
    assert str(err.value).startswith(message), str(err.value)
    assert "\n" not in str(err.value)


def test_an_error_the_task_file_overrides_is_its_own(catalogue):
    with open(catalogue / "defaults.toml", "a") as f:
        f.write('\n[[disturbances]]\ntype = "payload"\nbody = "bar"\nmass = 1.0\n')
    with open(catalogue / "sine.toml", "a") as f:
        f.write('\n[[disturbances]]\ntype = "payload"\nbody = "bar"\nmass = -2.0\n')
    with pytest.raises(ConfigError) as err:
        load_task("srv02_rigid/sine")
    assert str(err.value) == (
        "tasks/srv02_rigid/sine.toml: disturbances[0].mass: must be a number > 0 and finite, got -2.0"
    )
    with pytest.raises(ConfigError) as err:
        load_task("srv02_rigid/sine", **{"disturbances": [{**PAYLOAD, "mass": -3.0}]})
    assert str(err.value).startswith("tasks/srv02_rigid/sine.toml: disturbances[0].mass: ")


def test_defaults_toml_keys_and_a_plant_without_one(catalogue):
    text = (catalogue / "defaults.toml").read_text()
    (catalogue / "defaults.toml").write_text('title = "x"\n' + text)
    with pytest.raises(ConfigError) as err:
        load_task("srv02_rigid/sine")
    assert str(err.value) == (
        "tasks/srv02_rigid/defaults.toml: title: unknown key (allowed: conditions, control_timestep, "
        "controllers, deadzone, disturbances, horizon_steps, model, open_loop, sensing, tolerance, "
        "tolerance_deg)"
    )
    (catalogue / "defaults.toml").unlink()
    (catalogue / "own.toml").write_text(BASE)
    spec = load_task("srv02_rigid/own")
    assert spec.layers == ("tasks/srv02_rigid/own.toml",) and list(spec.controllers) == ["mine"]
    assert spec.controllers["mine"].sources["law"] == "tasks/srv02_rigid/own.toml"


def test_data_files_are_found_beside_the_file_that_names_them(catalogue, tmp_path, monkeypatch):
    (catalogue / "u.csv").write_text("t,u\n" + "".join(f"{k * 0.1:g},0.5\n" for k in range(8)))
    with open(catalogue / "defaults.toml", "a") as f:
        f.write('\n[open_loop.servo_voltage]\ntype = "samples"\nfile = "u.csv"\ncolumn = "u"\n')
    (catalogue / "own.toml").write_text(BASE)
    monkeypatch.chdir(tmp_path)  # not the folder of either file
    assert load_task("srv02_rigid/own").open_loop["servo_voltage"].evaluate(0.1) == pytest.approx(0.5)
    assert (
        load_task(tasks_dir() / "srv02_rigid" / "measured.toml").reference["servo_angle"].evaluate(0.0) == 0.0
    )


def test_a_file_in_a_folder_named_after_another_plant_outside_the_catalogue(files, tmp_path):
    folder = tmp_path / "gimbal"
    folder.mkdir()
    shutil.copy(files["drone"], folder / "drone.toml")
    spec = load_task(folder / "drone.toml")
    assert (spec.name, spec.plant) == ("gimbal/drone", "qdrone")


def test_shared_controllers_beside_controllers_that_are_no_table():
    low = Layer("low", "d.toml", {"controllers": {"a": {"law": "pd"}}}, "defaults")
    top = Layer("top", "w.toml", {"shared_controllers": [], "controllers": 3})
    raw, _ = merge_layers(TaskLayers("t", "w.toml", "srv02_rigid", (low, top)))
    assert raw["controllers"] == 3  # parse_task says so: "controllers: must be a table, got 3"


def test_parse_task_takes_merged_tables_only(files):
    raw = {
        "plant": "srv02_rigid",
        "control_timestep": 0.002,
        "horizon_steps": 10,
        "tolerance": 0.01,
        "controllers": {"c": {"law": "pd", "r": -0.1, "expect": {"converged_within": 2, "tolerance": 0.1}}},
        "deadzone": {"actuators": ["servo_voltage"], "b_r": 0.2},
    }
    before = copy.deepcopy(raw)
    spec = config.parse_task(raw, "n", "w.toml")
    assert raw == before  # the caller's table is not touched
    assert (spec.name, spec.source, spec.layers) == ("n", "w.toml", ())
    assert spec.controllers["c"].sources["gamma"] == LAW_DEFAULT
    assert spec.controllers["c"].sources["r"] == "w.toml"  # no sources: every value is the file's
    assert (
        dict(config.parse_task({k: v for k, v in raw.items() if k != "controllers"}, "n", "w").controllers)
        == {}
    )
    own = {**raw, "controllers": {"c": {"law": "pd", "tolerance": 0.2}}}
    assert config.parse_task(own, "n", "w.toml").controllers["c"].sources["tolerance"] == "w.toml"
    deg = {
        **raw,
        "controllers": {"c": {"law": "pd", "expect": {"converged_within": 2, "tolerance_deg": 1.0}}},
    }
    before = copy.deepcopy(deg)
    assert config.parse_task(deg, "n", "w.toml").controllers["c"].expect.tolerance == math.radians(1.0)
    assert deg == before
    assert spec.controllers["c"].sources["law"] == "w.toml"
    assert spec.controllers["c"].sources["tolerance"] == "the task's tolerance (w.toml)"
    with pytest.raises(ConfigError) as err:
        config.parse_task({**raw, "shared_controllers": []}, "n", "w.toml")
    assert str(err.value).startswith("w.toml: shared_controllers: unknown key (allowed: conditions, ")
    with pytest.raises(ConfigError) as err:
        config.parse_task({**raw, "plant": None}, "n", "w.toml")
    assert str(err.value) == (
        "w.toml: plant: unknown plant None (known: gimbal, qdrone, srv02_flex, srv02_rigid)"
    )


def test_sources_of_tolerances_and_of_values_read_from_the_task(files):
    deg = load_task(files["base"], tolerance_deg=1.0).controllers["mine"]
    assert deg.sources["tolerance"] == f"the task's tolerance ({OVERRIDE})"
    own = load_task(files["base"], **{"controllers.mine.tolerance": 0.01}).controllers["mine"]
    assert (own.tolerance, own.sources["tolerance"]) == (0.01, OVERRIDE)
    given = load_task("srv02_flex/sine", **{"controllers.adaptive_oracle.oracle_b_r": 0.1})
    oracle = given.controllers["adaptive_oracle"]
    assert (oracle.gains.oracle_b_r, oracle.sources["oracle_b_r"]) == (0.1, OVERRIDE)
    assert oracle.gains.oracle_b_l == given.deadzone.b_l  # the others still read from [deadzone]


def test_conditions_reach_the_task(files):
    spec = load_task(files["base"], **{"conditions.seed": 4, "conditions.noise.servo_angle.std": 0.001})
    assert spec.conditions.seed == 4 and spec.conditions.noise["servo_angle"].std == 0.001
    assert error(files["base"], **{"conditions.seed": -1}) == (
        "{f}: conditions.seed: must be an integer >= 0, got -1"
    )


def test_blame_keeps_errors_of_other_files():
    task = TaskLayers(
        "t", "t.toml", "srv02_rigid", (Layer("d", "d.toml", {}, "defaults"), Layer("t.toml", "t.toml", {}))
    )
    other = ConfigError("data.csv", "x", "bad")
    assert config._blame(other, task, {("x",): "d"}) is other
    own = ConfigError("t.toml", "x", "bad")
    assert config._blame(own, task, {("x",): "t.toml"}) is own
    assert config._blame(own, task, {}) is own
    moved = config._blame(ConfigError("t.toml: reference.y", "type", "bad"), task, {("reference", "y"): "d"})
    assert (str(moved), moved.where, moved.key) == (
        "d.toml: reference.y: type: bad",
        "d.toml: reference.y",
        "type",
    )
    bare = config._blame(ConfigError("t.toml", "", "bad"), task, {})
    assert str(bare) == "t.toml: bad"
    deep = config._blame(ConfigError("t.toml: a", "", "bad"), task, {("a",): "d"})
    assert str(deep) == "d.toml: a: bad"
    upper = config._blame(ConfigError("t.toml: X1", "", "bad"), task, {("X1",): "d"})
    assert str(upper) == "d.toml: X1: bad"


# --- named condition sets --------------------------------------------------------------

CONDITIONS = """
[robustness]
tasks = ["sine"]
controllers = ["pd"]

[noise]
note = "some noise"
noise.servo_angle = { std = 0.001, rate = "difference" }
seed = 3

[quiet]
seed = 1
"""


@pytest.fixture
def conditions_file(catalogue) -> Path:
    path = catalogue / "conditions.toml"
    path.write_text(CONDITIONS)
    return path


def test_condition_sets(conditions_file):
    sets = condition_sets("srv02_rigid")
    assert list(sets) == ["none", "noise", "quiet"]
    assert sets == {
        "none": {},
        "noise": {
            "conditions.noise.servo_angle.std": 0.001,
            "conditions.noise.servo_angle.rate": "difference",
            "conditions.seed": 3,
        },
        "quiet": {"conditions.seed": 1},
    }
    got = condition_overrides("srv02_rigid", "noise")
    got["x"] = 1  # a copy
    assert "x" not in condition_overrides("srv02_rigid", "noise")
    assert condition_overrides("srv02_rigid", "none") == {}
    assert (condition_note("srv02_rigid", "noise"), condition_note("srv02_rigid", "quiet")) == (
        "some noise",
        "",
    )
    assert condition_note("srv02_rigid", "none") == condition_note("srv02_rigid", "absent") == ""
    assert robustness_plan("srv02_rigid") == {"tasks": ["sine"], "controllers": ["pd"], "conditions": []}
    spec = load_task("srv02_rigid/sine", **condition_overrides("srv02_rigid", "noise"))
    assert spec.conditions.seed == 3


def test_a_conditions_file_without_robustness(conditions_file):
    conditions_file.write_text("[quiet]\nseed = 1\n")
    assert robustness_plan("srv02_rigid") == {"tasks": [], "controllers": [], "conditions": []}
    assert condition_note("srv02_rigid", "loud") == ""


def test_without_a_conditions_file(conditions_file):
    conditions_file.unlink()
    assert condition_sets("srv02_rigid") == {"none": {}}
    assert condition_note("srv02_rigid", "noise") == ""
    assert robustness_plan("srv02_rigid") == {"tasks": [], "controllers": [], "conditions": []}


@pytest.mark.parametrize(
    "text, call, message",
    [
        (
            "noise = 3\n",
            condition_sets,
            "tasks/srv02_rigid/conditions.toml: noise: 'noise' must be a table of [conditions] keys",
        ),
        ("[none]\nseed = 1\n", condition_sets, "tasks/srv02_rigid/conditions.toml: none: 'none' is built in"),
        (
            "[robustness]\ntasks = 'sine'\n",
            robustness_plan,
            "tasks/srv02_rigid/conditions.toml: robustness.tasks: 'sine': expected a list of names",
        ),
        (
            "[robustness]\ncontrollers = [1]\n",
            robustness_plan,
            "tasks/srv02_rigid/conditions.toml: robustness.controllers: [1]: expected a list of names",
        ),
        (
            "[robustness]\nconditions = [true]\n",
            robustness_plan,
            "tasks/srv02_rigid/conditions.toml: robustness.conditions: [True]: expected a list of names",
        ),
        (
            "[robustness]\nzeta = 1\nalpha = 2\n",
            robustness_plan,
            "tasks/srv02_rigid/conditions.toml: robustness.alpha: unknown key",
        ),
    ],
)
def test_condition_file_errors(conditions_file, text, call, message):
    conditions_file.write_text(text)
    with pytest.raises(ConfigError) as err:
        call("srv02_rigid")
    assert str(err.value) == message


def test_unknown_condition_set(conditions_file):
    with pytest.raises(ConfigError) as err:
        condition_overrides("srv02_rigid", "loud")
    assert (
        str(err.value)
        == "tasks/srv02_rigid/conditions.toml: loud: unknown condition set (known: none, noise, quiet)"
    )
    conditions_file.write_text("noise = 3\n")
    assert condition_note("srv02_rigid", "noise") == ""


# --- ilc-mj show -----------------------------------------------------------------------

SHOWN = (
    BASE
    + """
[controllers.mine.thesis]
max_error_deg = 0.6
claim = "x"
[controllers.mine.expect]
converged_within = 3
"""
)


def test_show_prints_every_value_with_its_source(tmp_path):
    path = tmp_path / "shown.toml"
    path.write_text(
        SHOWN.replace('law = "pd"', 'law = "pd"\ngamma = 0.5\nr = -0.1\niterations = 3\ntable = "3.2"')
    )
    f = str(path)
    tol = "0.6° (0.010471975511965976 rad)"
    assert describe_task(load_task(path)).splitlines() == [
        "shown: shown",
        f"  read from: law defaults < models/srv02_rigid.xml < tasks/srv02_rigid/defaults.toml < {f}",
        f"  plant srv02_rigid; horizon 100 × 0.002 s = 0.2 s; tolerance {tol}",
        "  conditions: none: every trial identically reset, noise-free",
        f"[mine] law pd: PD-type (Arimoto) ILC, eq. 3.29  ({f})",
        f"  gamma       0.5                              {f}",
        f"  r           -0.1                             {f}",
        f"  iterations  3                                {f}",
        f"  tolerance   {tol}  the task's tolerance ({f})",
        f'  table       "3.2"                            {f}',
        "  baseline    False                            default",
        f"  expect      converged_within = 3, tolerance = {tol}, monotone_iterations = 0  ({f})",
        f"  thesis      max_error_deg, claim  ({f})",
    ]


def test_show_a_spec_built_in_python_with_no_sources_and_its_conditions(files):
    spec = load_task(
        files["base"],
        **{
            "conditions.noise.servo_angle.std": 0.001,
            "controllers.mine.thesis.claim": "x",
            "controllers.mine.expect.converged_within": 3,
        },
    )
    bare = dataclasses.replace(spec.controllers["mine"], sources={})
    lines = describe_task(
        dataclasses.replace(spec, controllers=MappingProxyType({"mine": bare}))
    ).splitlines()
    assert len(format_conditions(spec.conditions)) == 2
    assert lines[3:5] == [f"  conditions: {line}" for line in format_conditions(spec.conditions)]
    assert lines[5] == f"[mine] law pd: {get_law('pd').summary}  ()"
    rows = lines[6:-2]
    assert [row.split()[0] for row in rows] == ["gamma", "r", "iterations", "tolerance", "table", "baseline"]
    tol = "0.6° (0.010471975511965976 rad)"  # the widest value
    values = [repr(bare.gains.gamma), repr(bare.gains.r), "10", tol, '""', "False"]
    assert [row[14:] for row in rows] == [f"{v:<{len(tol)}}  " for v in values]
    assert lines[-2].startswith("  expect      converged_within = 3, ") and lines[-2].endswith("  ()")
    assert lines[-1] == "  thesis      claim  ()"


def test_show_a_drone_task_in_task_units(files):
    lines = describe_task(
        load_task(files["drone"], **{"controllers.mine.expect.converged_within": 2})
    ).splitlines()
    assert lines[2] == "  plant qdrone; horizon 100 × 0.01 s = 1 s; tolerance 0.05"
    assert [line for line in lines if line.startswith(("  tolerance ", "  expect "))] == [
        f"  tolerance           0.05    the task's tolerance ({files['drone']})",
        "  expect              converged_within = 2, tolerance = 0.05, monotone_iterations = 0  (--set)",
    ]
    assert "  thesis" not in "\n".join(lines)
    assert lines[-1].startswith("  expect")
    lines = describe_task(load_task(files["drone"])).splitlines()
    assert lines[-1] == "  expect              -  (none)"
