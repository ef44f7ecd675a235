"""The plants: one module here per MJCF model in ``models/`` with the same stem.

A plant module (``ilc_mj/plants/<stem>.py`` beside ``models/<stem>.xml``) defines, in this
order: constants ``OUTPUTS`` (tracked output channels, each a named sensor),
``ANGULAR_OUTPUTS``, ``ACTUATORS``, ``BODIES`` (that disturbances may act on), a frozen
``ModelOptions`` dataclass, ``build_model(options) -> mujoco.MjModel``, a ``Physics``
subclass of :class:`ilc_mj.plants.base.TrackingPhysics` with noun accessors, and
``initial_state(physics, spec)``. The registry below finds them, and the task loader, the
benchmark's quick mode, the CLI and the tests read the plants from it: adding a plant is its
MJCF, its module, its README row and its physics test (its tasks, if any, go in
``tasks/<stem>/``).
"""

from __future__ import annotations

import functools
import importlib
import pkgutil
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType, ModuleType

from ilc_mj.resources import models_dir


def plant_names() -> tuple[str, ...]:
    """Returns every plant: the modules of this package that have a model of the same stem."""
    models = {p.stem for p in models_dir().glob("*.xml")}
    return tuple(sorted(m.name for m in pkgutil.iter_modules(__path__) if m.name in models))


def plant_module(plant: str) -> ModuleType:
    """Returns the module of a plant (``ilc_mj.plants.<plant>``)."""
    if plant not in plant_names():
        raise KeyError(plant)
    return importlib.import_module(f"{__name__}.{plant}")


def model_file(plant: str) -> str:
    """Returns the plant's MJCF as the docs name it (``models/qdrone.xml``)."""
    return f"models/{plant}.xml"


@dataclass(frozen=True)
class Keyframe:
    """A keyframe of a nominal model: its name and the control it holds per actuator."""

    name: str
    ctrl: Mapping[str, float]


@functools.cache
def nominal_keyframe(plant: str) -> Keyframe | None:
    """Returns the first keyframe of the plant's nominal model (default ``ModelOptions``),
    or None if it has none: ``hover`` on the rotorcraft (each rotor at m·g/4, N), ``home``
    on the arms (0 V). A task's open-loop input defaults to its ``ctrl``."""
    model = plant_module(plant).build_model()
    if model.nkey == 0:
        return None
    key = model.key(0)
    ctrl = {model.actuator(i).name: float(key.ctrl[i]) for i in range(model.nu)}
    return Keyframe(name=key.name, ctrl=MappingProxyType(ctrl))
