"""The ILC policy interface.

An :class:`ILCPolicy` is a dm_control policy, ``policy(time_step) -> action``, so it runs
under ``dm_control.viewer.launch(env, policy)`` as it is, and it learns between trials:
it records what it observed during the trial and, when the trial is over
(:meth:`end_trial`, called by the runner, or implicitly at the next episode's first
time step), updates its memory from that record before the next trial starts.

Iterations are numbered from 1. Within a trial the policy counts its own samples
k = 0 … N−1 (it restarts at the episode's FIRST step), so it needs no clock.
"""

from __future__ import annotations

import numpy as np


class ILCPolicy:
    """Base class: sample bookkeeping, action clipping, the trial record.

    Subclasses implement :meth:`act` (the input at sample k from the observation) and
    :meth:`learn` (update memory from the finished trial's record). They may add
    per-sample signals of their own (e.g. the sliding variable ``s``) by returning them
    from :meth:`act`; the runner stores them beside y and u.
    """

    #: whether this policy learns between trials (False: a feedback / open-loop baseline)
    learning = True

    def __init__(self, horizon: int, action_spec):
        self.horizon = int(horizon)
        self.n_actions = int(np.prod(action_spec.shape))
        self.lower = np.broadcast_to(np.asarray(action_spec.minimum, dtype=float), (self.n_actions,))
        self.upper = np.broadcast_to(np.asarray(action_spec.maximum, dtype=float), (self.n_actions,))
        self.iteration = 1
        self._k = 0
        self._record: dict[str, np.ndarray] = {}
        self._pending = False
        self.last_signals: dict[str, np.ndarray] = {}

    # dm_control policy -----------------------------------------------------------------
    def __call__(self, time_step) -> np.ndarray:
        if time_step.first():
            if self._pending:
                self.end_trial()
            self._k = 0
        if self._k >= self.horizon:
            raise RuntimeError(f"{type(self).__name__}: more than {self.horizon} steps in one trial")
        obs = time_step.observation
        k = self._k
        action, signals = self.act(k, obs)
        action = np.minimum(
            np.maximum(np.asarray(action, dtype=float).reshape(self.n_actions), self.lower), self.upper
        )
        if k == 0:
            self._record = self._allocate(action, obs, signals)
        record = self._record
        record["u"][k] = action
        for key in ("error", "error_rate"):
            if key in record:
                record[key][k] = obs[key]
        for key, value in signals.items():
            record[key][k] = value
        self.last_signals = signals
        self._pending = True
        self._k = k + 1
        return action

    def _allocate(self, action, obs, signals) -> dict[str, np.ndarray]:
        """Returns zeroed (N, channels) buffers for the trial record."""
        record = {"u": np.zeros((self.horizon, action.size))}
        for key in ("error", "error_rate"):
            if key in obs:
                record[key] = np.zeros((self.horizon, np.size(obs[key])))
        for key, value in signals.items():
            record[key] = np.zeros((self.horizon, np.size(value)))
        return record

    # learning --------------------------------------------------------------------------
    def trial_record(self) -> dict[str, np.ndarray]:
        """Returns this trial's record so far: ``u``, ``error``, ``error_rate`` and the
        policy's own signals, each (N, channels); samples not reached are zero."""
        return self._record

    def end_trial(self) -> None:
        """Learns from the finished trial and moves to the next iteration."""
        if not self._pending:
            return
        if self._k < self.horizon:
            raise RuntimeError(
                f"{type(self).__name__}: trial ended after {self._k} of "
                f"{self.horizon} steps; an ILC trial must run to its horizon"
            )
        if self.learning:
            self.learn(self._record)
        self._record = {}
        self._pending = False
        self.iteration += 1

    def act(self, k: int, observation) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        raise NotImplementedError

    def learn(self, record: dict[str, np.ndarray]) -> None:
        raise NotImplementedError

    def signal_names(self) -> tuple[str, ...]:
        """Returns the names of the signals :meth:`act` adds to the record."""
        return ()


def require(observation, key: str, policy: str) -> np.ndarray:
    """Returns ``observation[key]``; a missing key is a one-line error naming the policy."""
    try:
        return np.asarray(observation[key], dtype=float)
    except KeyError:
        raise KeyError(
            f"{policy} needs observation {key!r}; the environment provides {', '.join(observation)}"
        ) from None
