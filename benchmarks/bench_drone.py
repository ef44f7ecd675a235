"""Speed benchmark: one 10-trial run of a 20 s QDrone task on each trial path (target: the
default path within 15 s).

    MUJOCO_GL=disable python benchmarks/bench_drone.py [task] [controller]

Prints, as JSON, the wall time of ``run_controller`` (environment, policy and learning,
10 × 2000 control steps) on the default (fast) path and on the dm_control path, whether the
two runs are bitwise the same, the part the dm_control environment alone takes with the
hover input (the ``hover`` keyframe's, no policy), and the fast path's ratio to the 15 s
target. A short warm-up run first keeps one-off costs (scipy's import for the Q filter,
the nominal model) out of both. Wall-clock seconds: on a machine shared with other work
they are noisy. Defaults: ``qdrone/x`` and its ``ilc`` controller.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

import ilc_mj
from ilc_mj.config import load_task
from ilc_mj.plants.qdrone import hover_thrust
from ilc_mj.run.runner import run_controller

TARGET_S = 15.0
TRIALS = 10


def env_only_seconds(spec, trials: int) -> float:
    """Returns the seconds ``trials`` trials of ``env.step`` take with the hover input."""
    env = ilc_mj.make(spec)
    hover = np.full(env.physics.model.nu, hover_thrust(env.physics))
    start = time.perf_counter()
    for _ in range(trials):
        env.reset()
        for _ in range(spec.horizon_steps):
            env.step(hover)
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    task = argv[0] if argv else "qdrone/x"
    controller = argv[1] if len(argv) > 1 else "ilc"
    spec = load_task(task)
    for path in ("fast", "dm_control"):  # warm-up
        run_controller(load_task(task, horizon_steps=50), controller, iterations=2, path=path)
    fast = run_controller(spec, controller, iterations=TRIALS)
    ref = run_controller(spec, controller, iterations=TRIALS, path="dm_control")
    env_s = env_only_seconds(spec, TRIALS)
    same = all(np.array_equal(getattr(fast, k), getattr(ref, k)) for k in ("y", "u", "e"))
    print(
        json.dumps(
            {
                "task": task,
                "controller": controller,
                "trials": TRIALS,
                "trial_seconds": spec.duration,
                "path": fast.trial_path,
                "seconds": round(fast.wall_time, 2),
                "dm_control_seconds": round(ref.wall_time, 2),
                "speedup": round(ref.wall_time / fast.wall_time, 2),
                "bitwise_same": same,
                "environment_only_seconds": round(env_s, 2),
                "target_seconds": TARGET_S,
                "ratio_to_target": round(fast.wall_time / TARGET_S, 3),
                "converged_at": fast.converged_at,
            }
        )
    )
    return 0 if fast.wall_time <= TARGET_S and same else 1


if __name__ == "__main__":
    raise SystemExit(main())
