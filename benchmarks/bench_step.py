"""µs per control step: raw mj_step, bare env.step, and the ILC runner per controller.

    python benchmarks/bench_step.py [--task srv02_rigid/sine] [--trials 3]

All figures are measured in this run on this machine; the ratios are to bare env.step
measured in the same run (targets: runner ≤ 2× for P/PD, ≤ 3× for adaptive). Each
figure is the best of ``--repeat`` runs, which filters out a busy neighbour.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "disable")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import ilc_mj  # noqa: E402
from ilc_mj.control.registry import make_policy  # noqa: E402
from ilc_mj.run.runner import run_trials  # noqa: E402

TARGETS = {"p": 2.0, "pd": 2.0, "adaptive": 3.0}


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="srv02_rigid/sine")
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()

    spec = ilc_mj.load_task(args.task)
    env = ilc_mj.make(spec)
    n = spec.horizon_steps
    steps = n * args.trials
    n_sub = round(spec.control_timestep / env.physics.model.opt.timestep)
    model = env.physics.model.ptr
    data = mujoco.MjData(model)
    action = np.zeros(env.action_spec().shape)

    def raw():
        for _ in range(steps):
            mujoco.mj_step(model, data, n_sub)

    def bare():
        for _ in range(args.trials):
            ts = env.reset()
            while not ts.last():
                ts = env.step(action)

    rows = [("raw mj_step", best(raw, args.repeat) / steps * 1e6)]
    t_env = best(bare, args.repeat) / steps * 1e6
    rows.append(("bare env.step", t_env))
    for name, ctrl in spec.controllers.items():
        if ctrl.law not in TARGETS:
            continue

        def go(ctrl=ctrl):
            policy = make_policy(ctrl, env)
            run_trials(env, policy, args.trials, outputs=spec.outputs)

        rows.append((f"runner {name} ({ctrl.law})", best(go, args.repeat) / steps * 1e6))

    print(
        f"{args.task}: {n} steps per trial, {n_sub} physics steps per control step, "
        f"{args.trials} trials, best of {args.repeat}"
    )
    print(f"{'':28} {'µs/step':>9} {'× env.step':>11} {'target':>7}")
    ok = True
    for label, us in rows:
        law = label.split("(")[-1].rstrip(")") if label.startswith("runner") else ""
        target = TARGETS.get(law)
        ratio = us / t_env
        flag = "" if target is None else ("ok" if ratio <= target else "OVER")
        ok &= flag != "OVER"
        print(f"{label:28} {us:9.1f} {ratio:11.2f} {'' if target is None else f'≤ {target:g}':>7} {flag}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
