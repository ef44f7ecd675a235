"""The plants: one module here per MJCF model in ``models/`` with the same stem.

A plant module (``ilc_mj/plants/<stem>.py`` beside ``models/<stem>.xml``) defines, in this
order: constants ``OUTPUTS`` (tracked output channels, each a named sensor),
``ANGULAR_OUTPUTS``, ``ACTUATORS``, ``BODIES`` (that disturbances may act on), a frozen
``ModelOptions`` dataclass, ``build_model(options) -> mujoco.MjModel``, a ``Physics``
subclass of :class:`ilc_mj.plants.base.TrackingPhysics` with noun accessors, and
``initial_state(physics, spec)``. The registry below finds them: adding a plant is its
MJCF, its module, its README row and its physics test.
"""

from __future__ import annotations

import importlib
import pkgutil
from types import ModuleType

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
