"""Per-trial metrics, the converged-at iteration (docs/conventions.md §6) and whether a
learning run is diverging (:func:`diverging`). Arrays are (trial, time, channel)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def max_abs(x: np.ndarray) -> np.ndarray:
    """Returns max over time of |x|, (trial, channel)."""
    return np.max(np.abs(x), axis=1)


def rms(x: np.ndarray) -> np.ndarray:
    """Returns the RMS over time, (trial, channel)."""
    return np.sqrt(np.mean(np.square(x), axis=1))


def converged_at(max_error: np.ndarray, tolerance) -> int | None:
    """Returns the first iteration k (from 1) whose max |e| ≤ tolerance on every channel
    and stays so for every later trial of the run; None if there is none.

    Args:
      max_error: (trial, channel) max |e| per trial.
      tolerance: scalar or (channel,) in the same units.
    """
    ok = np.all(np.asarray(max_error) <= np.asarray(tolerance), axis=-1)
    if ok.size == 0 or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return int(bad[-1]) + 2 if bad.size else 1


# --- learning that diverges -----------------------------------------------------------
#: a learning run is diverging when, on a channel whose max |e| is above the tolerance,
#: max |e| of each of its last GROWTH_TRIALS trials exceeds GROWTH_FACTOR × trial 1's
GROWTH_FACTOR = 1.1
GROWTH_TRIALS = 2
#: ... or when that max |e| rose in each of its last RISING_TRIALS trials, the input at its
#: limit in each of them (the learned input is pinned by the actuator and the error grows)
RISING_TRIALS = 3
#: a sample within this fraction of the actuator's range from a limit is at that limit
SATURATION_FRACTION = 1e-3


@dataclass(frozen=True)
class Diverging:
    """Why a learning run is diverging: ``rule`` (``"growth"``: above GROWTH_FACTOR ×
    trial 1's; ``"rising"``: rising with the input saturated), the output ``channel`` and
    the trials ``first`` and ``last`` (from 1) the rule compares."""

    rule: str
    channel: int
    first: int
    last: int


def saturated(u: np.ndarray, lower, upper) -> np.ndarray:
    """Returns per trial whether any input sample is at an actuator limit, (trial,) bool.

    Args:
      u: (trial, time, actuator) inputs, in the actuators' units.
      lower, upper: scalar or (actuator,) limits (the actuators' ctrlrange).
    """
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    margin = SATURATION_FRACTION * (upper - lower)
    at_limit = (u >= upper - margin) | (u <= lower + margin)
    return np.any(at_limit, axis=(1, 2))


def diverging(max_error: np.ndarray, tolerance, saturated: np.ndarray) -> Diverging | None:
    """Returns why a learning run is diverging after its last trial (the rules above), or
    None. Only channels above the tolerance count: a run within it is not diverging.

    Args:
      max_error: (trial, channel) max |e| per trial.
      tolerance: scalar or (channel,) in the same units, or None (every channel counts).
      saturated: (trial,) whether the input reached an actuator limit in that trial.
    """
    max_error = np.asarray(max_error, dtype=float)
    k = max_error.shape[0]
    if k == 0:
        return None
    limit = -np.inf if tolerance is None else np.asarray(tolerance, dtype=float)
    pinned = bool(np.all(np.asarray(saturated, dtype=bool)[-RISING_TRIALS:]))
    for c in np.flatnonzero(max_error[-1] > limit):
        col = max_error[:, c]
        if k > GROWTH_TRIALS and np.all(col[-GROWTH_TRIALS:] > GROWTH_FACTOR * col[0]):
            return Diverging("growth", int(c), 1, k)
        if k > RISING_TRIALS and pinned and np.all(np.diff(col[-RISING_TRIALS - 1 :]) > 0):
            return Diverging("rising", int(c), k - RISING_TRIALS, k)
    return None
