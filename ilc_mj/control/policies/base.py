"""The ILC policy interface.

An :class:`ILCPolicy` is a dm_control policy, ``policy(time_step) -> action``, so it runs
under ``dm_control.viewer.launch(env, policy)`` as it is, and it learns between trials:
it records what it observed during the trial and, when the trial is over
(:meth:`end_trial`, called by the runner, or implicitly at the next episode's first
time step), updates its memory from that record before the next trial starts.

Iterations are numbered from 1. Within a trial the policy counts its own samples
k = 0 … N−1 (it restarts at the episode's FIRST step), so it needs no clock.

Two ways in, one arithmetic. ``policy(time_step)`` reads the tracking observation and
calls :meth:`ILCPolicy.step_arrays`; the runner's fast path (``ilc_mj.run.fast``) calls
:meth:`~ILCPolicy.step_arrays` itself with the same values read from the sensors, without
an observation dict or a TimeStep, so both compute bitwise the same actions. A
feed-forward law, whose whole trial input is fixed before the trial starts, also returns
it from :meth:`~ILCPolicy.planned_input`: the fast path then plays the trial in one
``mujoco.rollout`` call and hands its errors to :meth:`~ILCPolicy.record_trial`.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

#: a per-sample argument of :meth:`ILCPolicy.step_arrays`: floats, one per channel
Floats = Sequence[float]


class ILCPolicy:
    """Base class: sample bookkeeping, action clipping, the trial record.

    Subclasses implement :meth:`act_arrays` (the input at sample k from the tracking
    signals, plain float sequences) and :meth:`learn` (update memory from the finished
    trial's record). They may add per-sample signals of their own (e.g. the sliding
    variable ``s``), named by :meth:`signal_names` and returned by :meth:`act_arrays` in
    that order; the runner stores them beside y and u. A policy that reads plant state
    besides the tracking signals names the observation entries in :attr:`observes`.
    """

    #: whether this policy learns between trials (False: a feedback / open-loop baseline)
    learning = True
    #: plant observation entries :meth:`act_arrays` reads besides the tracking signals, in
    #: the order of its ``extra`` argument (e.g. ``("tip_deflection", "tip_deflection_rate")``)
    observes: tuple[str, ...] = ()

    def __init__(self, horizon: int, action_spec):
        self.horizon = int(horizon)
        self.n_actions = int(np.prod(action_spec.shape))
        self.lower = np.broadcast_to(np.asarray(action_spec.minimum, dtype=float), (self.n_actions,))
        self.upper = np.broadcast_to(np.asarray(action_spec.maximum, dtype=float), (self.n_actions,))
        self._lo = self.lower.tolist()  # the per-step clip works on floats
        self._hi = self.upper.tolist()
        self.iteration = 1
        self._k = 0
        self._pending = False
        # this trial's record, one row (a float or a float sequence) per sample, turned
        # into (N, channels) arrays by trial_record()
        self._names: tuple[str, ...] = ()
        self._rows: tuple[list, ...] = ()
        self._clear_rows()
        self._record: dict[str, np.ndarray] | None = None
        self.last_signals: dict[str, object] = {}

    # dm_control policy -----------------------------------------------------------------
    def __call__(self, time_step) -> np.ndarray:
        if time_step.first():
            self.begin_trial()
        obs = time_step.observation
        name = type(self).__name__
        k = self._k
        action = self.step_arrays(
            k,
            float(require(obs, "time", name)[0]),
            require(obs, "error", name).tolist(),
            require(obs, "error_rate", name).tolist(),
            require(obs, "reference_rate", name).tolist(),
            require(obs, "reference_accel", name).tolist(),
            tuple(require(obs, key, name).tolist() for key in self.observes),
        )
        self.last_signals = {n: rows[k] for n, rows in zip(self._names, self._rows[3:], strict=True)}
        return np.array(action)

    # the array-level step --------------------------------------------------------------
    def begin_trial(self) -> None:
        """Starts a trial at sample 0, first learning from a finished trial still pending
        (as the first time step of a new episode does)."""
        if self._pending:
            self.end_trial()
        self._k = 0

    def step_arrays(
        self, k: int, t: float, e: Floats, e_dot: Floats, ref_rate: Floats, ref_accel: Floats, extra=()
    ) -> list[float]:
        """Returns the action at sample k, clipped to the actuator range, and records it with
        e, ė and the policy's signals.

        ``t`` (s) is the sample's time t_k; ``e`` = y_d − y, ``e_dot`` = ẏ_d − ẏ,
        ``ref_rate`` = ẏ_d and ``ref_accel`` = ÿ_d are (n_outputs,) float sequences in the
        output units, ``extra`` one float sequence per entry of :attr:`observes`. Samples
        come in order; k = 0 starts a trial (:meth:`begin_trial`). The record keeps ``e``
        and ``e_dot`` as given (pass sequences that are not changed afterwards).
        """
        if k == 0:
            self.begin_trial()
        elif k != self._k:
            raise RuntimeError(f"{type(self).__name__}: sample {k} after sample {self._k - 1}")
        if k >= self.horizon:
            raise RuntimeError(f"{type(self).__name__}: more than {self.horizon} steps in one trial")
        action, signals = self.act_arrays(k, t, e, e_dot, ref_rate, ref_accel, extra)
        if isinstance(action, np.ndarray):
            action = action.tolist()
        if len(action) != self.n_actions:
            raise RuntimeError(f"{type(self).__name__}: {len(action)} actions for {self.n_actions} actuators")
        # min(max(a, lo), hi): NaN passes through, as it does through np.clip
        if self.n_actions == 1:
            u = [min(max(float(action[0]), self._lo[0]), self._hi[0])]
        else:
            u = list(map(min, map(max, map(float, action), self._lo), self._hi))
        if k == 0:
            self._start_record(u, e, signals)
        self._rec_u[k] = u
        self._rec_e[k] = e
        self._rec_e_dot[k] = e_dot
        if signals:
            for column, value in zip(self._rec_signals, signals, strict=False):  # lengths checked at k = 0
                column[k] = value
        self._record = None
        self._pending = True
        self._k = k + 1
        return u

    def _start_record(self, u: list[float], e: Floats, signals) -> None:
        """Allocates this trial's rows, zero where no sample has come yet."""
        n = self.horizon
        names = tuple(self.signal_names())
        if len(names) != len(signals):
            raise RuntimeError(
                f"{type(self).__name__}: act_arrays returned {len(signals)} signals for {names}"
            )
        zero_e = [0.0] * len(e)
        self._names = names
        self._rows = (
            [[0.0] * len(u)] * n,
            [zero_e] * n,
            [zero_e] * n,
            *([0.0 if np.ndim(v) == 0 else [0.0] * len(v)] * n for v in signals),
        )
        # the same lists by name: step_arrays writes one row of each per sample
        self._rec_u, self._rec_e, self._rec_e_dot = self._rows[:3]
        self._rec_signals = self._rows[3:]
        self._record = None

    def _clear_rows(self) -> None:
        self._rec_u = self._rec_e = self._rec_e_dot = None
        self._rec_signals: tuple[list, ...] = ()

    def planned_input(self) -> np.ndarray | None:
        """Returns the whole trial's input (N, n_actions), clipped as :meth:`step_arrays`
        clips, when it is fixed before the trial starts (a feed-forward law); None when
        it depends on the trial's observations (the default)."""
        return None

    def record_trial(self, u: np.ndarray, error: np.ndarray, error_rate: np.ndarray) -> None:
        """Records a trial played from :meth:`planned_input` in one go, as N calls of
        :meth:`step_arrays` would have: ``u`` (N, n_actions), ``error`` and ``error_rate``
        (N, n_outputs) of samples t_0 … t_{N−1}."""
        if self.signal_names():
            raise RuntimeError(f"{type(self).__name__}: a trial with signals is recorded step by step")
        self._names, self._rows = (), ()
        self._clear_rows()
        self._record = {"u": u, "error": error, "error_rate": error_rate}
        self._pending = True
        self._k = self.horizon

    # learning --------------------------------------------------------------------------
    def trial_record(self) -> dict[str, np.ndarray]:
        """Returns this trial's record so far: ``u``, ``error``, ``error_rate`` and the
        policy's own signals, each (N, channels); samples not reached are zero."""
        if self._record is None:
            if not self._rows:
                return {}
            n = self.horizon
            keys = ("u", "error", "error_rate", *self._names)
            self._record = {key: stack_rows(rows, n) for key, rows in zip(keys, self._rows, strict=True)}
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
            self.learn(self.trial_record())
        self._rows, self._record = (), None
        self._clear_rows()
        self._pending = False
        self.iteration += 1

    def act_arrays(
        self, k: int, t: float, e: Floats, e_dot: Floats, ref_rate: Floats, ref_accel: Floats, extra
    ) -> tuple[Floats, tuple]:
        """Returns (action (n_actions,), signals in :meth:`signal_names` order) at sample k;
        arguments as in :meth:`step_arrays`. The action is clipped by the caller."""
        raise NotImplementedError

    def learn(self, record: dict[str, np.ndarray]) -> None:
        raise NotImplementedError

    def signal_names(self) -> tuple[str, ...]:
        """Returns the names of the signals :meth:`act_arrays` adds to the record."""
        return ()


def stack_rows(rows: Sequence, n: int) -> np.ndarray:
    """Returns n rows (floats, or equal-length float sequences) as an (n, width) array."""
    if rows and isinstance(rows[0], (list, tuple)):
        width = len(rows[0])
        flat = np.fromiter(itertools.chain.from_iterable(rows), dtype=float)  # ~2× np.array's speed
        if flat.size == n * width:
            return flat.reshape(n, width)
    return np.array(rows, dtype=float).reshape(n, -1)  # ragged rows: np.array says so


def clip_like_step(u: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Returns u clipped as :meth:`ILCPolicy.step_arrays` clips one sample, min(max(u, lo),
    hi) with Python's rules (a bound wins only when strictly beyond; NaN passes), for a
    whole (N, n) trial at once."""
    low = np.where(lower > u, lower, u)
    return np.where(upper < low, upper, low)


def require(observation, key: str, policy: str) -> np.ndarray:
    """Returns ``observation[key]``; a missing key is a one-line error naming the policy."""
    try:
        return np.asarray(observation[key], dtype=float)
    except KeyError:
        raise KeyError(
            f"{policy} needs observation {key!r}; the environment provides {', '.join(observation)}"
        ) from None
