"""Assertions for pinning controllers in regression tests — ours and a user's.

from ilc_mj.testing import assert_converges
assert_converges("srv02_rigid/sine", "pd", within=10)
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ilc_mj.config import load_task
from ilc_mj.env.spec import TaskSpec
from ilc_mj.run.results import Run
from ilc_mj.run.runner import configured_controller, run_controller


def _spec(task: str | TaskSpec, **overrides) -> TaskSpec:
    return task if isinstance(task, TaskSpec) else load_task(task, **overrides)


def assert_converges(
    task: str | TaskSpec,
    controller: str,
    within: int | None = None,
    tolerance: float | None = None,
    iterations: int | None = None,
    runner: Callable[[TaskSpec, str, int], Run] = run_controller,
    **overrides,
) -> Run:
    """Runs ``controller`` on ``task`` and fails unless it converges by iteration ``within``.

    ``within`` and ``tolerance`` (task output units) default to the controller's
    ``[expect]`` table; ``iterations`` to the controller's run length (at least
    ``within`` + 2, so that "stays converged" is checked). ``runner(spec, controller,
    iterations)`` makes the run (a test suite may pass one that reuses runs it has made
    already). Returns the run.
    """
    spec = _spec(task, **overrides)
    ctrl = configured_controller(spec, controller)
    expect = ctrl.expect
    if within is None:
        if expect is None:
            raise ValueError(f"{spec.name}/{controller}: no [expect] in the task file; give within=")
        within = expect.converged_within
    if tolerance is None:
        tolerance = expect.tolerance if expect is not None else ctrl.tolerance
    iterations = iterations or max(ctrl.iterations, within + 2)
    run = runner(spec, controller, iterations)
    label = f"{spec.name} · {controller}"
    assert run.status == "complete", f"{label}: run {run.status}: {run.message}"
    run.tolerance = tolerance
    reached = run.converged_at
    scale = run.display_scale()
    trace = ", ".join(" ".join(f"{v:.3g}" for v in row) for row in run.max_error * scale)
    assert reached is not None and reached <= within, (
        f"{label}: converged at iteration {reached} (bound {within}, tolerance "
        f"{_fmt_tol(tolerance, run)}, {iterations} trials); max|e| per trial: {trace}"
    )
    return run


def assert_monotone(run: Run, iterations: int) -> None:
    """Fails unless max |e| decreases strictly from trial to trial over the first
    ``iterations`` learning updates (trials 1 … iterations + 1), on every channel. Fails
    too when there is nothing to check: ``iterations`` < 1, or a run with fewer than
    ``iterations + 1`` trials."""
    label = f"{run.task} · {run.controller}"
    assert iterations >= 1, f"{label}: assert_monotone over {iterations} updates checks nothing"
    assert run.iterations >= iterations + 1, (
        f"{label}: {iterations} updates need {iterations + 1} trials; the run has {run.iterations}"
        + (f" ({run.status}: {run.message})" if run.status != "complete" else "")
    )
    max_e = run.max_error[: iterations + 1]
    worse = np.flatnonzero(np.any(np.diff(max_e, axis=0) >= 0, axis=1))
    assert worse.size == 0, (
        f"{label}: max|e| did not decrease from trial {worse[0] + 1} to "
        f"{worse[0] + 2}: {max_e[worse[0]].tolist()} -> {max_e[worse[0] + 1].tolist()}"
    )


def _fmt_tol(tolerance: float, run: Run) -> str:
    if any(run.angular):
        return f"{np.degrees(tolerance):.3g} deg"
    return f"{tolerance:.3g}"
