"""Shared by every test module: headless MuJoCo, and one cache of whole ILC runs per worker.

Several modules check the same run (tests/test_convergence.py pins a task's converged-at
iteration; tests/test_quadrotor.py and tests/test_flexible.py check more claims on that very
run). Each run is made once per pytest process; the tests that share it carry the
``xdist_group`` mark :func:`run_group` gives, so that ``make test`` (``--dist loadgroup``) sends
them to the same worker.
"""

from __future__ import annotations

import copy
import importlib.metadata
import importlib.util
import os
from typing import TYPE_CHECKING, Any

import pytest

os.environ.setdefault("MUJOCO_GL", "disable")

if TYPE_CHECKING:
    from ilc_mj.run.results import Run


def run_group(task: str) -> pytest.MarkDecorator:
    """The mark of every test that reads one of ``task``'s cached runs: one worker runs them."""
    return pytest.mark.xdist_group(f"runs:{task}")


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Keeps ``--dist loadgroup`` grouping on pytest ≥ 9.2 (``make test``).

    pytest-xdist 3.8.0 tells its scheduler a test's group by appending ``@<group>`` to the
    worker's node id through ``item._nodeid``, which pytest 9.2 no longer reads (it keeps
    the id as a structured ``item._id``): the suffix is lost, and every group is spread
    over the workers, each making the group's runs again (pytest-dev/pytest-xdist#1386,
    open). This appends the same suffix, the same way xdist names it, where pytest 9.2
    reads it; it does nothing where xdist's own suffix took (older pytest) or outside
    ``--dist loadgroup``."""
    if not getattr(config.option, "loadgroup", False):  # set on xdist workers only
        return
    for item in items:
        names = {
            str(mark.args[0] if mark.args else mark.kwargs.get("name", "default"))
            for mark in item.iter_markers("xdist_group")
        }
        suffix = f"@{'_'.join(sorted(names))}"
        if names and not item.nodeid.endswith(suffix) and hasattr(item, "_id"):
            item._id = type(item._id).parse(item.nodeid + suffix)


class RunCache:
    """Whole runs of catalogue tasks, each made once in this process, keyed by (task,
    controller, K, overrides). A failure (an exception, or a pin that does not hold) is kept
    and raised again to every test that asks, without running again. Each caller gets its own
    shallow copy: setting ``run.tolerance`` does not change what the next caller reads (the
    arrays are shared: read them, do not write them)."""

    def __init__(self) -> None:
        self._made: dict[tuple, Run | BaseException] = {}

    def _once(self, key: tuple, make) -> Run:
        if key not in self._made:
            try:
                self._made[key] = make()
            except Exception as err:  # noqa: BLE001 - kept, raised again below
                self._made[key] = err
        made = self._made[key]
        if isinstance(made, BaseException):
            raise made
        return copy.copy(made)

    def run(self, task: str, controller: str, iterations: int, **overrides: Any) -> Run:
        """``run_controller(load_task(task, **overrides), controller, iterations)``."""
        # ilc_mj is imported where a run is made, not at the top of this file: pytest-xdist's
        # controller process loads this file too, runs no test, and would import ilc_mj (~2 s)
        # before it starts the workers
        from ilc_mj.config import load_task
        from ilc_mj.run.runner import run_controller

        key = ("run", task, controller, iterations, tuple(sorted(overrides.items())))
        return self._once(key, lambda: run_controller(load_task(task, **overrides), controller, iterations))

    def converges(self, task: str, controller: str, **overrides: Any) -> Run:
        """``assert_converges(task, controller, **overrides)`` (the pinned iteration and
        tolerance of the task's ``[expect]`` table), on the run :meth:`run` makes."""
        from ilc_mj.testing import assert_converges  # see run()

        key = ("converges", task, controller, tuple(sorted(overrides.items())))

        def make() -> Run:
            def runner(spec, name, iterations):
                return self.run(task, name, iterations, **overrides)

            return assert_converges(task, controller, runner=runner, **overrides)

        return self._once(key, make)


@pytest.fixture(scope="session")
def runs() -> RunCache:
    """This worker's :class:`RunCache`."""
    return RunCache()


@pytest.fixture(scope="session")
def pip_build_flags() -> list[str]:
    """``["--no-build-isolation"]`` where this interpreter's setuptools builds wheels itself
    (setuptools ≥ 70.1, which has bdist_wheel, as the dev extra pins, or ``wheel``
    installed), else ``[]``: an isolated build sets up a build env per pip call (~1.7 CPU-s)."""
    try:  # pip runs as this interpreter (sys.executable): its setuptools is this process's
        version = tuple(int(x) for x in importlib.metadata.version("setuptools").split(".")[:2])
    except (importlib.metadata.PackageNotFoundError, ValueError):
        version = (0, 0)
    ok = version >= (70, 1) or importlib.util.find_spec("wheel") is not None
    return ["--no-build-isolation"] if ok else []
