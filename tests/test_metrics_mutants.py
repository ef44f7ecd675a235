"""ilc_mj/run/metrics.py against hand-computed values: per-trial max |e| and RMS on
(trial, time, channel) arrays, the converged-at iteration (docs/conventions.md §6), the
saturation test and both rules of a diverging learning run, at and around their limits."""

from __future__ import annotations

import numpy as np
import pytest

from ilc_mj.run import metrics


def test_max_abs_and_rms_reduce_over_time_per_trial_and_channel():
    x = np.array(
        [
            [[1.0, -4.0], [-3.0, 2.0], [2.0, 0.0]],
            [[0.5, 1.0], [0.5, -1.0], [-0.5, 1.0]],
        ]
    )  # (2 trials, 3 samples, 2 channels)
    np.testing.assert_array_equal(metrics.max_abs(x), [[3.0, 4.0], [0.5, 1.0]])
    np.testing.assert_allclose(metrics.rms(x), [[np.sqrt(14 / 3), np.sqrt(20 / 3)], [0.5, 1.0]])


@pytest.mark.parametrize(
    "errors, expected",
    [
        ([0.5, 0.5, 0.5], 1),  # within from trial 1
        ([2.0, 0.5, 0.5], 2),
        ([0.5, 2.0, 0.5], 3),  # left the band at 2: converged only when it stays
        ([2.0, 2.0, 1.0], 3),  # exactly at the tolerance counts
        ([0.5, 0.5, 2.0], None),  # the last trial is out
        ([], None),
    ],
)
def test_converged_at(errors, expected):
    max_error = np.array(errors, dtype=float).reshape(-1, 1)
    assert metrics.converged_at(max_error, 1.0) == expected


def test_converged_at_needs_every_channel_within_its_own_tolerance():
    max_error = np.array([[0.5, 3.0], [0.5, 1.5], [0.9, 1.9]])
    assert metrics.converged_at(max_error, np.array([1.0, 2.0])) == 2
    assert metrics.converged_at(max_error, 1.0) is None
    assert metrics.converged_at(max_error, np.array([1.0, 1.0])) is None


def test_saturated_is_per_trial_within_a_fraction_of_the_range():
    lower, upper = np.array([-10.0, 0.0]), np.array([10.0, 5.0])
    margin = metrics.SATURATION_FRACTION * (upper - lower)
    free = np.array([[[0.0, 2.0], [9.9, 4.9]]])
    at_upper = np.array([[[0.0, 2.0], [10.0 - margin[0], 1.0]]])
    at_lower = np.array([[[0.0, 0.0 + margin[1]], [1.0, 1.0]]])
    near = np.array([[[0.0, 5.0 - 2 * margin[1]], [-10.0 + 2 * margin[0], 1.0]]])
    u = np.concatenate([free, at_upper, at_lower, near])
    np.testing.assert_array_equal(metrics.saturated(u, lower, upper), [False, True, True, False])
    assert metrics.saturated(np.array([[[-10.0]], [[3.0]]]), -10.0, 10.0).tolist() == [True, False]


def _diverging(errors, tolerance=0.1, saturated=None):
    max_error = np.asarray(errors, dtype=float)
    if max_error.ndim == 1:
        max_error = max_error[:, None]
    sat = np.zeros(len(max_error), bool) if saturated is None else np.asarray(saturated, bool)
    return metrics.diverging(max_error, tolerance, sat)


def test_growth_rule_last_trials_above_the_factor_times_trial_1():
    assert _diverging([1.0, 1.2, 1.2]) == metrics.Diverging("growth", 0, 1, 3)
    assert _diverging([1.0, 0.5, 1.2, 1.2]) == metrics.Diverging("growth", 0, 1, 4)
    assert _diverging([1.0, 1.05, 1.05]) is None  # below 1.1 × trial 1
    assert _diverging([1.0, 1.2, 1.0]) is None  # the last trial back down
    assert _diverging([1.0, 1.0, 1.2]) is None  # only one trial above
    assert _diverging([1.0, 1.2]) is None  # too few trials to tell
    assert _diverging([1.0, 1.1, 1.1]) is None  # 1.1 × is not above 1.1 ×
    assert _diverging([]) is None


def test_growth_rule_only_on_channels_above_the_tolerance():
    errors = np.array([[0.01, 1.0], [0.05, 1.0], [0.05, 1.0]])  # channel 0 grows within 0.1
    assert _diverging(errors) is None
    assert _diverging(errors, tolerance=None) == metrics.Diverging("growth", 0, 1, 3)
    errors = np.array([[1.0, 1.0], [1.0, 2.0], [1.0, 2.0]])
    assert _diverging(errors) == metrics.Diverging("growth", 1, 1, 3)
    assert _diverging(errors, tolerance=np.array([0.1, 5.0])) is None


def test_rising_rule_needs_the_input_pinned_and_the_error_rising():
    rising = [5.0, 1.0, 1.01, 1.02, 1.03]  # never above 1.1 × trial 1, rising for 3 trials
    pinned = [False, True, True, True, True]
    assert _diverging(rising) is None
    assert _diverging(rising, saturated=pinned) == metrics.Diverging("rising", 0, 2, 5)
    assert _diverging(rising, saturated=[False, False, True, True, True]) == metrics.Diverging(
        "rising", 0, 2, 5
    )
    assert _diverging(rising, saturated=[True, True, False, True, True]) is None  # not pinned throughout
    assert _diverging([5.0, 1.0, 1.01, 1.0, 1.03], saturated=pinned) is None  # a dip
    assert _diverging([5.0, 1.01, 1.02, 1.03], saturated=pinned[1:]) is None  # 3 trials: too few
    assert _diverging([5.0, 1.0, 1.0, 1.02, 1.03], saturated=pinned) is None  # flat once


def test_a_channel_exactly_at_its_tolerance_is_within_it():
    """As for converged-at, max |e| equal to the tolerance is within it: not diverging."""
    assert _diverging([0.05, 0.1, 0.1], tolerance=0.1) is None
    assert _diverging([0.05, 0.1, 0.1], tolerance=0.099) == metrics.Diverging("growth", 0, 1, 3)


def test_rising_needs_more_trials_than_it_compares():
    """Rising for 3 trials needs 4 (the first is the one it rises from)."""
    assert _diverging([1.0, 1.04, 1.08], saturated=[True] * 3) is None
    assert _diverging([1.0, 1.02, 1.04, 1.08], saturated=[True] * 4) == metrics.Diverging("rising", 0, 1, 4)
