"""Task files: one TOML file per benchmark case in ``tasks/<plant>/<case>.toml``, over the
plant's shared ``tasks/<plant>/defaults.toml``.

:func:`load_task` is the one loader. A task is read in layers, each laid over the one
before key by key (tables merge, any other value replaces; a trajectory table, one with a
``type``, replaces as a whole; ``tolerance`` and ``tolerance_deg`` replace each other):

1. the law's gains dataclass defaults (``ilc_mj/control/policies/*.py``), and the values a
   law reads from the task where no layer gives them (``task_defaults`` on the gains
   dataclass: the drone's nominal mass and inertia from its model, the flexible arm's
   oracle dead-zone from ``[deadzone]``);
2. ``tasks/<plant>/defaults.toml``: what every task of the plant shares — the control
   period and the controllers every task runs, with their shared gains, iterations,
   table and baseline flag;
3. the task file: what the case is (reference, horizon, disturbances, tolerance, thesis
   rows, expect pins) and the gains it really changes; ``shared_controllers`` picks which
   of the plant's controllers it runs (default: all), and it may add its own;
4. overrides (``--set``, or keyword arguments of :func:`load_task`).

The whole result (and every layer's keys) is validated and returned as a frozen
:class:`TaskSpec`; any unknown key, wrong type or out-of-range value raises
:class:`~ilc_mj.errors.ConfigError` naming the file the value came from, the key and the
value. Each :class:`ControllerSpec` records where each of its values came from
(``sources``; ``ilc-mj show TASK`` prints them).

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
                     without a controller; an actuator left out holds the nominal model's
                     first keyframe (the hover thrust on the rotorcraft, 0 V on the arms)
``[deadzone]``       the actuator dead-zone of eq. 3.61, docs/conventions.md §3
                     (``enabled = false`` switches it off)
``[[disturbances]]`` repetitive disturbances (types in :class:`DisturbanceSpec`)
``[conditions]``     trial-varying conditions (noise, non-repetitive disturbances,
                     initial-state error, plant variation; :mod:`ilc_mj.env.conditions`)
``shared_controllers`` which controllers of ``defaults.toml`` the task runs (default: all)
``[controllers.<name>]`` ``law`` + gains; ``iterations``; ``tolerance``; ``table`` (the
                     thesis table the controller's row belongs to); ``baseline = true``
                     for a learning-off baseline; ``[controllers.<name>.thesis]`` the
                     thesis' reported numbers (shown beside ours in reports);
                     ``[controllers.<name>.expect]`` what the regression tests pin

``defaults.toml`` takes the same keys but ``plant``, ``title``, ``thesis``,
``description``, ``reference`` and ``shared_controllers`` (it is not a task:
:func:`task_names` leaves it out).
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import math
import numbers
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from ilc_mj.control.registry import get_law, law_names
from ilc_mj.env import references
from ilc_mj.env.conditions import format_conditions, parse_conditions
from ilc_mj.env.spec import (
    ControllerSpec,
    DeadZoneSpec,
    DisturbanceSpec,
    Expectation,
    LawContext,
    SensingSpec,
    TaskSpec,
)
from ilc_mj.errors import ConfigError, IlcError, UnknownTaskError
from ilc_mj.plants import model_file, nominal_keyframe, plant_module, plant_names
from ilc_mj.resources import tasks_dir
from ilc_mj.schema import check_keys, from_table

#: the plant layer's file name in ``tasks/<plant>/``; never a task
DEFAULTS_FILE = "defaults.toml"
#: a plant's named condition sets, ``tasks/<plant>/conditions.toml``; never a task
CONDITIONS_FILE = "conditions.toml"
#: the built-in condition set: the tasks as they are (identically reset, noise-free)
NO_CONDITIONS = "none"
#: the table of a conditions.toml that is not a set: what the bench's "Robustness" runs
ROBUSTNESS = "robustness"
#: the source label of overrides (``--set``, keyword arguments of :func:`load_task`)
OVERRIDE = "--set"
#: the source label of a gain nobody sets: the law's gains dataclass default
LAW_DEFAULT = "law default"
DEFAULT_ITERATIONS = 10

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
    "conditions",
    "shared_controllers",
    "controllers",
}
# what a plant's defaults.toml may set: everything but what names or defines a case
_DEFAULTS_KEYS = _TOP_KEYS - {"plant", "title", "thesis", "description", "reference", "shared_controllers"}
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
# keys of one table that say the same thing: a layer giving one replaces the others
_ALTERNATIVES = (frozenset({"tolerance", "tolerance_deg"}),)
_REMOVE = object()  # an override that deletes a key (``deadzone=False``)
#: the longest controller name: it is part of file names (``<task>__<controller>.npz``)
MAX_NAME = 64
_NAME = re.compile(rf"[A-Za-z0-9][A-Za-z0-9_-]{{0,{MAX_NAME - 1}}}")
#: the most control steps in a trial (T = N·Δ; 10⁷ steps are hours of simulation)
MAX_HORIZON_STEPS = 10_000_000

KeyPath = tuple[str, ...]  # a key's path in the task table: ("controllers", "ilc", "l_xy")


# --- layers ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Layer:
    """One source of task keys: its label (what ``ilc-mj show`` prints), the file an error
    in it names, and its table."""

    label: str
    where: str
    table: Mapping[str, Any]
    kind: str = "task"  # "defaults" (the plant's), "task" or "override"


@dataclass(frozen=True)
class TaskLayers:
    """A task before merging: its name, its file (``where``) and its layers, lowest first."""

    name: str
    where: str
    plant: str
    layers: tuple[Layer, ...]


def _mark(sources: dict[KeyPath, str], path: KeyPath, value: Any, label: str) -> None:
    sources[path] = label
    if isinstance(value, Mapping):
        for key, item in value.items():
            _mark(sources, (*path, key), item, label)


def _drop(sources: dict[KeyPath, str], path: KeyPath) -> None:
    for key in [k for k in sources if k[: len(path)] == path]:
        del sources[key]


def _plain(value: Any) -> Any:
    """Returns a deep copy with every mapping a dict."""
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return copy.deepcopy(value)


def _overlay(base: dict, top: Mapping, label: str, sources: dict[KeyPath, str], path: KeyPath = ()) -> None:
    """Lays ``top`` over ``base`` in place, key by key, recording each value's source."""
    for group in _ALTERNATIVES:
        if group & top.keys():
            for key in group - top.keys():
                base.pop(key, None)
                _drop(sources, (*path, key))
    for key, value in top.items():
        here = (*path, key)
        if value is _REMOVE:
            base.pop(key, None)
            _drop(sources, here)
            sources[here] = label
        elif isinstance(value, Mapping) and "type" not in value and isinstance(base.get(key), Mapping):
            base[key] = dict(base[key])
            sources[here] = label  # the table was touched here (cross-field errors blame it)
            _overlay(base[key], value, label, sources, here)
        else:
            _drop(sources, here)
            base[key] = _plain(value)
            _mark(sources, here, value, label)


def merge_layers(task: TaskLayers) -> tuple[dict[str, Any], dict[KeyPath, str]]:
    """Returns the merged task table and, by key path, the label of the layer each value
    came from. ``shared_controllers`` in a layer drops the plant's controllers it does not
    name."""
    raw: dict[str, Any] = {}
    sources: dict[KeyPath, str] = {}
    shared: list[str] = []
    for layer in task.layers:
        table = layer.table
        if "shared_controllers" in table:
            table = _pick_shared(table, raw, shared, layer.where)
            for name in set(shared) - set(raw["controllers"]):
                _drop(sources, ("controllers", name))
        _overlay(raw, table, layer.label, sources)
        if layer.kind == "defaults":
            shared = list(raw.get("controllers", {}))
    return raw, sources


def _pick_shared(table: Mapping, raw: dict, shared: list[str], where: str) -> dict:
    """Drops from ``raw`` the plant's controllers that ``table['shared_controllers']`` leaves
    out; returns ``table`` without that key."""
    wanted = table["shared_controllers"]
    if not isinstance(wanted, list) or not all(isinstance(n, str) for n in wanted):
        raise ConfigError(where, "shared_controllers", f"must be a list of controller names, got {wanted!r}")
    for name in wanted:
        if name not in shared:
            raise ConfigError(
                where,
                "shared_controllers",
                f"no shared controller {name!r} (shared: {', '.join(shared) or 'none'})",
            )
    own = table.get("controllers", {})
    for name in own if isinstance(own, Mapping) else ():
        if name in shared and name not in wanted:
            raise ConfigError(
                where,
                f"controllers.{name}",
                "is a shared controller that shared_controllers leaves out: list it there or rename it",
            )
    ctrls = raw.get("controllers", {})
    raw["controllers"] = {n: c for n, c in ctrls.items() if n not in shared or n in wanted}
    return {k: v for k, v in table.items() if k != "shared_controllers"}


def _nest(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Returns overrides as a table. Keys may be dotted (``deadzone.b_r``);
    ``disturbances=False`` and ``deadzone=False`` switch those features off."""
    nested: dict[str, Any] = {}
    for key, value in overrides.items():
        parts = key.split(".")
        if not all(parts):
            raise ConfigError(OVERRIDE, key, "empty part in a dotted key")
        node = nested
        for n, part in enumerate(parts[:-1]):
            node = node.setdefault(part, {})
            if not isinstance(node, dict):  # deadzone=false, then deadzone.b_r=0.3
                head = ".".join(parts[: n + 1])
                raise ConfigError(
                    OVERRIDE, key, f"{head} is also set to {node!r}: set {head} or keys inside it, not both"
                )
        if isinstance(node.get(parts[-1]), dict) and not isinstance(value, Mapping):
            raise ConfigError(
                OVERRIDE, key, f"keys inside {key} are also set: set {key} or keys inside it, not both"
            )
        node[parts[-1]] = value
    if nested.get("disturbances") is False:
        nested["disturbances"] = []
    if nested.get("deadzone") is False:
        nested["deadzone"] = _REMOVE
    return nested


# --- validation ------------------------------------------------------------------------


def _tolerance(table: Mapping, where: str, prefix: str, angular: bool, default: float | None) -> float:
    if "tolerance" in table and "tolerance_deg" in table:
        raise ConfigError(where, f"{prefix}tolerance", "give 'tolerance' or 'tolerance_deg', not both")
    if "tolerance_deg" in table:
        if not angular:
            raise ConfigError(
                where,
                f"{prefix}tolerance_deg",
                f"only where every output is an angle (not every one is here); use 'tolerance', "
                f"got {table['tolerance_deg']!r}",
            )
        value, key, scale = table["tolerance_deg"], "tolerance_deg", math.pi / 180.0
    elif "tolerance" in table:
        value, key, scale = table["tolerance"], "tolerance", 1.0
    elif default is not None:
        return default
    else:
        raise ConfigError(where, f"{prefix}tolerance", "is required")
    # checked after the conversion too: 5e-324° is 0 rad, a tolerance no run can meet
    if not _is_real(value) or not 0 < value < math.inf or not float(value) * scale > 0.0:
        raise ConfigError(where, f"{prefix}{key}", f"must be a number > 0 and finite, got {value!r}")
    return float(value) * scale


def _is_real(value: Any) -> bool:
    """True for a real number (numpy's too), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def _is_int(value: Any) -> bool:
    """True for an integer (numpy's too), not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_)


def _disturbance(table: Any, where: str, prefix: str) -> tuple[DisturbanceSpec, bool]:
    """Returns a disturbance, validated whether or not it is enabled, and its ``enabled``."""
    if not isinstance(table, Mapping):
        raise ConfigError(where, prefix, f"must be a table, got {table!r}")
    kind = table.get("type")
    if not isinstance(kind, str) or kind not in _DISTURBANCE_KEYS:  # a list is no type name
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
    target_key, article = ("actuator", "an") if "actuator" in _DISTURBANCE_KEYS[kind] else ("body", "a")
    target = table.get(target_key)
    if not isinstance(target, str):
        raise ConfigError(
            where, f"{prefix}.{target_key}", f"must name {article} {target_key}, got {target!r}"
        )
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
        if not _is_real(raw) or not 0 < raw < math.inf:
            raise ConfigError(where, f"{prefix}.{key}", f"must be a number > 0 and finite, got {raw!r}")
        value = float(raw)
    spec = DisturbanceSpec(
        type=kind, target=target, signals=MappingProxyType(signals), value=value, note=note
    )
    return spec, enabled


def _check_finite(traj: Any, t: np.ndarray, where: str, key: str, orders: Sequence[int] = (0,)) -> None:
    """Rejects a trajectory whose value (or derivative of order in ``orders``) is not
    finite at some sample time ``t`` (s)."""
    for order in orders:
        what = ("value", "rate", "acceleration")[order]
        try:
            with np.errstate(all="ignore"):
                values = np.broadcast_to(np.asarray(traj.evaluate(t, order), dtype=float), t.shape)
        except OverflowError:  # a Python float's power (omega**2) raises instead of giving inf
            raise ConfigError(where, key, f"its {what} overflows (a parameter too large)") from None
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            k = int(bad[0])
            raise ConfigError(where, key, f"its {what} is not finite at t = {t[k]:g} s: {float(values[k])!r}")


def _dotted(path: KeyPath) -> str:
    return ".".join(path)


def _source(sources: Mapping[KeyPath, str], path: KeyPath, default: str) -> str:
    return sources.get(path, default)


def _controllers(
    table: Any,
    where: str,
    angular: bool,
    task_tolerance: float,
    context: LawContext,
    sources: Mapping[KeyPath, str],
) -> dict:
    if not isinstance(table, Mapping):
        raise ConfigError(where, "controllers", f"must be a table, got {table!r}")
    tolerance_from = next((sources[(k,)] for k in ("tolerance", "tolerance_deg") if (k,) in sources), where)
    out = {}
    for name, raw in table.items():
        prefix = f"controllers.{name}"
        at: KeyPath = ("controllers", name)
        check_controller_name(name, where, prefix)
        if not isinstance(raw, Mapping):
            raise ConfigError(where, prefix, f"must be a table, got {raw!r}")
        law = raw.get("law")
        try:
            entry = get_law(law) if isinstance(law, str) else None
        except IlcError as err:  # a plug-in that does not load (ilc_mj/control/registry.py)
            raise ConfigError(where, f"{prefix}.law", str(err)) from None
        if entry is None:
            close = difflib.get_close_matches(str(law), law_names(), n=3)
            raise ConfigError(
                where,
                f"{prefix}.law",
                f"unknown law {law!r} (known: {', '.join(law_names())}"
                + (f"; closest: {', '.join(close)}" if close else "")
                + ")",
            )
        if entry.plants and context.plant not in entry.plants:
            raise ConfigError(
                where,
                f"{prefix}.law",
                f"law {law!r} applies to {', '.join(entry.plants)}, not to plant {context.plant!r}",
            )
        gains_cls = entry.gains
        gains_table = {k: v for k, v in raw.items() if k not in _CONTROLLER_KEYS}
        origin = {k: _source(sources, (*at, k), where) for k in gains_table}
        # values the law reads from the task (its model, its dead-zone) where no layer gives them
        hook = getattr(gains_cls, "task_defaults", None)
        derived = hook(gains_table, context) if hook is not None else {}
        for key, (value, src) in derived.items():
            if key not in gains_table:
                gains_table[key] = value
                origin[key] = src
        gains = from_table(gains_cls, gains_table, where, prefix)
        iterations = raw.get("iterations", DEFAULT_ITERATIONS)
        if not _is_int(iterations) or iterations < 1:
            raise ConfigError(where, f"{prefix}.iterations", f"must be an integer >= 1, got {iterations!r}")
        iterations = int(iterations)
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
            isinstance(v, str) or (_is_real(v) and math.isfinite(v)) for v in thesis.values()
        ):
            raise ConfigError(
                where, f"{prefix}.thesis", f"must be a table of finite numbers and strings, got {thesis!r}"
            )
        baseline = raw.get("baseline", False)
        if not isinstance(baseline, bool):
            raise ConfigError(where, f"{prefix}.baseline", f"must be true or false, got {baseline!r}")
        provenance = {f.name: origin.get(f.name, LAW_DEFAULT) for f in dataclasses.fields(gains_cls)}
        own_tolerance = next((k for k in ("tolerance", "tolerance_deg") if k in raw), None)
        provenance.update(
            law=_source(sources, (*at, "law"), where),
            iterations=_source(sources, (*at, "iterations"), f"default ({DEFAULT_ITERATIONS})"),
            tolerance=(
                _source(sources, (*at, own_tolerance), where)
                if own_tolerance
                else f"the task's tolerance ({tolerance_from})"
            ),
            table=_source(sources, (*at, "table"), "default"),
            baseline=_source(sources, (*at, "baseline"), "default"),
            expect=_source(sources, (*at, "expect"), "none"),
            thesis=_source(sources, (*at, "thesis"), "none"),
        )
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
            sources=MappingProxyType(provenance),
        )
    return out


def check_controller_name(name: Any, where: str, key: str = "controllers") -> str:
    """Returns ``name`` if it may name a controller. A controller name is part of file
    names (``runs/<task>__<name>.json``), so it is letters, digits, ``_`` and ``-`` only
    (no ``..``, ``/`` or control characters), at most ``MAX_NAME`` characters."""
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise ConfigError(
            where,
            key,
            f"controller names are file names: letters, digits, _ and - (starting with a letter or "
            f"digit), at most {MAX_NAME} characters, got {name!r}",
        )
    return name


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
            raise ConfigError("--set", repr(item), "expected key=value")  # repr: one line, whatever it holds
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text
        out[key.strip()] = value
    return out


def parse_task(
    raw: Mapping[str, Any],
    name: str,
    where: str,
    sources: Mapping[KeyPath, str] | None = None,
    layers: tuple[str, ...] = (),
) -> TaskSpec:
    """Validates a merged task table (already read from TOML) and returns its TaskSpec.

    ``sources`` (from :func:`merge_layers`) says which layer each value came from; without
    it every value is the task file's."""
    sources = {} if sources is None else sources
    check_keys(raw, _TOP_KEYS - {"shared_controllers"}, where)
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
    if not _is_real(dt) or not 0 < dt <= 1.0:
        raise ConfigError(where, "control_timestep", f"must be a number in (0, 1] s, got {dt!r}")
    steps = raw.get("horizon_steps")
    if not _is_int(steps) or not 1 <= steps <= MAX_HORIZON_STEPS:
        raise ConfigError(
            where, "horizon_steps", f"must be an integer in [1, {MAX_HORIZON_STEPS}], got {steps!r}"
        )
    steps = int(steps)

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
    key = nominal_keyframe(plant)
    held = {} if key is None else key.ctrl  # an actuator left out holds the keyframe's ctrl
    open_loop = {
        a: references.build(open_table.get(a, held.get(a, 0.0)), f"{where}: open_loop.{a}")
        for a in module.ACTUATORS
    }

    deadzone = None
    if "deadzone" in raw:
        deadzone = from_table(DeadZoneSpec, raw["deadzone"], where, "deadzone")
        if not deadzone.actuators:
            raise ConfigError(where, "deadzone.actuators", "is empty: name the actuators it acts on")
        twice = sorted({a for a in deadzone.actuators if deadzone.actuators.count(a) > 1})
        if twice:
            raise ConfigError(
                where, "deadzone.actuators", f"lists {twice[0]!r} twice, got {list(deadzone.actuators)!r}"
            )
        for act in deadzone.actuators:
            if act not in module.ACTUATORS:
                raise ConfigError(
                    where,
                    "deadzone.actuators",
                    f"unknown actuator {act!r} (known: {', '.join(module.ACTUATORS)})",
                )
        if not deadzone.enabled:
            deadzone = None

    # every signal finite at every sample time (derivatives too, for the reference): finite
    # parameters may still overflow (amplitude 1e308 plus offset 1e308)
    t_k = np.arange(steps) * float(dt)
    for ch, traj in reference.items():
        _check_finite(traj, t_k, where, f"reference.{ch}", orders=(0, 1, 2))
    for a, traj in open_loop.items():
        _check_finite(traj, t_k, where, f"open_loop.{a}")

    dist_list = raw.get("disturbances", [])
    if not isinstance(dist_list, list):
        raise ConfigError(where, "disturbances", f"must be an array of tables, got {dist_list!r}")
    disturbances = []
    for k, table in enumerate(dist_list):
        spec, enabled = _disturbance(table, where, f"disturbances[{k}]")
        known = module.ACTUATORS if spec.type in ("input", "actuator_gain") else module.BODIES
        if spec.target not in known:
            key_name = "actuator" if spec.type in ("input", "actuator_gain") else "body"
            raise ConfigError(
                where,
                f"disturbances[{k}].{key_name}",
                f"unknown {key_name} {spec.target!r} (known: {', '.join(known)})",
            )
        for signal_key, traj in spec.signals.items():
            _check_finite(traj, t_k, where, f"disturbances[{k}].{signal_key}")
        if enabled:  # a disabled one is still checked: switching it on must not fail later
            disturbances.append(spec)

    all_angular = all(angular)  # tolerance_deg: only where every output is an angle
    tolerance = _tolerance(raw, where, "", all_angular, None)
    context = LawContext(
        plant=plant,
        deadzone=deadzone,
        sources=MappingProxyType(
            {_dotted(p): s for p, s in sources.items() if p[:1] == ("deadzone",)}
            | {
                f"deadzone.{f.name}": "DeadZoneSpec default"
                for f in dataclasses.fields(DeadZoneSpec)
                if ("deadzone", f.name) not in sources
            }
        ),
    )
    controllers = _controllers(raw.get("controllers", {}), where, all_angular, tolerance, context, sources)
    conditions = parse_conditions(raw.get("conditions"), where, plant, model, float(dt))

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
        conditions=conditions,
        layers=layers,
    )


# --- files -----------------------------------------------------------------------------


@functools.lru_cache(maxsize=256)
def _parse_toml(data: bytes) -> MappingProxyType[str, Any]:
    # keyed by the file's bytes, not its (mtime, size): a file rewritten within the
    # file system's timestamp tick at the same size (tests edit task files) must not read
    # stale; reading the bytes is cheap, tomllib's pure-Python parse is not (a task loads
    # 2-3 files). Errors are not cached (lru_cache does not cache exceptions).
    return MappingProxyType(tomllib.loads(data.decode()))


def _thawed(value: Any) -> Any:
    """Returns a fresh copy of a parsed TOML value's dicts and lists (the scalars are immutable)."""
    if isinstance(value, Mapping):
        return {k: _thawed(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_thawed(v) for v in value]
    return value


def read_toml(path: Path) -> dict[str, Any]:
    """Reads a TOML file (a copy of its table, parsed once per content); a syntax error
    becomes a one-line ConfigError."""
    try:
        with open(path, "rb") as f:
            data = f.read()
        return _thawed(_parse_toml(data))
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(str(path), "", f"invalid TOML: {err}") from None
    except UnicodeDecodeError as err:  # Latin-1, UTF-16, binary: TOML is UTF-8
        raise ConfigError(
            str(path), "", f"not UTF-8 text (byte {err.start}: {err.object[err.start : err.start + 1]!r})"
        ) from None
    except RecursionError:  # tomllib parses nested arrays and tables recursively
        raise ConfigError(str(path), "", "invalid TOML: nested too deep") from None
    except OSError as err:
        raise ConfigError(str(path), "", f"cannot read: {err.strerror}") from None


def task_names() -> list[str]:
    """Returns every task in the catalogue as ``plant/case``, sorted (a plant's
    ``defaults.toml`` is not a task)."""
    root = tasks_dir()
    return sorted(
        p.relative_to(root).with_suffix("").as_posix()
        for p in root.glob("*/*.toml")
        if p.name not in (DEFAULTS_FILE, CONDITIONS_FILE)
    )


def task_path(name: str) -> Path:
    """Returns the TOML file of a catalogue task; unknown names raise UnknownTaskError."""
    names = task_names()
    if name not in names:
        raise UnknownTaskError(name, difflib.get_close_matches(name, names, n=3, cutoff=0.4))
    return tasks_dir() / f"{name}.toml"


def defaults_path(plant: str) -> Path:
    """Returns ``tasks/<plant>/defaults.toml``, the plant layer (it need not exist)."""
    return tasks_dir() / plant / DEFAULTS_FILE


def _label(path: Path) -> str:
    try:
        return path.resolve().relative_to(tasks_dir().parent.resolve()).as_posix()
    except ValueError:
        return str(path)


def read_layers(name_or_path: str | Path, **overrides: Any) -> TaskLayers:
    """Reads a task's layers (plant defaults, the task file, the overrides), unmerged."""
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
    where = _label(path)
    if path.name in (DEFAULTS_FILE, CONDITIONS_FILE):
        raise ConfigError(where, "", f"a plant's {path.name} is not a task")
    raw = references.anchor_files(read_toml(path), path.parent)  # data files: beside the task file
    plant = overrides.get("plant", raw.get("plant"))
    if plant not in plant_names():
        raise ConfigError(where, "plant", f"unknown plant {plant!r} (known: {', '.join(plant_names())})")
    if path.parent.resolve() == (tasks_dir() / path.parent.name).resolve() and path.parent.name != plant:
        raise ConfigError(where, "plant", f"{plant!r}, but the file is in tasks/{path.parent.name}/")
    layers = []
    shared = defaults_path(plant)
    if shared.is_file():
        shared_where = _label(shared)
        table = references.anchor_files(read_toml(shared), shared.parent)
        check_keys(table, _DEFAULTS_KEYS, shared_where)
        layers.append(Layer(shared_where, shared_where, table, "defaults"))
    layers.append(Layer(where, where, raw, "task"))
    if overrides:
        layers.append(Layer(OVERRIDE, where, _nest(overrides), "override"))
    return TaskLayers(name=name, where=where, plant=plant, layers=tuple(layers))


_PART = re.compile(r"[^.\[\]]+")


def _blame(err: ConfigError, task: TaskLayers, sources: Mapping[KeyPath, str]) -> ConfigError:
    """Returns ``err`` naming the file its key came from (a plant's defaults.toml, say),
    or ``err`` itself when that is the task file."""
    if not err.where.startswith(task.where):
        return err
    inner = err.where[len(task.where) :].lstrip(": ")
    parts = tuple(_PART.findall(f"{inner}.{err.key}" if inner else err.key))
    parts = tuple(p for p in parts if not p.isdigit())
    label = next((sources[parts[:n]] for n in range(len(parts), 0, -1) if parts[:n] in sources), None)
    files = {layer.label: layer.where for layer in task.layers}
    where = files.get(label, task.where)
    if where == task.where:
        return err
    head = f"{err.where}: {err.key}: " if err.key else f"{err.where}: "
    message = str(err)[len(head) :]
    return ConfigError(where + err.where[len(task.where) :], err.key, message)


def build_task(task: TaskLayers) -> TaskSpec:
    """Merges a task's layers and validates the result (see the module docstring)."""
    raw, sources = merge_layers(task)
    files = tuple(layer.label for layer in task.layers)
    try:
        return parse_task(raw, task.name, task.where, sources, files)
    except ConfigError as err:
        raise _blame(err, task, sources) from None


def load_task(name_or_path: str | Path, **overrides: Any) -> TaskSpec:
    """Loads and validates a task by catalogue name (``srv02_rigid/sine``) or file path.

    Overrides replace keys before validation; dotted keys reach into tables
    (``load_task("srv02_rigid/sine", **{"deadzone.b_r": 0.3})``).
    """
    return build_task(read_layers(name_or_path, **overrides))


# --- named condition sets --------------------------------------------------------------


def conditions_path(plant: str) -> Path:
    """Returns ``tasks/<plant>/conditions.toml``, the plant's named condition sets."""
    return tasks_dir() / plant / CONDITIONS_FILE


def _flatten(table: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in table.items():
        if isinstance(value, Mapping):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def condition_sets(plant: str) -> dict[str, dict[str, Any]]:
    """Returns a plant's named condition sets, ``none`` first: name -> its task-key
    overrides (``conditions.noise.servo_angle.std`` …, as ``load_task`` takes them).

    A set is a table of ``tasks/<plant>/conditions.toml`` holding ``[conditions]`` keys of a
    task (and an optional ``note``); the table ``robustness`` is not a set
    (:func:`robustness_plan`). ``none`` is built in: no conditions."""
    path = conditions_path(plant)
    sets: dict[str, dict[str, Any]] = {NO_CONDITIONS: {}}
    raw = read_toml(path) if path.is_file() else {}
    for name, table in raw.items():
        if name == ROBUSTNESS:
            continue
        if not isinstance(table, Mapping) or name == NO_CONDITIONS:
            why = "is built in" if name == NO_CONDITIONS else "must be a table of [conditions] keys"
            raise ConfigError(_label(path), name, f"{name!r} {why}")
        keys = {k: v for k, v in table.items() if k != "note"}
        sets[name] = _flatten(keys, "conditions.")
    return sets


def condition_overrides(plant: str, name: str) -> dict[str, Any]:
    """Returns the task-key overrides of condition set ``name`` of ``plant``; an unknown
    name is a one-line ConfigError listing the known ones."""
    sets = condition_sets(plant)
    if name not in sets:
        raise ConfigError(
            _label(conditions_path(plant)), name, f"unknown condition set (known: {', '.join(sets)})"
        )
    return dict(sets[name])


def condition_note(plant: str, name: str) -> str:
    """Returns the ``note`` of a plant's condition set ("" for ``none`` or none given)."""
    path = conditions_path(plant)
    table = read_toml(path).get(name, {}) if path.is_file() and name != NO_CONDITIONS else {}
    return str(table.get("note", "")) if isinstance(table, Mapping) else ""


def robustness_plan(plant: str) -> dict[str, list[str]]:
    """Returns the plant's default conditions for the bench report's "Robustness" section,
    the ``[robustness]`` table of its conditions.toml: ``tasks`` (case names of the plant),
    ``controllers`` and ``conditions`` (set names); empty lists where it has none."""
    path = conditions_path(plant)
    table = read_toml(path).get(ROBUSTNESS, {}) if path.is_file() else {}
    out: dict[str, list[str]] = {}
    for key in ("tasks", "controllers", "conditions"):
        value = table.get(key, [])
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise ConfigError(_label(path), f"{ROBUSTNESS}.{key}", f"{value!r}: expected a list of names")
        out[key] = value
    unknown = set(table) - set(out)
    if unknown:
        raise ConfigError(_label(path), f"{ROBUSTNESS}.{sorted(unknown)[0]}", "unknown key")
    return out


# --- ilc-mj show -----------------------------------------------------------------------


def _value(value: Any) -> str:
    return repr(value) if not isinstance(value, str) else f'"{value}"'


def describe_task(spec: TaskSpec) -> str:
    """Returns what ``ilc-mj show`` prints: every controller with its law, each resolved
    gain and where it came from, its iterations, tolerance and expect."""
    degrees = all(spec.angular)  # a tolerance in rad when every output is an angle

    def tol(value: float) -> str:
        return f"{math.degrees(value):.6g}° ({value!r} rad)" if degrees else repr(value)

    lines = [
        f"{spec.name}: {spec.title}",
        f"  read from: {' < '.join((LAW_DEFAULT + 's', model_file(spec.plant), *spec.layers))}",
        f"  plant {spec.plant}; horizon {spec.horizon_steps} × {spec.control_timestep!r} s = "
        f"{spec.duration:g} s; tolerance {tol(spec.tolerance)}",
    ]
    lines += [f"  conditions: {line}" for line in format_conditions(spec.conditions)]
    for name, ctrl in spec.controllers.items():
        src = ctrl.sources
        expect = (
            "-"
            if ctrl.expect is None
            else ", ".join(
                f"{k} = {tol(v) if k == 'tolerance' else repr(v)}"
                for k, v in dataclasses.asdict(ctrl.expect).items()
            )
        )
        rows = [(f.name, _value(getattr(ctrl.gains, f.name))) for f in dataclasses.fields(ctrl.gains)]
        rows += [
            ("iterations", repr(ctrl.iterations)),
            ("tolerance", tol(ctrl.tolerance)),
            ("table", _value(ctrl.table)),
            ("baseline", repr(ctrl.baseline)),
        ]
        width = max(len(k) for k, _ in rows)
        vwidth = max(len(v) for _, v in rows)
        lines.append(f"[{name}] law {ctrl.law}: {get_law(ctrl.law).summary}  ({src.get('law', '')})")
        lines += [f"  {k:<{width}}  {v:<{vwidth}}  {src.get(k, '')}" for k, v in rows]
        lines.append(f"  {'expect':<{width}}  {expect}  ({src.get('expect', '')})")
        if ctrl.thesis:
            lines.append(f"  {'thesis':<{width}}  {', '.join(ctrl.thesis)}  ({src.get('thesis', '')})")
    return "\n".join(lines)
