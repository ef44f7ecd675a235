"""µs per control step of the runner's trial paths, against raw physics in the same run.

    python benchmarks/bench_step.py [--cases TASK:CONTROLLER,...] [--horizon N] [--trials K]
                                    [--repeat R] [--scene]

Per (task, controller), all measured in this run on this machine as CPU time of this process
(``time.process_time``: the time the scheduler gives other work on a shared machine is not
counted), each the best of R:

* ``raw``: a plain ``mujoco.mj_step(model, data, n_sub)`` loop over the same inputs (the
  ctrl and wind forces the fast path applied in its last trial, written as one list per
  step); ``C``: the same inputs in one ``mujoco.rollout`` call (no Python per step).
* ``fast`` / ``dm_control``: ``run_trials(path=...)`` over K trials, µs per control step
  inside the trials: the run's time less the between-trial updates, over K·N steps (the
  reset, the recording and the run's arrays are in it).
* ``update``: the policy's ``end_trial`` (the learning between trials), ms per update.
* ``--scene``: the fast path over the controller's own number of trials K', without and
  with the bench's scene recorder (trials 1, 2 and K' kept, as ``ilc-mj bench`` runs it;
  the kept trials run in the lean loop), and what the recorder adds.

Targets, as ratios to ``raw`` in the same run: feed-forward laws (the trial input fixed
before the trial: one rollout) ≤ 1.5×, feedback laws ≤ 3×. On a machine shared with other
work the figures are still noisy (caches and memory bandwidth are shared): the best of R
filters out a busy neighbour, and raw and the paths are interleaved within each repeat.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "disable")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from mujoco import rollout  # noqa: E402

import ilc_mj  # noqa: E402
from ilc_mj.bench.rrlog import SceneRecorder, scene_trials  # noqa: E402
from ilc_mj.control.registry import make_policy  # noqa: E402
from ilc_mj.env.deadzone import deadzone  # noqa: E402
from ilc_mj.env.recorders import make_recorder  # noqa: E402
from ilc_mj.run.runner import run_trials  # noqa: E402

CASES = (
    "srv02_rigid/sine:p",
    "srv02_rigid/sine:pd",
    "srv02_rigid/sine:adaptive",
    "srv02_rigid/sine_realistic:adaptive",
    "srv02_flex/sine:pd",
    "srv02_flex/sine:adaptive_dz",
    "qdrone/x:ilc",
    "gimbal/roll:ilc",
)
TARGETS = {"feed-forward": 1.5, "feedback": 3.0}
MAX_HORIZON = 4000  # steps per trial by default: per-step costs do not grow with N


def _applied_inputs(env, spec, u: np.ndarray):
    """Returns (ctrl (N, nu), [(body, (N, 3))]): what the task applies for the policy's u."""
    task, physics = env.task, env.physics
    grid = task.sample_grid(physics)
    n = u.shape[0]
    ctrl = np.array(u)
    if spec.deadzone is not None:
        dz = spec.deadzone
        for name in dz.actuators:
            c = mujoco.mj_name2id(physics.model.ptr, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
            ctrl[:, c] = deadzone(ctrl[:, c], dz.b_r, dz.b_l, dz.m_r, dz.m_l)
    for act, table in grid.inputs:
        ctrl[:, act] += table[:n]
    return ctrl, [(b, table[:n]) for b, table in grid.forces]


def _raw(env, n_sub: int, ctrl: np.ndarray, forces) -> float:
    """Returns the seconds of a plain mj_step loop over the inputs, from the task's t_0."""
    env.reset()
    m, d = env.physics.model.ptr, env.physics.data.ptr
    rows, force_rows = ctrl.tolist(), [(b, f.tolist()) for b, f in forces]
    c, x = d.ctrl, d.xfrc_applied
    start = time.process_time()
    if m.nu == 1 and not force_rows:  # one float per step, as the fast path writes it
        for (v,) in rows:
            c[0] = v
            mujoco.mj_step(m, d, n_sub)
        return time.process_time() - start
    for k in range(len(rows)):
        c[:] = rows[k]
        for b, f in force_rows:
            x[b, :3] = f[k]
        mujoco.mj_step(m, d, n_sub)
    return time.process_time() - start


def _raw_c(env, n_sub: int, ctrl: np.ndarray, forces, pool) -> float:
    """Returns the seconds of the same inputs in one mujoco.rollout call."""
    env.reset()
    m, d = env.physics.model.ptr, env.physics.data.ptr
    spec = mujoco.mjtState.mjSTATE_CTRL | (mujoco.mjtState.mjSTATE_XFRC_APPLIED if forces else 0)
    steps = ctrl.shape[0] * n_sub
    control = np.zeros((1, steps, mujoco.mj_stateSize(m, spec)))
    control[0, :, : m.nu] = np.repeat(ctrl, n_sub, axis=0)
    if forces:
        xfrc = control[0, :, m.nu :].reshape(steps, m.nbody, 6)
        for b, f in forces:
            xfrc[:, b, :3] = np.repeat(f, n_sub, axis=0)
    state0 = np.empty((1, mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
    mujoco.mj_getState(m, d, state0[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    states, sensors = np.empty((1, steps, state0.shape[1])), np.empty((1, steps, m.nsensordata))
    start = time.process_time()
    pool.rollout(
        [m], [d], state0, control, control_spec=int(spec), skip_checks=True, nstep=steps,
        state=states, sensordata=sensors,
    )  # fmt: skip
    return time.process_time() - start


def _run(spec, controller: str, trials: int, path: str, scene: bool = False):
    """Returns (run, seconds inside the trials, seconds of the updates, number of updates)."""
    env = ilc_mj.make(spec)
    if scene:
        env = SceneRecorder(env, trials=scene_trials(trials))
    policy = make_policy(spec.controllers[controller], env)
    learn = policy.end_trial
    spent = [0.0, 0]

    def timed_end_trial():
        start = time.process_time()
        learn()
        spent[0] += time.process_time() - start
        spent[1] += 1

    policy.end_trial = timed_end_trial
    recorder = make_recorder(spec, env.physics)
    start = time.process_time()
    run = run_trials(env, policy, trials, outputs=spec.outputs, recorder=recorder, path=path)
    return run, time.process_time() - start - spent[0], spent[0], spent[1]


def measure(case: str, horizon: int | None, trials: int, repeat: int, scene: bool, pool) -> dict:
    """Returns the figures of one TASK:CONTROLLER, each the best of ``repeat``."""
    task, controller = case.split(":")
    base = ilc_mj.load_task(task)
    n = horizon or min(base.horizon_steps, MAX_HORIZON)
    spec = ilc_mj.load_task(task, horizon_steps=n)
    env = ilc_mj.make(spec)
    n_sub = round(spec.control_timestep / env.physics.model.opt.timestep)
    planned = make_policy(spec.controllers[controller], env).planned_input() is not None
    steps = n * trials
    best = {k: np.inf for k in ("raw", "C", "fast", "dm_control", "update", "plain", "scene")}
    k_scene = spec.controllers[controller].iterations
    for _ in range(repeat):
        fast, t_fast, t_upd, n_upd = _run(spec, controller, trials, "fast")
        ctrl, forces = _applied_inputs(env, spec, fast.u[-1])
        best["raw"] = min(best["raw"], _raw(env, n_sub, ctrl, forces) / n)
        best["C"] = min(best["C"], _raw_c(env, n_sub, ctrl, forces, pool) / n)
        best["fast"] = min(best["fast"], t_fast / steps)
        if n_upd:
            best["update"] = min(best["update"], t_upd / n_upd)
        ref, t_ref, _, _ = _run(spec, controller, trials, "dm_control")
        best["dm_control"] = min(best["dm_control"], t_ref / steps)
        if scene:
            _, t_plain, _, _ = _run(spec, controller, k_scene, "fast")
            best["plain"] = min(best["plain"], t_plain / (n * k_scene))
            _, t_scene, _, _ = _run(spec, controller, k_scene, "fast", scene=True)
            best["scene"] = min(best["scene"], t_scene / (n * k_scene))
    same = all(np.array_equal(getattr(fast, k), getattr(ref, k)) for k in ("y", "u", "e"))
    return {
        "case": f"{task} · {controller}",
        "kind": "feed-forward" if planned else "feedback",
        "loop": fast.trial_path,
        "n": n,
        "n_sub": n_sub,
        "k_scene": k_scene,
        "same": same,
        **{k: v * 1e6 for k, v in best.items() if k != "update"},
        "update_ms": best["update"] * 1e3 if np.isfinite(best["update"]) else float("nan"),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default=",".join(CASES), help="TASK:CONTROLLER, comma-separated")
    parser.add_argument(
        "--horizon", type=int, help=f"steps per trial (default: the task's, at most {MAX_HORIZON})"
    )
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument(
        "--scene", action="store_true", help="also the fast path with the bench's scene recorder"
    )
    args = parser.parse_args()

    with rollout.Rollout(nthread=0) as pool:
        rows = [
            measure(c.strip(), args.horizon, args.trials, args.repeat, args.scene, pool)
            for c in args.cases.split(",")
        ]
    print(
        f"µs (CPU) per control step, best of {args.repeat} runs of {args.trials} trials; "
        f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at the end"
    )
    head = (
        f"{'task · controller':34} {'law':12} {'N×sub':>9} {'raw':>7} {'C':>7} {'fast':>7} {'×raw':>5} "
        f"{'target':>6} {'dm_ctl':>7} {'×raw':>5} {'update':>9}  {'loop':18} same"
    )
    if args.scene:
        head += "  K'  fast → with scene"
    print(head)
    ok = True
    for r in rows:
        ratio = r["fast"] / r["raw"]
        target = TARGETS[r["kind"]]
        flag = "ok" if ratio <= target else "OVER"
        ok &= flag == "ok" and r["same"]
        line = (
            f"{r['case']:34} {r['kind']:12} {r['n']:>5}×{r['n_sub']:<3} {r['raw']:7.2f} {r['C']:7.2f} "
            f"{r['fast']:7.2f} {ratio:5.2f} {'≤ ' + format(target, 'g'):>6} {r['dm_control']:7.2f} "
            f"{r['dm_control'] / r['raw']:5.2f} {r['update_ms']:6.2f} ms  {r['loop']:18} "
            f"{'yes' if r['same'] else 'NO'}  {flag}"
        )
        if args.scene:
            extra = 100 * (r["scene"] / r["plain"] - 1)
            line += f"  {r['k_scene']:2d} {r['plain']:6.2f} → {r['scene']:6.2f} ({extra:+.0f}%)"
        print(line)
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
