"""What rerun logging costs: one task's run time without and with logging, and the ratio.

    python benchmarks/bench_logging.py [--task srv02_rigid/sine] [--controller pd]
                                       [--iterations K] [--repeat 2]

Five ways to run the same controller (best of ``--repeat`` each). Times are the
process's CPU time (``time.process_time``: every thread, so rerun's own encoder and
writer threads count) — robust when other work shares the cores — and wall time.

* plain:  ``run_controller`` alone;
* live:   what ``ilc-mj run --rrd FILE`` does: the scene recorder on every trial, the
          finished run logged into the ``.rrd`` when it closes;
* bench:  the scene recorder on trials 1, 2 and the last, saving the scene, then logging
          the finished run from memory into an overview ``.rrd`` (its task's tab: what
          ``ilc-mj bench`` and ``compare`` write per run, ``rrlog.write_overview``);
* detail: the scene recorder as for bench, then the run's own recording (trials 1, 2
          and the last: what ``ilc-mj report DIR --run-recordings --run TASK/CONTROLLER``
          writes on demand, from the saved run and scene); shown, not part of the target;
* stream: every trial logged as it ends (what ``--spawn`` / ``--connect`` send a viewer),
          into a file here; shown, not part of the target.

Where the cost was (3.06× live, 1.25× bench): a trial the scene recorder watched left the
fast path's rollout for its per-step loop (2.5× slower on a feed-forward law), and the live
path logged every trial (a few ms each, against a 20 ms trial). Now the recorder takes the
rollout's states (``SceneRecorder.after_rollout``) and a file gets the run once, at close.

Target (the issue): ratio ≤ 1.10 (live and bench). Since the runs got faster (the rigid
arm's PD run, 12 trials: 0.18 CPU s, load 4-7), what is left is about 20 ms per recording
written (rerun's stream, encoder and file): live 1.15 (1.28 while it worked out every
trial's poses at close, not the shown ones'), bench 1.12, detail 1.11, same session.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "disable")

import ilc_mj  # noqa: E402
from ilc_mj.bench import rrlog  # noqa: E402
from ilc_mj.run.runner import run_controller  # noqa: E402


def plain(spec, controller: str, iterations: int, tmp: Path) -> None:
    run_controller(spec, controller, iterations)


def live(spec, controller: str, iterations: int, tmp: Path) -> None:
    logger = rrlog.LiveRun(spec, controller, path=tmp / "live.rrd")
    run = run_controller(spec, controller, iterations, on_trial=logger.on_trial, env=logger.env)
    logger.close(run)


def stream(spec, controller: str, iterations: int, tmp: Path) -> None:
    logger = rrlog.LiveRun(spec, controller, path=tmp / "stream.rrd", per_trial=True)
    run = run_controller(spec, controller, iterations, on_trial=logger.on_trial, env=logger.env)
    logger.close(run)


def bench(spec, controller: str, iterations: int, tmp: Path) -> None:
    env = rrlog.SceneRecorder(ilc_mj.make(spec), trials=rrlog.scene_trials(iterations))
    run = run_controller(spec, controller, iterations, env=env)
    scene = env.scene()
    scene.save(tmp / "scene.npz")
    rrlog.write_overview(tmp / "bench.rrd", [(run, scene)], "bench_logging")


def detail(spec, controller: str, iterations: int, tmp: Path) -> None:
    """A run's own recording, written from memory here (``report --run-recordings`` reads
    the saved run and scene instead)."""
    env = rrlog.SceneRecorder(ilc_mj.make(spec), trials=rrlog.scene_trials(iterations))
    run = run_controller(spec, controller, iterations, env=env)
    rrlog.write_recording(tmp / "detail.rrd", [(run, env.scene())], "bench_logging")


def timed(fn, *args) -> tuple[float, float]:
    """Returns (CPU s, wall s) of ``fn(*args)``."""
    c0, w0 = time.process_time(), time.perf_counter()
    fn(*args)
    return time.process_time() - c0, time.perf_counter() - w0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="srv02_rigid/sine")
    parser.add_argument("--controller", default="pd")
    parser.add_argument("--iterations", type=int, default=None)
    parser.add_argument("--repeat", type=int, default=2)
    args = parser.parse_args(argv)
    spec = ilc_mj.load_task(args.task)
    iterations = args.iterations or spec.controllers[args.controller].iterations
    cpu: dict[str, float] = {}
    wall: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):  # interleaved, so drift hits every variant alike
            variants = (
                ("plain", plain),
                ("live", live),
                ("bench", bench),
                ("detail", detail),
                ("stream", stream),
            )
            for name, fn in variants:
                c, w = timed(fn, spec, args.controller, iterations, Path(tmp))
                cpu[name] = min(cpu.get(name, float("inf")), c)
                wall[name] = min(wall.get(name, float("inf")), w)
        sizes = {p.name: p.stat().st_size for p in Path(tmp).glob("*.rrd")}
    print(
        f"{args.task} · {args.controller}: {iterations} iterations × "
        f"{spec.horizon_steps} steps, best of {args.repeat}"
    )
    for name in cpu:
        print(
            f"  {name:6s} CPU {cpu[name]:7.2f} s (ratio {cpu[name] / cpu['plain']:5.3f})   "
            f"wall {wall[name]:7.2f} s (ratio {wall[name] / wall['plain']:5.3f})"
        )
    print("  recordings: " + ", ".join(f"{k} {v / 1e6:.2f} MB" for k, v in sizes.items()))
    worst = max(cpu["live"], cpu["bench"]) / cpu["plain"]
    print(f"worst CPU ratio {worst:.3f} (target <= 1.10)")
    return 0 if worst <= 1.10 else 1


if __name__ == "__main__":
    sys.exit(main())
