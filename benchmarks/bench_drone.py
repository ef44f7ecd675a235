"""Speed benchmark: one 10-trial run of a 20 s QDrone task (target: at most 15 s).

    MUJOCO_GL=disable python benchmarks/bench_drone.py [task] [controller]

Prints the wall time of ``run_controller`` (environment, policy and learning, 20 000
control steps), the part of it the environment alone takes with a constant input, and
the ratio to the 15 s target. Defaults: ``qdrone/x`` and its ``ilc`` controller.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

import ilc_mj
from ilc_mj.config import load_task
from ilc_mj.run.runner import run_controller

TARGET_S = 15.0
TRIALS = 10


def env_only_seconds(spec, trials: int) -> float:
    """Returns the seconds ``trials`` trials take with a constant hover input (no policy)."""
    env = ilc_mj.make(spec)
    hover = np.full(4, 2.7492525)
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
    run = run_controller(spec, controller, iterations=TRIALS)
    seconds = run.wall_time
    env_s = env_only_seconds(spec, TRIALS)
    print(
        json.dumps(
            {
                "task": task,
                "controller": controller,
                "trials": TRIALS,
                "trial_seconds": spec.duration,
                "seconds": round(seconds, 2),
                "environment_only_seconds": round(env_s, 2),
                "target_seconds": TARGET_S,
                "ratio_to_target": round(seconds / TARGET_S, 3),
                "converged_at": run.converged_at,
            }
        )
    )
    return 0 if seconds <= TARGET_S else 1


if __name__ == "__main__":
    raise SystemExit(main())
