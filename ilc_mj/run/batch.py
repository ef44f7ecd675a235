"""Batched runs: B independent runs of one task (seeds, parameter samples, gain grid
points) stepped in lockstep, each equal to the same run done alone.

Each member runs :func:`ilc_mj.run.runner.run_controller` in its own Python thread, on its
own environment and policy, so the run's bookkeeping (probe trials, divergence,
interruption, the saved :class:`~ilc_mj.run.results.Run`) is the runner's own. What the
threads share is :class:`LockstepRollout`: a feed-forward trial (the policy's
:meth:`~ilc_mj.control.policies.base.ILCPolicy.planned_input`, played by the fast path in
one ``rollout`` call, :mod:`ilc_mj.run.fast`) waits there until every live member has asked
for its trial, and then all of them are played in **one** ``mujoco.rollout`` call across
the B models and initial states (multithreaded with ``threads``). The between-trial
updates of the B policies follow in their threads (Python, one at a time under the GIL:
10–20 % of a trial of the rigid arm). With ``groups`` G the members are dealt to G such
locksteps: G calls per trial, each of B/G models, run side by side from their threads
(MuJoCo releases the GIL), so one group's Python overlaps another's physics.

Why it equals the run done alone, bitwise: every roll of a batched call does the solo
call's arithmetic (``mj_setState`` of the full physics state, zero warm-start, the same
controls, ``mj_step``), only in another thread and on another ``MjData``. The run's own
``MjData``, which the fast path reads after its rollout, is then set as the solo call
leaves it: the full physics state and the sensors of the last step. A MuJoCo warning
is seen from the rolled states: rollout stops stepping a roll at a warning (its time
stops; a warning that resets the state sends it back), and one extra step after the
trial shows a warning of the last one; such a roll is played again alone on the run's
own data, so the run fails with the solo run's message. ``tests/test_sweep.py`` checks
batched == alone on rollout and lean runs.

Feedback laws (a trial input that depends on the trial's observations) run the lean loop
in their threads: correct, but one at a time under the GIL, so no faster than in turn;
:func:`feedforward` tells a caller to give them processes instead (the sweep's local
backend does).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from ilc_mj.control.policies.base import ILCPolicy
from ilc_mj.control.registry import get_law
from ilc_mj.plants import plant_module
from ilc_mj.plants.base import TrackingPhysics
from ilc_mj.run.results import Run
from ilc_mj.run.runner import run_controller

_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS
#: the most bytes of states and sensors one batched call records: a larger batch (long
#: trials: the flexible link's 80000 physics steps) is played in several calls
MAX_CALL_BYTES = 256 * 2**20


def feedforward(spec, controller: str) -> bool:
    """Returns whether the controller's trials take the rollout (its law plans the trial
    input before the trial, on a plant whose outputs are named sensors): then a batch
    plays them B at a time."""
    law = get_law(spec.controllers[controller].law)
    policy = getattr(law, "policy", None)
    physics = plant_module(spec.plant).Physics
    return (
        policy is not None
        and getattr(policy, "planned_input", None) is not ILCPolicy.planned_input
        and physics.outputs is TrackingPhysics.outputs
        and physics.output_rates is TrackingPhysics.output_rates
    )


class _Request:
    """One member's rollout call, waiting for the batch."""

    __slots__ = ("args", "kwargs", "done", "error")

    def __init__(self, args, kwargs):
        self.args, self.kwargs = args, kwargs
        self.done = False
        self.error: BaseException | None = None


class _Slot:
    """A member's stand-in for ``mujoco.rollout.Rollout``: its ``rollout`` call joins the batch."""

    def __init__(self, owner: LockstepRollout):
        self._owner = owner

    def rollout(self, *args, **kwargs):
        return self._owner.request(args, kwargs)


class LockstepRollout:
    """Plays the rollout trials of the live members of a batch in one multithreaded
    ``mujoco.rollout`` call (``nthread`` threads; 0: the calling thread).

    A member thread calls :meth:`enter` before its run and :meth:`leave` after it (also
    when it failed); :meth:`slot` is what its fast path plays rollout trials with. The
    call fires when every live member waits; :meth:`stop` makes every waiting and later
    request raise KeyboardInterrupt (the runner keeps the finished trials)."""

    def __init__(self, nthread: int = 0):
        self.nthread = int(nthread)
        self._cv = threading.Condition()
        self._live = 0
        self._waiting: list[_Request] = []
        self._stopped = False
        self._pool = mj_rollout.Rollout(nthread=self.nthread)
        self._datas: list = []
        #: rollout calls made and rolls played in them (the batch's lockstep, for tests)
        self.calls = 0
        self.rolls = 0

    def slot(self) -> _Slot:
        return _Slot(self)

    def enter(self) -> None:
        with self._cv:
            self._live += 1

    def leave(self) -> None:
        with self._cv:
            self._live -= 1
            self._maybe_fire()

    def stop(self) -> None:
        with self._cv:
            self._stopped = True
            for r in self._waiting:
                r.error, r.done = KeyboardInterrupt(), True
            self._waiting = []
            self._cv.notify_all()

    def close(self) -> None:
        self._pool.close()

    def request(self, args, kwargs):
        req = _Request(args, kwargs)
        with self._cv:
            if self._stopped:
                raise KeyboardInterrupt
            self._waiting.append(req)
            self._maybe_fire()
            while not req.done:
                self._cv.wait()
        if req.error is not None:
            raise req.error
        return None

    # --- the batched call ---------------------------------------------------------------
    def _maybe_fire(self) -> None:
        """Plays the waiting requests when every live member waits (called holding the lock:
        the others are all waiting, so the call runs alone)."""
        if not self._waiting or len(self._waiting) < self._live:
            return
        batch, self._waiting = self._waiting, []
        groups: dict[tuple, list[_Request]] = {}
        for r in batch:  # one call per shape of input (one task: one group)
            control, kw = r.args[3], r.kwargs
            key = (kw["control_spec"], kw["nstep"], control.shape[2], kw["state"].shape[2])
            groups.setdefault(key, []).append(r)
        for group in groups.values():
            kw = group[0].kwargs
            per_roll = 8 * (int(kw["nstep"]) + 1) * (kw["state"].shape[2] + kw["sensordata"].shape[2])
            size = max(1, MAX_CALL_BYTES // per_roll)
            for part in (group[i : i + size] for i in range(0, len(group), size)):
                try:
                    self._play(part)
                except BaseException as err:  # noqa: BLE001 - each member raises it in its thread
                    for r in part:
                        r.error = err
        for r in batch:
            r.done = True
        self._cv.notify_all()

    def _thread_datas(self, model) -> list:
        n = max(1, self.nthread)
        if len(self._datas) < n or self._datas[0].model_sizes != _sizes(model):
            self._datas = [_Data(model) for _ in range(n)]
        return [d.data for d in self._datas[:n]]

    def _play(self, group: list[_Request]) -> None:
        kw = group[0].kwargs
        nstep, spec = int(kw["nstep"]), int(kw["control_spec"])
        b = len(group)
        models = [r.args[0][0] for r in group]
        m0 = models[0]
        ncontrol, nstate, nsens = group[0].args[3].shape[2], kw["state"].shape[2], m0.nsensordata
        # one step more than the trial: a warning in the trial's last step stops it
        control = np.empty((b, nstep + 1, ncontrol))
        state0 = np.empty((b, nstate))
        for i, r in enumerate(group):
            control[i, :nstep] = r.args[3][0]
            state0[i] = r.args[2][0]
        control[:, nstep] = control[:, nstep - 1]
        states = np.empty((b, nstep + 1, nstate))
        sensors = np.empty((b, nstep + 1, nsens))
        self._pool.rollout(
            models, self._thread_datas(m0), state0, control, control_spec=spec, skip_checks=True,
            nstep=nstep + 1, state=states, sensordata=sensors,
        )  # fmt: skip
        self.calls += 1
        self.rolls += b
        times = states[:, :, 0]
        healthy = np.all(np.diff(times, axis=1) > 0, axis=1) & (times[:, 0] > state0[:, 0])
        for i, r in enumerate(group):
            m, d = r.args[0][0], r.args[1][0]
            if not healthy[i]:  # a warning: the solo call, on the run's own data
                mj_rollout.Rollout(nthread=0).rollout(*r.args, **r.kwargs)
                continue
            r.kwargs["state"][0] = states[i, :nstep]
            r.kwargs["sensordata"][0] = sensors[i, :nstep]
            # the run's data as the solo call leaves it: the last state, its step's sensors
            mujoco.mj_setState(m, d, states[i, nstep - 1], _FULL)
            d.sensordata[:] = sensors[i, nstep - 1]
            d.warning.number[:] = 0


def _sizes(model) -> tuple:
    return (model.nq, model.nv, model.nu, model.na, model.nbody, model.nsensordata)


class _Data:
    """A thread's MjData for the batched call (every member's model has the same sizes)."""

    def __init__(self, model):
        self.model_sizes = _sizes(model)
        self.data = mujoco.MjData(model)


@dataclass(frozen=True)
class Member:
    """One run of a batch: the task (a validated spec, its gains already set), the
    controller, its number of trials (None: the controller's) and an optional
    ``plant_change(env)`` (:func:`~ilc_mj.run.runner.run_controller`)."""

    spec: object
    controller: str
    iterations: int | None = None
    plant_change: Callable | None = None


def run_batch(
    members: Sequence[Member],
    *,
    threads: int = 1,
    groups: int = 1,
    path: str = "auto",
    on_run: Callable[[int, Run | BaseException], None] | None = None,
    lockstep: LockstepRollout | None = None,
) -> list[Run | BaseException]:
    """Runs the members in lockstep (module docstring); returns, in member order, each
    member's :class:`~ilc_mj.run.results.Run` or the exception its run raised.

    ``threads``: MuJoCo threads of each batched rollout call (1: the calling thread).
    ``groups``: lockstep groups the members are dealt to (member i to group i mod G), each
    with its own call per trial: G single-threaded groups keep G cores busy, and the
    Python between one group's calls runs while another group's call is in MuJoCo (which
    releases the GIL). ``on_run(index, result)`` is called from the member's thread as each
    one ends; what it raises is raised here once every member has ended. Ctrl-C stops
    every member at its next trial (their runs, ``interrupted``, go to ``on_run``) and is
    raised here once they have all ended. ``lockstep``: the
    one :class:`LockstepRollout` to play every trial with (its ``calls`` and ``rolls``
    count them; ``threads`` and ``groups`` are then its own), default new ones."""
    own = lockstep is None
    locks = (
        [lockstep]
        if lockstep is not None
        else [LockstepRollout(nthread=threads if threads > 1 else 0) for _ in range(max(1, groups))]
    )
    results: list[Run | BaseException | None] = [None] * len(members)
    failures: list[BaseException] = []  # what on_run raised (saving a run, say)

    def work(i: int, member: Member, lock: LockstepRollout) -> None:
        try:
            results[i] = run_controller(
                member.spec,
                member.controller,
                member.iterations,
                path=path,
                plant_change=member.plant_change,
                rollout=lock.slot(),
            )
        except BaseException as err:  # noqa: BLE001 - handed back to the caller
            results[i] = err
        finally:
            lock.leave()
        if on_run is not None:
            try:
                on_run(i, results[i])
            except BaseException as err:  # noqa: BLE001 - raised in the caller's thread
                failures.append(err)

    dealt = [locks[i % len(locks)] for i in range(len(members))]
    workers = [
        threading.Thread(target=work, args=(i, m, lock), daemon=True)
        for i, (m, lock) in enumerate(zip(members, dealt, strict=True))
    ]
    for lock in dealt:
        lock.enter()  # all live before any asks: the first call waits for the rest
    try:
        for w in workers:
            w.start()
        for w in workers:
            while w.is_alive():
                w.join(0.2)
    except KeyboardInterrupt:
        for lock in locks:
            lock.stop()
        for w in workers:
            w.join()
        raise
    finally:
        if own:
            for lock in locks:
                lock.close()
    if failures:
        raise failures[0]
    return results  # type: ignore[return-value]
