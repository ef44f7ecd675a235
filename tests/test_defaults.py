"""One place for every default: law defaults < tasks/<plant>/defaults.toml < task file <
overrides (ilc_mj/config.py). No task file or defaults.toml restates what it inherits; an
error in a plant's defaults.toml names that file; a controller added there reaches every
task of the plant; what the model knows is read from it."""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import mujoco
import pytest

import ilc_mj
import ilc_mj.config as config
from ilc_mj.cli import main
from ilc_mj.config import (
    DEFAULTS_FILE,
    LAW_DEFAULT,
    OVERRIDE,
    Layer,
    build_task,
    load_task,
    read_layers,
    task_names,
)
from ilc_mj.control.policies import quadrotor
from ilc_mj.errors import ConfigError
from ilc_mj.plants import model_file, plant_module, plant_names
from ilc_mj.resources import tasks_dir

TASKS = task_names()
PLANTS = sorted({t.split("/")[0] for t in TASKS})


def _leaves(table: Any, path: tuple = ()) -> Iterator[tuple]:
    """Yields the path of every value in a TOML table, into tables and arrays of tables; a
    trajectory (a table with a ``type`` outside ``disturbances``) counts as one value, its
    parameters being the case's definition rather than inherited settings."""
    items = table.items() if isinstance(table, dict) else enumerate(table)
    for key, value in items:
        here = (*path, key)
        trajectory = isinstance(value, dict) and "type" in value and path != ("disturbances",)
        if (isinstance(value, dict) and value and not trajectory) or (
            isinstance(value, list) and value and all(isinstance(v, dict) for v in value)
        ):
            yield from _leaves(value, here)
        else:
            yield here


def _without(table: dict, path: tuple) -> dict:
    """Returns a deep copy of ``table`` without the value at ``path``."""
    out = config._plain(table)
    node = out
    for key in path[:-1]:
        node = node[key]
    del node[path[-1]]
    return out


def _resolved_without(task: str, kind: str, path: tuple):
    """Returns the task's spec with the value at ``path`` left out of its layer ``kind``,
    or None if the task no longer loads."""
    read = read_layers(task)
    layers = tuple(
        Layer(x.label, x.where, _without(x.table, path), x.kind) if x.kind == kind else x for x in read.layers
    )
    try:
        return build_task(type(read)(read.name, read.where, read.plant, layers))
    except ConfigError:
        return None


def _layer(task: str, kind: str) -> dict:
    return next(layer.table for layer in read_layers(task).layers if layer.kind == kind)


@pytest.mark.parametrize("task", TASKS)
def test_task_file_restates_nothing_it_inherits(task):
    spec = load_task(task)
    table = _layer(task, "task")
    restated = [".".join(map(str, p)) for p in _leaves(table) if _resolved_without(task, "task", p) == spec]
    assert not restated, (
        f"tasks/{task}.toml restates values it inherits (law defaults, the model, "
        f"{DEFAULTS_FILE}): {', '.join(restated)}"
    )


@pytest.mark.parametrize("plant", PLANTS)
def test_defaults_file_restates_no_law_default(plant):
    tasks = [t for t in TASKS if t.startswith(f"{plant}/")]
    assert (tasks_dir() / plant / DEFAULTS_FILE).is_file(), f"tasks/{plant}/{DEFAULTS_FILE} is missing"
    specs = {t: load_task(t) for t in tasks}
    table = _layer(tasks[0], "defaults")
    restated = [
        ".".join(map(str, p))
        for p in _leaves(table)
        if all(_resolved_without(t, "defaults", p) == specs[t] for t in tasks)
    ]
    assert not restated, f"tasks/{plant}/{DEFAULTS_FILE} restates defaults: {', '.join(restated)}"


def test_the_test_sees_a_restated_value(tmp_path):
    # the check above can fail: a gain equal to its law default is caught
    text = (tasks_dir() / "qdrone" / "x.toml").read_text() + "\n[controllers.ilc]\nl_xy = 2.2\n"
    path = tmp_path / "x.toml"
    path.write_text(text)
    spec = load_task(path)
    read = read_layers(path)
    layers = tuple(
        Layer(x.label, x.where, _without(x.table, ("controllers", "ilc", "l_xy")), x.kind)
        if x.kind == "task"
        else x
        for x in read.layers
    )
    assert build_task(type(read)(read.name, read.where, read.plant, layers)) == spec
    assert spec.controllers["ilc"].sources["l_xy"] == str(path)


def test_defaults_files_are_not_tasks():
    assert not any(t.endswith("/defaults") for t in TASKS)
    with pytest.raises(ConfigError, match="is not a task"):
        load_task(tasks_dir() / "qdrone" / DEFAULTS_FILE)


def test_every_task_is_in_its_plants_folder_and_every_plant_is_registered():
    assert set(PLANTS) <= set(plant_names())
    for task in TASKS:
        assert load_task(task).plant == task.split("/")[0], task


# --- the layers ------------------------------------------------------------------------


def test_each_value_comes_from_the_highest_layer_that_sets_it():
    spec = load_task("qdrone/x", **{"controllers.ilc_param.rho": 0.4})
    ilc, param, feedback = (spec.controllers[n] for n in ("ilc", "ilc_param", "feedback"))
    assert ilc.sources["l_xy"] == LAW_DEFAULT and ilc.gains.l_xy == 2.2
    assert (
        param.sources["parameter_learning"] == "tasks/qdrone/defaults.toml" and param.gains.parameter_learning
    )
    assert feedback.sources["iterations"] == "tasks/qdrone/defaults.toml" and feedback.iterations == 3
    assert ilc.sources["expect"] == "tasks/qdrone/x.toml" and ilc.expect.converged_within == 3
    assert param.sources["rho"] == OVERRIDE and param.gains.rho == 0.4
    assert ilc.gains.rho == 0.5  # the override reaches one controller only
    assert spec.layers == ("tasks/qdrone/defaults.toml", "tasks/qdrone/x.toml", OVERRIDE)
    # a task's tolerance_deg replaces the plant's tolerance_deg and vice versa
    rigid = load_task("srv02_rigid/sine", **{"controllers.adaptive.tolerance": 0.01})
    assert rigid.controllers["adaptive"].tolerance == 0.01


def _plant_copy(tmp_path: Path, monkeypatch, plant: str) -> Path:
    """Copies tasks/<plant>/ to a scratch catalogue the loader reads instead."""
    root = tmp_path / "tasks"
    shutil.copytree(tasks_dir() / plant, root / plant)
    monkeypatch.setattr(config, "tasks_dir", lambda: root)
    return root / plant


ILC = '[controllers.ilc]\nlaw = "drone_ilc"\n'
PERIOD = "control_timestep = 0.01"


@pytest.mark.parametrize(
    "old, new, key, fragment",
    [
        (ILC, ILC + "gama = 1.0\n", "controllers.ilc.gama", "unknown key"),
        (ILC, ILC + "l_xy = -1.0\n", "controllers.ilc.l_xy", "must be >= 0.0, got -1.0"),
        (ILC, ILC.replace("drone_ilc", "drone_il"), "controllers.ilc.law", "closest: drone_ilc"),
        (PERIOD, PERIOD + "\nhorizon = 3", "horizon", "unknown key"),
        (PERIOD, PERIOD + '\ntitle = "x"', "title", "unknown key"),
        (PERIOD, "control_timestep = -1.0", "control_timestep", "-1.0"),
    ],
)
def test_an_error_in_defaults_toml_names_that_file(tmp_path, monkeypatch, old, new, key, fragment):
    folder = _plant_copy(tmp_path, monkeypatch, "qdrone")
    text = (folder / DEFAULTS_FILE).read_text()
    assert old in text
    (folder / DEFAULTS_FILE).write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError) as err:
        load_task("qdrone/x")
    message = str(err.value)
    assert "\n" not in message and message.startswith(f"tasks/qdrone/{DEFAULTS_FILE}: {key}"), message
    assert fragment in message, message


def test_a_controller_added_to_defaults_toml_reaches_every_task_of_the_plant(tmp_path, monkeypatch):
    folder = _plant_copy(tmp_path, monkeypatch, "qdrone")
    with open(folder / DEFAULTS_FILE, "a") as f:
        f.write('\n[controllers.slow]\nlaw = "drone_ilc"\nrho = 0.25\n')
    names = [t for t in config.task_names() if t.startswith("qdrone/")]
    assert len(names) == len([t for t in TASKS if t.startswith("qdrone/")])
    for task in names:
        ctrl = load_task(task).controllers["slow"]
        assert ctrl.gains.rho == 0.25 and ctrl.sources["rho"] == f"tasks/qdrone/{DEFAULTS_FILE}", task


MINE = """
plant = "qdrone"
horizon_steps = 100
tolerance = 0.05
shared_controllers = ["feedback", "ilc"]
[reference]
z = 1.0
[controllers.own]
law = "drone_ilc"
parameter_learning = true
"""


def test_a_task_picks_shared_controllers_and_adds_its_own(tmp_path, monkeypatch):
    folder = _plant_copy(tmp_path, monkeypatch, "qdrone")
    (folder / "mine.toml").write_text(MINE)
    spec = load_task("qdrone/mine")
    assert list(spec.controllers) == ["ilc", "feedback", "own"]
    assert spec.controllers["own"].sources["law"] == "tasks/qdrone/mine.toml"
    assert spec.controllers["feedback"].baseline  # a shared controller keeps its shared keys
    (folder / "mine.toml").write_text(MINE.replace('"ilc"]', '"ilcc"]'))
    with pytest.raises(ConfigError, match="shared_controllers: no shared controller 'ilcc'"):
        load_task("qdrone/mine")
    (folder / "mine.toml").write_text(MINE + "[controllers.ilc_param]\nrho = 0.3\n")
    with pytest.raises(ConfigError, match="controllers.ilc_param: is a shared controller"):
        load_task("qdrone/mine")
    (folder / "mine.toml").write_text(MINE.replace('["feedback", "ilc"]', "[]"))
    assert list(load_task("qdrone/mine").controllers) == ["own"]


# --- values read from the model and from the task ---------------------------------------


@pytest.mark.parametrize("plant", ["qdrone", "gimbal"])
def test_nominal_mass_inertia_gravity_and_hover_thrust_are_the_models(plant):
    model = plant_module(plant).build_model()
    body = model.body("qdrone")
    task = next(t for t in TASKS if t.startswith(f"{plant}/"))
    spec = load_task(task)
    ctrl = spec.controllers["ilc"]
    assert (ctrl.gains.mass, ctrl.gains.ixx, ctrl.gains.iyy, ctrl.gains.izz) == (
        body.subtreemass[0],
        *body.inertia,
    )
    assert {ctrl.sources[k] for k in ("mass", "ixx", "iyy", "izz")} == {model_file(plant)}
    key = model.key("hover")
    assert [spec.open_loop[a].evaluate(0.0) for a in plant_module(plant).ACTUATORS] == list(key.ctrl)
    # the hover keyframe is the equilibrium m·g with the model's own gravity
    assert sum(key.ctrl) == pytest.approx(body.subtreemass[0] * -model.opt.gravity[2], rel=1e-12)
    # a task may still give its own estimate
    own = load_task(task, **{"controllers.ilc.mass": 1.3}).controllers["ilc"]
    assert own.gains.mass == 1.3 and own.sources["mass"] == OVERRIDE


def test_policy_reads_mass_and_gravity_from_the_model():
    frame = quadrotor.nominal_airframe("gimbal")
    assert frame.gravity == -plant_module("gimbal").build_model().opt.gravity[2]
    env = ilc_mj.make(load_task("gimbal/roll", horizon_steps=2))
    policy = quadrotor.GimbalILCPolicy(quadrotor.GimbalILCGains(), 2, env.action_spec())
    assert policy._thrust == frame.mass * frame.gravity  # mass None: the model's


def test_oracle_dead_zone_is_the_tasks():
    spec = load_task("srv02_flex/sine")
    oracle = spec.controllers["adaptive_oracle"].gains
    dz = spec.deadzone
    assert (oracle.oracle_b_r, oracle.oracle_b_l, oracle.oracle_m_r, oracle.oracle_m_l) == (
        dz.b_r,
        dz.b_l,
        dz.m_r,
        dz.m_l,
    )
    moved = load_task("srv02_flex/sine", **{"deadzone.b_r": 0.3}).controllers["adaptive_oracle"]
    assert moved.gains.oracle_b_r == 0.3 and moved.sources["oracle_b_r"] == f"deadzone.b_r ({OVERRIDE})"
    gone = load_task("srv02_flex/sine", deadzone=False).controllers["adaptive_oracle"].gains
    assert (gone.oracle_b_r, gone.oracle_b_l, gone.oracle_m_r, gone.oracle_m_l) == (0.0, 0.0, 1.0, 1.0)
    # the other variants never see it
    assert spec.controllers["adaptive_dz"].gains.oracle_b_r is None


def test_show_prints_every_gain_with_its_source(capsys):
    assert main(["show", "qdrone/x"]) == 0
    out = capsys.readouterr().out
    for needle in (
        "[ilc] law drone_ilc",
        "[feedback]",
        LAW_DEFAULT,
        "models/qdrone.xml",
        "tasks/qdrone/defaults.toml",
    ):
        assert needle in out, needle
    lines = [line.split() for line in out.splitlines() if line.startswith("  mass ")]
    with_mass = [c for c in load_task("qdrone/x").controllers.values() if hasattr(c.gains, "mass")]
    assert len(lines) == len(with_mass) >= 3, lines
    assert all(line[1:] == ["1.121", "models/qdrone.xml"] for line in lines), lines
    assert main(["show", "qdrone/x", "--set", "controllers.ilc.l_xy=-1"]) == 2
    assert "tasks/qdrone/x.toml: controllers.ilc.l_xy: must be >= 0.0" in capsys.readouterr().err


def test_models_have_the_keyframe_the_loader_reads():
    for plant in plant_names():
        model = plant_module(plant).build_model()
        assert model.nkey >= 1 and mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_KEY, 0), plant
