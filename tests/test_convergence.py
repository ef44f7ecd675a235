"""Regression tests on convergence: every (task, controller) with an [expect] table.

Slow (they run whole ILC runs) and run in CI. Failure messages name the pair, the
iteration reached and the bound (``ilc_mj.testing.assert_converges``).
"""

import numpy as np
import pytest
from conftest import run_group

from ilc_mj.config import load_task, task_names
from ilc_mj.run.runner import run_controller
from ilc_mj.testing import assert_monotone

PINNED = [
    (task, name)
    for task in task_names()
    for name, ctrl in load_task(task).controllers.items()
    if ctrl.expect is not None
]
#: the pairs whose max |e| must fall over their first iterations
MONOTONE = [p for p in PINNED if load_task(p[0]).controllers[p[1]].expect.monotone_iterations]


def _pairs(pairs):
    """``pairs`` as parameters, each in its task's run group (the worker that made the run)."""
    return [pytest.param(t, c, marks=run_group(t), id=f"{t}:{c}") for t, c in pairs]


pytestmark = pytest.mark.slow


@pytest.mark.parametrize("task, controller", _pairs(PINNED))
def test_converges_within_its_pinned_iteration(runs, task, controller):
    runs.converges(task, controller)


@pytest.mark.parametrize("task, controller", _pairs(MONOTONE))
def test_max_error_decreases_over_the_first_iterations(runs, task, controller):
    # PD-type ILC: |1 − Γ·P(jω)(jω − R)| < 1 above 0.15 rad/s for the SRV02, and the
    # adaptive law's Lyapunov argument (thesis eq. 3.55): both must improve every trial
    # until they reach the noise floor.
    expect = load_task(task).controllers[controller].expect
    assert_monotone(runs.converges(task, controller), expect.monotone_iterations)


@run_group("srv02_rigid/sine")
def test_table_3_2_pd_type_has_no_response_in_trial_1(runs):
    run = runs.converges("srv02_rigid/sine", "pd")
    assert np.max(np.abs(run.y[0])) < 0.01 * np.max(np.abs(run.y_d[0])), "PD trial 1 moved"
    assert run.converged_at <= 10 and np.degrees(run.max_error[9, 0]) <= 0.6


@run_group("srv02_rigid/sine")
def test_table_3_2_adaptive_tracks_in_trial_1_and_beats_pd(runs):
    adaptive = runs.converges("srv02_rigid/sine", "adaptive")
    pd = runs.converges("srv02_rigid/sine", "pd")
    assert adaptive.max_error[0, 0] < 0.5 * np.max(np.abs(adaptive.y_d[0])), "no tracking in trial 1"
    assert adaptive.converged_at <= 9 and np.degrees(adaptive.max_error[8, 0]) < 0.35
    assert adaptive.converged_at < pd.converged_at, (adaptive.converged_at, pd.converged_at)


@run_group("srv02_rigid/sine")
def test_make_test_keeps_a_run_group_on_one_worker(request):
    """``make test`` (``--dist loadgroup``) sends a group's tests to one worker, which makes
    the group's runs once, only if the node id the worker reports ends with the group's name
    (tests/conftest.py: what pytest 9.2 changed)."""
    if not getattr(request.config.option, "loadgroup", False):
        pytest.skip("not a pytest-xdist worker under --dist loadgroup")
    assert request.node.nodeid.endswith("@runs:srv02_rigid/sine"), request.node.nodeid


def test_feedback_alone_does_not_converge():
    run = run_controller(load_task("srv02_rigid/sine"), "adaptive_off", iterations=2)
    assert run.converged_at is None and np.array_equal(run.max_error[0], run.max_error[1])


def test_p_type_on_the_angle_does_not_converge():
    # A documented limitation, pinned: with P(s) = K/(s(τs+1)) from volts to angle,
    # |1 − p·P(jω)| > 1 at low frequency for every p > 0, so P-type ILC (eq. 2.4) grows
    # the slow part of the error. If this starts converging, the model or law changed.
    run = run_controller(load_task("srv02_rigid/sine_realistic"), "p", iterations=4)
    assert run.converged_at is None
    assert run.max_error[1, 0] > run.max_error[0, 0]
