"""Task files: one TOML file per benchmark case in ``tasks/<plant>/<case>.toml``.

:func:`load_task` is the one loader. It validates the whole file (and any overrides)
and returns a frozen :class:`TaskSpec`; any unknown key, wrong type or out-of-range
value raises :class:`~ilc_mj.errors.ConfigError` naming the file, the key and the value.

Top-level keys (see any file in ``tasks/`` for a worked example):

``plant``            the plant module / MJCF stem (``srv02_rigid`` …)
``title``            one line for ``ilc-mj list``
``thesis``           where the case comes from in the thesis
``description``      free text
``control_timestep`` Δ (s), an exact multiple of the model's timestep
``horizon_steps``    N: a trial is N control steps, T = N·Δ
``tolerance``        convergence tolerance on max |e| (task units) for controllers
                     without their own; or ``tolerance_deg`` for angle outputs
``[model]``          plant options (segment count, friction …), the plant's ``ModelOptions``
``[sensing]``        measurement effects (``encoder_counts``)
``[reference]``      one trajectory per output channel (``references`` types);
                     channels left out hold 0
``[open_loop]``      one trajectory per actuator: the input ``ilc-mj run`` applies
                     without a controller (zero if left out)
``[deadzone]``       the actuator dead-zone of eq. 3.61 (docs/conventions.md §3; ``enabled = false``
                     switches it off)
``[[disturbances]]`` repetitive disturbances (types in :class:`DisturbanceSpec`)
``[controllers.<name>]`` ``law`` + gains; ``iterations``; ``tolerance``; ``table`` (the
                     thesis table the controller's row belongs to); ``baseline = true``
                     for a learning-off baseline; ``[controllers.<name>.thesis]`` the
                     thesis' reported numbers (shown beside ours in reports);
                     ``[controllers.<name>.expect]`` what the regression tests pin
"""

from __future__ import annotations

import copy
import difflib
import math
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import Any

from ilc_mj.control.registry import LAWS
from ilc_mj.env import references
from ilc_mj.env.spec import (
    ControllerSpec,
    DeadZoneSpec,
    DisturbanceSpec,
    Expectation,
    SensingSpec,
    TaskSpec,
)
from ilc_mj.errors import ConfigError, UnknownTaskError
from ilc_mj.plants import plant_module, plant_names
from ilc_mj.resources import tasks_dir
from ilc_mj.schema import check_keys, from_table

_DISTURBANCE_KEYS = {
    "input": {"actuator", "signal"},
    "force": {"body", "x", "y", "z"},
    "payload": {"body", "mass"},
    "actuator_gain": {"actuator", "scale"},
}


_TOP_KEYS = {
    "plant",
    "title",
    "thesis",
    "description",
    "control_timestep",
    "horizon_steps",
    "tolerance",
    "tolerance_deg",
    "model",
    "sensing",
    "reference",
    "open_loop",
    "deadzone",
    "disturbances",
    "controllers",
}
_CONTROLLER_KEYS = {
    "law",
    "iterations",
    "expect",
    "tolerance",
    "tolerance_deg",
    "table",
    "thesis",
    "baseline",
}


def _tolerance(table: Mapping, where: str, prefix: str, angular: bool, default: float | None) -> float:
    if "tolerance" in table and "tolerance_deg" in table:
        raise ConfigError(where, f"{prefix}tolerance", "give 'tolerance' or 'tolerance_deg', not both")
    if "tolerance_deg" in table:
        if not angular:
            raise ConfigError(where, f"{prefix}tolerance_deg", "only for angle outputs; use 'tolerance'")
        value, key, scale = table["tolerance_deg"], "tolerance_deg", math.pi / 180.0
    elif "tolerance" in table:
        value, key, scale = table["tolerance"], "tolerance", 1.0
    elif default is not None:
        return default
    else:
        raise ConfigError(where, f"{prefix}tolerance", "is required")
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise ConfigError(where, f"{prefix}{key}", f"must be a number > 0, got {value!r}")
    return float(value) * scale


def _disturbance(table: Any, where: str, prefix: str) -> DisturbanceSpec | None:
    if not isinstance(table, Mapping):
        raise ConfigError(where, prefix, f"must be a table, got {table!r}")
    kind = table.get("type")
    if kind not in _DISTURBANCE_KEYS:
        raise ConfigError(
            where,
            f"{prefix}.type",
            f"unknown disturbance type {kind!r} (known: {', '.join(_DISTURBANCE_KEYS)})",
        )
    allowed = _DISTURBANCE_KEYS[kind] | {"type", "enabled", "note"}
    check_keys(table, allowed, where, prefix)
    enabled = table.get("enabled", True)
    if not isinstance(enabled, bool):
        raise ConfigError(where, f"{prefix}.enabled", f"must be true or false, got {enabled!r}")
    note = table.get("note", "")
    if not isinstance(note, str):
        raise ConfigError(where, f"{prefix}.note", f"must be a string, got {note!r}")
    target_key = "actuator" if "actuator" in _DISTURBANCE_KEYS[kind] else "body"
    target = table.get(target_key)
    if not isinstance(target, str):
        raise ConfigError(where, f"{prefix}.{target_key}", f"must name a {target_key}, got {target!r}")
    signals: dict[str, references.Trajectory] = {}
    value = 0.0
    if kind == "input":
        if "signal" not in table:
            raise ConfigError(where, f"{prefix}.signal", "is required")
        signals["signal"] = references.build(table["signal"], f"{where}: {prefix}.signal")
    elif kind == "force":
        for axis in ("x", "y", "z"):
            if axis in table:
                signals[axis] = references.build(table[axis], f"{where}: {prefix}.{axis}")
        if not signals:
            raise ConfigError(where, prefix, "a force needs at least one of x, y, z")
    else:
        key = "mass" if kind == "payload" else "scale"
        raw = table.get(key)
        if isinstance(raw, bool) or not isinstance(raw, int | float) or not raw > 0:
            raise ConfigError(where, f"{prefix}.{key}", f"must be a number > 0, got {raw!r}")
        value = float(raw)
    if not enabled:
        return None
    return DisturbanceSpec(
        type=kind, target=target, signals=MappingProxyType(signals), value=value, note=note
    )


def _controllers(table: Any, where: str, angular: bool, task_tolerance: float) -> dict:
    if not isinstance(table, Mapping):
        raise ConfigError(where, "controllers", f"must be a table, got {table!r}")
    out = {}
    for name, raw in table.items():
        prefix = f"controllers.{name}"
        if not isinstance(raw, Mapping):
            raise ConfigError(where, prefix, f"must be a table, got {raw!r}")
        law = raw.get("law")
        if law not in LAWS:
            close = difflib.get_close_matches(str(law), LAWS, n=3)
            raise ConfigError(
                where,
                f"{prefix}.law",
                f"unknown law {law!r} (known: {', '.join(LAWS)}"
                + (f"; closest: {', '.join(close)}" if close else "")
                + ")",
            )
        gains_cls = LAWS[law].gains
        gains_table = {k: v for k, v in raw.items() if k not in _CONTROLLER_KEYS}
        gains = from_table(gains_cls, gains_table, where, prefix)
        iterations = raw.get("iterations", 10)
        if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
            raise ConfigError(where, f"{prefix}.iterations", f"must be an integer >= 1, got {iterations!r}")
        tolerance = _tolerance(raw, where, f"{prefix}.", angular, task_tolerance)
        expect = None
        if "expect" in raw:
            exp = dict(raw["expect"]) if isinstance(raw["expect"], Mapping) else raw["expect"]
            if isinstance(exp, dict):
                if "tolerance_deg" not in exp:
                    exp.setdefault("tolerance", tolerance)
                else:
                    exp["tolerance"] = _tolerance(exp, where, f"{prefix}.expect.", angular, None)
                    del exp["tolerance_deg"]
            expect = from_table(Expectation, exp, where, f"{prefix}.expect")
        table_name = raw.get("table", "")
        if not isinstance(table_name, str):
            raise ConfigError(where, f"{prefix}.table", f"must be a string, got {table_name!r}")
        thesis = raw.get("thesis", {})
        if not isinstance(thesis, Mapping) or not all(
            isinstance(v, str | int | float) and not isinstance(v, bool) for v in thesis.values()
        ):
            raise ConfigError(
                where, f"{prefix}.thesis", f"must be a table of numbers and strings, got {thesis!r}"
            )
        baseline = raw.get("baseline", False)
        if not isinstance(baseline, bool):
            raise ConfigError(where, f"{prefix}.baseline", f"must be true or false, got {baseline!r}")
        out[name] = ControllerSpec(
            name=name,
            law=law,
            gains=gains,
            iterations=iterations,
            tolerance=tolerance,
            expect=expect,
            table=table_name,
            thesis=MappingProxyType(dict(thesis)),
            baseline=baseline,
        )
    return out


def _merge(base: dict, overrides: Mapping) -> dict:
    out = copy.deepcopy(base)
    for key, value in overrides.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merge(dict(out[key]), value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _apply_overrides(raw: dict, overrides: Mapping[str, Any]) -> dict:
    """Merges overrides. Keys may be dotted (``deadzone.b_r``); ``disturbances=False``
    and ``deadzone=False`` switch those features off."""
    nested: dict[str, Any] = {}
    for key, value in overrides.items():
        parts = key.split(".")
        node = nested
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    if nested.get("disturbances") is False:
        nested.pop("disturbances")
        raw = {**raw, "disturbances": []}
    if nested.get("deadzone") is False:
        nested.pop("deadzone")
        raw = {k: v for k, v in raw.items() if k != "deadzone"}
    return _merge(raw, nested)


def controller_overrides(controller: str, sets: Mapping[str, Any]) -> dict[str, Any]:
    """Maps ``--set`` keys onto task keys: a plain key (``gamma``) is a gain of the chosen
    controller; a dotted or top-level task key (``deadzone.b_r``, ``horizon_steps``) is
    passed through."""
    out = {}
    for key, value in sets.items():
        head = key.split(".")[0]
        out[key if head in _TOP_KEYS else f"controllers.{controller}.{key}"] = value
    return out


def parse_set(items: Sequence[str]) -> dict[str, object]:
    """Parses ``--set key=value`` items; values are TOML literals (``0.8``, ``true``,
    ``"text"``), a bare word being a string."""
    out: dict[str, object] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ConfigError("--set", item, "expected key=value")
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text
        out[key.strip()] = value
    return out


def parse_task(raw: Mapping[str, Any], name: str, where: str) -> TaskSpec:
    """Validates a task table (already read from TOML) and returns its TaskSpec."""
    check_keys(raw, _TOP_KEYS, where)
    plant = raw.get("plant")
    if plant not in plant_names():
        raise ConfigError(where, "plant", f"unknown plant {plant!r} (known: {', '.join(plant_names())})")
    module = plant_module(plant)
    outputs: tuple[str, ...] = module.OUTPUTS
    angular = tuple(ch in module.ANGULAR_OUTPUTS for ch in outputs)

    def text(key: str, default: str = "") -> str:
        value = raw.get(key, default)
        if not isinstance(value, str):
            raise ConfigError(where, key, f"must be a string, got {value!r}")
        return value

    dt = raw.get("control_timestep")
    if isinstance(dt, bool) or not isinstance(dt, int | float) or not 0 < dt <= 1.0:
        raise ConfigError(where, "control_timestep", f"must be a number in (0, 1] s, got {dt!r}")
    steps = raw.get("horizon_steps")
    if isinstance(steps, bool) or not isinstance(steps, int) or not 1 <= steps <= 10_000_000:
        raise ConfigError(where, "horizon_steps", f"must be an integer >= 1, got {steps!r}")

    model = from_table(module.ModelOptions, raw.get("model"), where, "model")
    sensing = from_table(SensingSpec, raw.get("sensing"), where, "sensing")

    ref_table = raw.get("reference", {})
    if not isinstance(ref_table, Mapping):
        raise ConfigError(where, "reference", f"must be a table, got {ref_table!r}")
    check_keys(ref_table, set(outputs), where, "reference")
    reference = {ch: references.build(ref_table.get(ch, 0.0), f"{where}: reference.{ch}") for ch in outputs}

    open_table = raw.get("open_loop", {})
    if not isinstance(open_table, Mapping):
        raise ConfigError(where, "open_loop", f"must be a table, got {open_table!r}")
    check_keys(open_table, set(module.ACTUATORS), where, "open_loop")
    open_loop = {
        a: references.build(open_table.get(a, 0.0), f"{where}: open_loop.{a}") for a in module.ACTUATORS
    }

    deadzone = None
    if "deadzone" in raw:
        deadzone = from_table(DeadZoneSpec, raw["deadzone"], where, "deadzone")
        for act in deadzone.actuators:
            if act not in module.ACTUATORS:
                raise ConfigError(
                    where,
                    "deadzone.actuators",
                    f"unknown actuator {act!r} (known: {', '.join(module.ACTUATORS)})",
                )
        if not deadzone.enabled:
            deadzone = None

    dist_list = raw.get("disturbances", [])
    if not isinstance(dist_list, list):
        raise ConfigError(where, "disturbances", f"must be an array of tables, got {dist_list!r}")
    disturbances = []
    for k, table in enumerate(dist_list):
        spec = _disturbance(table, where, f"disturbances[{k}]")
        if spec is None:
            continue
        known = module.ACTUATORS if spec.type in ("input", "actuator_gain") else module.BODIES
        if spec.target not in known:
            key = "actuator" if spec.type in ("input", "actuator_gain") else "body"
            raise ConfigError(
                where,
                f"disturbances[{k}].{key}",
                f"unknown {key} {spec.target!r} (known: {', '.join(known)})",
            )
        disturbances.append(spec)

    any_angular = any(angular)
    tolerance = _tolerance(raw, where, "", any_angular, None)
    controllers = _controllers(raw.get("controllers", {}), where, any_angular, tolerance)

    return TaskSpec(
        name=name,
        source=where,
        plant=plant,
        title=text("title", name),
        thesis=text("thesis"),
        description=text("description"),
        control_timestep=float(dt),
        horizon_steps=steps,
        tolerance=tolerance,
        model=model,
        sensing=sensing,
        reference=MappingProxyType(reference),
        open_loop=MappingProxyType(open_loop),
        deadzone=deadzone,
        disturbances=tuple(disturbances),
        controllers=MappingProxyType(controllers),
        outputs=outputs,
        angular=angular,
    )


def read_toml(path: Path) -> dict[str, Any]:
    """Reads a TOML file; a syntax error becomes a one-line ConfigError."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(str(path), "", f"invalid TOML: {err}") from None
    except OSError as err:
        raise ConfigError(str(path), "", f"cannot read: {err.strerror}") from None


def task_names() -> list[str]:
    """Returns every task in the catalogue as ``plant/case``, sorted."""
    root = tasks_dir()
    return sorted(p.relative_to(root).with_suffix("").as_posix() for p in root.glob("*/*.toml"))


def task_path(name: str) -> Path:
    """Returns the TOML file of a catalogue task; unknown names raise UnknownTaskError."""
    names = task_names()
    if name not in names:
        raise UnknownTaskError(name, difflib.get_close_matches(name, names, n=3, cutoff=0.4))
    return tasks_dir() / f"{name}.toml"


def load_task(name_or_path: str | Path, **overrides: Any) -> TaskSpec:
    """Loads and validates a task by catalogue name (``srv02_rigid/sine``) or file path.

    Overrides replace keys before validation; dotted keys reach into tables
    (``load_task("srv02_rigid/sine", **{"deadzone.b_r": 0.3})``).
    """
    text = str(name_or_path)
    if text.endswith(".toml"):
        path = Path(text)
        name = (
            path.with_suffix("").name
            if path.parent.name not in plant_names()
            else f"{path.parent.name}/{path.stem}"
        )
    else:
        path = task_path(text)
        name = text
    try:
        where = path.relative_to(tasks_dir().parent).as_posix()
    except ValueError:
        where = str(path)
    raw = read_toml(path)
    if overrides:
        raw = _apply_overrides(raw, overrides)
    return parse_task(raw, name, where)
