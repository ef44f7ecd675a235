import math

import pytest

from ilc_mj.config import load_task, task_names
from ilc_mj.errors import ConfigError, UnknownTaskError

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
gamma = 0.8
"""


def write(tmp_path, text, name="case.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("task", task_names())
def test_every_catalogue_task_validates(task):
    spec = load_task(task)
    assert spec.plant == task.split("/")[0]
    assert spec.horizon_steps * spec.control_timestep == pytest.approx(spec.duration)
    assert spec.title and spec.thesis


#: the literature's variants every rigid-arm task runs (tasks/srv02_rigid/defaults.toml)
VARIANT_CONTROLLERS = ["qpd", "gradient", "norm_optimal", "constrained", "inversion", "model_free"]


def test_good_file_loads_with_defaults(tmp_path):
    path = write(tmp_path, GOOD)
    spec = load_task(path)
    assert spec.tolerance == pytest.approx(math.radians(0.6))
    assert spec.controllers["pd"].gains.r == -0.12
    assert spec.deadzone is None and spec.disturbances == ()
    # a file outside the catalogue still inherits its plant's layer, tasks/srv02_rigid/defaults.toml
    assert list(spec.controllers) == ["pd", "adaptive", "adaptive_off", "p", *VARIANT_CONTROLLERS]
    pd = spec.controllers["pd"]
    assert (pd.sources["gamma"], pd.sources["r"]) == (str(path), "law default")
    assert spec.controllers["adaptive"].sources["law"] == "tasks/srv02_rigid/defaults.toml"
    assert spec.open_loop["servo_voltage"].evaluate(0.0) == 0.0  # the model's home keyframe
    picked = GOOD.replace('plant = "srv02_rigid"', 'plant = "srv02_rigid"\nshared_controllers = ["pd"]')
    only = load_task(write(tmp_path, picked))
    assert list(only.controllers) == ["pd"]


@pytest.mark.parametrize(
    "edit, key, fragment",
    [
        (('law = "pd"', 'law = "pd"\ngama = 1.0'), "controllers.pd.gama", "unknown key"),
        (("horizon_steps = 100", "horizon_steps = 100\nhorizon = 3"), "horizon", "unknown key"),
        (("horizon_steps = 100", 'horizon_steps = "100"'), "horizon_steps", "'100'"),
        (("horizon_steps = 100", "horizon_steps = 0"), "horizon_steps", "got 0"),
        (("gamma = 0.8", "gamma = -0.8"), "controllers.pd.gamma", "must be > 0.0, got -0.8"),
        (('plant = "srv02_rigid"', 'plant = "srv03"'), "plant", "unknown plant 'srv03'"),
        (('law = "pd"', 'law = "pdd"'), "controllers.pd.law", "closest: pd"),
        (("[reference.servo_angle]", "[reference.servo_angel]"), "reference.servo_angel", "unknown key"),
        (('type = "sine"', 'type = "cosine"'), "reference.servo_angle: type", "'cosine'"),
        (("control_timestep = 0.002", "control_timestep = -1.0"), "control_timestep", "-1.0"),
    ],
)
def test_bad_values_name_file_key_and_value(tmp_path, edit, key, fragment):
    path = write(tmp_path, GOOD.replace(*edit))
    with pytest.raises(ConfigError) as err:
        load_task(path)
    message = str(err.value)
    assert "\n" not in message
    assert str(path) in message and key in message and fragment in message, message


def test_deadzone_must_name_a_known_actuator_and_keep_its_signs(tmp_path):
    path = write(tmp_path, GOOD + '[deadzone]\nactuators = ["motor"]\n')
    with pytest.raises(ConfigError, match="deadzone.actuators: unknown actuator 'motor'"):
        load_task(path)
    path = write(tmp_path, GOOD + '[deadzone]\nactuators = ["servo_voltage"]\nb_l = 0.2\n')
    with pytest.raises(ConfigError, match=r"deadzone.b_l: must be <= 0.0, got 0.2"):
        load_task(path)


def test_disturbance_validation(tmp_path):
    bad = GOOD + '[[disturbances]]\ntype = "wind"\n'
    with pytest.raises(ConfigError, match="disturbances\\[0\\].type: unknown disturbance type 'wind'"):
        load_task(write(tmp_path, bad))
    bad = GOOD + '[[disturbances]]\ntype = "payload"\nbody = "bar"\nmass = -1\n'
    with pytest.raises(ConfigError, match="disturbances\\[0\\].mass: must be a number > 0"):
        load_task(write(tmp_path, bad))
    off = GOOD + (
        '[[disturbances]]\ntype = "input"\nactuator = "servo_voltage"\nenabled = false\n'
        'signal = { type = "hold", value = 1.0 }\n'
    )
    assert load_task(write(tmp_path, off)).disturbances == ()


def test_invalid_toml_is_one_line(tmp_path):
    with pytest.raises(ConfigError, match="invalid TOML") as err:
        load_task(write(tmp_path, "plant = \n"))
    assert "\n" not in str(err.value)


def test_unknown_task_names_closest_matches():
    with pytest.raises(UnknownTaskError) as err:
        load_task("srv02_rigid/sin")
    assert "srv02_rigid/sine" in str(err.value) and "\n" not in str(err.value)


def test_overrides_are_validated_like_the_file():
    spec = load_task("srv02_rigid/sine", horizon_steps=10, **{"controllers.pd.gamma": 0.5})
    assert spec.horizon_steps == 10 and spec.controllers["pd"].gains.gamma == 0.5
    with pytest.raises(ConfigError, match="controllers.pd.gamma: must be > 0.0"):
        load_task("srv02_rigid/sine", **{"controllers.pd.gamma": 0.0})
    assert load_task("srv02_flex/sine", deadzone=False).deadzone is None
    assert load_task("srv02_flex/sine", disturbances=False).disturbances == ()
