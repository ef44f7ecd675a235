"""Wall time of 10 trials of the 40 s flexible-link task (srv02_flex/sine), target ≤ 60 s.

    python benchmarks/bench_flex.py [--controller adaptive_dz] [--iterations 10] [--breakdown]

Prints the seconds for the run (``ilc_mj.run.runner.run_controller``, as every report uses
it, the tip deflection recorded as in every run of the plant) and the ratio to the 60 s
target. ``--breakdown`` also times, for one trial, the bare
environment (zero action, no policy) and the policy's ``act`` alone, to show where the
time goes. One trial = 20000 control steps of 4 physics steps (0.5 ms, models/README.md).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import ilc_mj
from ilc_mj.control.registry import make_policy
from ilc_mj.run.runner import run_controller

TASK = "srv02_flex/sine"
TARGET_S = 60.0


def time_env_only(spec) -> float:
    """Returns the seconds of one trial of env.step with a zero action (no policy)."""
    env = ilc_mj.make(spec)
    env.reset()
    action = np.zeros(1)
    start = time.perf_counter()
    for _ in range(spec.horizon_steps):
        env.step(action)
    return time.perf_counter() - start


def time_policy_only(spec, controller: str) -> float:
    """Returns the seconds of one trial's worth of ``policy.act`` on a fixed observation."""
    env = ilc_mj.make(spec)
    obs = env.reset().observation
    policy = make_policy(spec.controllers[controller], env)
    start = time.perf_counter()
    for k in range(spec.horizon_steps):
        policy.act(k, obs)
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", default="adaptive_dz")
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--breakdown", action="store_true")
    args = parser.parse_args(argv)
    spec = ilc_mj.load_task(TASK)
    start = time.perf_counter()
    run = run_controller(spec, args.controller, args.iterations)
    seconds = time.perf_counter() - start
    per_trial = seconds / max(run.iterations, 1)
    print(
        f"{TASK} · {args.controller}: {run.iterations} trials of {spec.duration:g} s "
        f"({spec.horizon_steps} steps each) in {seconds:.1f} s ({per_trial:.2f} s/trial, "
        f"{per_trial / spec.horizon_steps * 1e6:.0f} µs/step); status {run.status}"
    )
    scaled = per_trial * 10
    print(
        f"10 trials: {scaled:.1f} s = {scaled / TARGET_S:.2f} × the {TARGET_S:g} s target "
        f"({'met' if scaled <= TARGET_S else 'NOT met'})"
    )
    if args.breakdown:
        env_s = time_env_only(spec)
        pol_s = time_policy_only(spec, args.controller)
        rest = per_trial - env_s - pol_s
        n = spec.horizon_steps
        print(
            f"per trial: env.step {env_s:.2f} s ({env_s / n * 1e6:.0f} µs/step), "
            f"policy.act {pol_s:.2f} s ({pol_s / n * 1e6:.0f} µs/step), "
            f"runner + policy bookkeeping {rest:.2f} s ({rest / n * 1e6:.0f} µs/step)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
