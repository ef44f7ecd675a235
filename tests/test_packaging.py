"""The wheel ships models/ and tasks/: every task loads from a wheel used outside the repo."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

CHECK = """
import pathlib, sys
import ilc_mj
from ilc_mj.resources import models_dir, tasks_dir
pkg = pathlib.Path(ilc_mj.__file__).resolve().parent
assert pkg.is_relative_to(pathlib.Path(sys.argv[1]).resolve()), pkg
assert models_dir().is_relative_to(pkg) and tasks_dir().is_relative_to(pkg), models_dir()
names = ilc_mj.task_names()
for name in names:
    env = ilc_mj.load(name, horizon_steps=2)
    env.reset()
print(len(names))
"""


@pytest.mark.slow
def test_every_task_loads_from_the_installed_wheel(tmp_path, pip_build_flags):
    wheels, target, elsewhere = tmp_path / "wheels", tmp_path / "site", tmp_path / "cwd"
    elsewhere.mkdir()
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--quiet",
            *pip_build_flags,
            "-w",
            str(wheels),
            str(ROOT),
        ],
        check=True,
    )
    (wheel,) = wheels.glob("ilc_mj-*.whl")
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "--quiet", "--target", str(target), str(wheel)],
        check=True,
    )
    env = {**os.environ, "PYTHONPATH": str(target), "MUJOCO_GL": "disable"}
    proc = subprocess.run(
        [sys.executable, "-c", CHECK, str(target)], cwd=elsewhere, env=env, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    from ilc_mj.config import task_names

    assert int(proc.stdout.strip()) == len(task_names())
