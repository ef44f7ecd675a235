"""Per-trial metrics and the converged-at iteration (docs/conventions.md §6). Arrays are
(trial, time, channel)."""

from __future__ import annotations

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
