"""ilc_mj: a MuJoCo physics-backed benchmark suite for iterative learning control.

env = ilc_mj.load("srv02_rigid/sine")            # a dm_control Environment
spec = ilc_mj.load_task("srv02_rigid/sine")      # the validated task file
"""

from __future__ import annotations

import os

# Headless by default: no display is needed to simulate or log. A user who wants the
# dm_control viewer sets MUJOCO_GL=glfw (or egl) before importing.
os.environ.setdefault("MUJOCO_GL", "disable")

from ilc_mj.config import load_task, task_names  # noqa: E402
from ilc_mj.env import make  # noqa: E402
from ilc_mj.env.spec import TaskSpec  # noqa: E402
from ilc_mj.errors import ConfigError, DivergenceError, IlcError, UnknownTaskError  # noqa: E402
from ilc_mj.run.results import Run  # noqa: E402
from ilc_mj.run.runner import run_controller, run_trials  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "DivergenceError",
    "IlcError",
    "Run",
    "TaskSpec",
    "UnknownTaskError",
    "load",
    "load_task",
    "make",
    "run_controller",
    "run_trials",
    "task_names",
]


def load(name: str, **overrides):
    """Returns the environment of catalogue task ``name`` (``"srv02_rigid/sine"``).

    ``overrides`` replace task-file keys before validation (dotted keys reach into
    tables; ``disturbances=False`` / ``deadzone=False`` switch those off).
    """
    return make(load_task(name, **overrides))
