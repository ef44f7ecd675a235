"""Timings of the model-based ILC variants on the flexible arm's MuJoCo linearisation.

    python benchmarks/bench_variants.py [--samples 20000] [--check-samples 2000]
                                        [--qp-samples 1000] [--repeats 3] [--skip-ltv]

On srv02_flex/sine (2 ms control period, 4 physics steps of 0.5 ms, tangent state 2·nv + na)
it prints, for N = ``--samples``:

* the LTI linearisation about the initial state, and the LTV linearisation along the
  trajectory of a first norm-optimal input (replay, then every physics step linearised, or
  once per control step);
* one Riccati norm-optimal update (gains + the backward/forward pass, and the pass alone as
  when the gains are reused), LTI and LTV, against the 2 s target; G u and Gᵀ e;
* the Riccati update against the lifted (Cholesky) one on ``--check-samples`` samples;
* one constrained (OSQP) update, condensed on the dense G and in the state-space form, on
  ``--qp-samples`` samples, with the size of the dense Hessian.

Times are the best of ``--repeats`` (wall clock, this machine shared with others).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import ilc_mj
from ilc_mj.control import lifted
from ilc_mj.control.laws import variants

TASK = "srv02_flex/sine"
TARGET_S = 2.0  # one norm-optimal update over the whole trial
Q, R = 1.0, 1e-3  # weights: rad⁻², V⁻²


def best(fn, repeats: int) -> tuple[float, object]:
    """Returns (the fastest wall time of ``repeats`` calls, the last result)."""
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return min(times), out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=20000)
    parser.add_argument("--check-samples", type=int, default=2000)
    parser.add_argument("--qp-samples", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-ltv", action="store_true", help="skip the LTV linearisation")
    args = parser.parse_args(argv)
    n = args.samples
    env = ilc_mj.load(TASK, horizon_steps=n)
    env.reset()
    model = env.physics.model.ptr
    dt = env.control_timestep()
    n_sub = round(dt / model.opt.timestep)
    qpos = env.physics.data.qpos.copy()
    rows = lifted.sensor_rows(model, env.task.spec.outputs)
    n_x = 2 * model.nv + model.na
    ref = env.task.reference(np.arange(n) * dt)
    e = ref - ref[0]  # the first trial's error of a plant at rest at y_d(0) with u = 0
    u = np.zeros((n, 1))
    print(
        f"{TASK}: N = {n} samples of {dt * 1e3:g} ms ({n_sub} physics steps each), "
        f"tangent state {n_x}, load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )

    t_lti, lti = best(lambda: lifted.linearize_state(model, n_sub, rows, qpos=qpos), args.repeats)
    print(f"LTI linearisation (mjd_transitionFD, centred): {t_lti * 1e3:.1f} ms")

    t_gains, gains = best(lambda: variants.riccati_gains(lti, n, Q, R), args.repeats)
    t_step, du = best(lambda: variants.riccati_step(gains, u, e), args.repeats)
    total = t_gains + t_step
    print(
        f"norm-optimal, Riccati, LTI: gains {t_gains:.2f} s + pass {t_step:.2f} s = {total:.2f} s "
        f"= {total / TARGET_S:.2f} × the {TARGET_S:g} s target; reusing the gains {t_step:.2f} s"
    )
    u1 = u + du

    systems = {"LTI": lti}
    if not args.skip_ltv:
        start = time.perf_counter()
        run = lifted.replay(model, u1, n_sub, qpos=qpos)
        t_replay = time.perf_counter() - start
        start = time.perf_counter()
        ltv = lifted.linearize_trajectory(model, run.states, rows)
        t_each = time.perf_counter() - start
        start = time.perf_counter()
        ltv_first = lifted.linearize_trajectory(model, run.states, rows, every_substep=False)
        t_first = time.perf_counter() - start
        g_gap = np.max(np.abs(lifted.forward(ltv, u1) - lifted.forward(ltv_first, u1)))
        print(
            f"LTV linearisation along u₁ (max |u₁| {np.max(np.abs(u1)):.2f} V): replay {t_replay:.2f} s, "
            f"every physics step {t_each:.1f} s, once per control step {t_first:.1f} s "
            f"(their G u₁ differ by {g_gap:.1e} rad)"
        )
        systems["LTV"] = ltv
        t_gains, gains_ltv = best(lambda: variants.riccati_gains(ltv, n, Q, R), args.repeats)
        t_step, _ = best(lambda: variants.riccati_step(gains_ltv, u, e), args.repeats)
        total = t_gains + t_step
        print(
            f"norm-optimal, Riccati, LTV: gains {t_gains:.2f} s + pass {t_step:.2f} s = {total:.2f} s "
            f"= {total / TARGET_S:.2f} × the {TARGET_S:g} s target"
        )
    for name, system in systems.items():
        t_fwd, _ = best(lambda s=system: lifted.forward(s, u1), args.repeats)
        t_adj, _ = best(lambda s=system: lifted.adjoint(s, e), args.repeats)
        print(f"{name}: G u {t_fwd:.2f} s, Gᵀ e {t_adj:.2f} s (the gradient update: both)")

    nc = min(args.check_samples, n)
    g = lifted.lifted(lti, nc)
    t_dense, dense = best(lambda: variants.norm_optimal_update(u[:nc], e[:nc], g, Q, R), 1)
    riccati = variants.norm_optimal_update(u[:nc], e[:nc], lti, Q, R)
    gap = np.max(np.abs(riccati - dense)) / np.max(np.abs(dense))
    print(f"N = {nc}: lifted (Cholesky) update {t_dense:.2f} s; Riccati vs lifted {gap:.1e} relative")

    nq = min(args.qp_samples, n)
    free = variants.norm_optimal_update(u[:nq], e[:nq], lti, Q, R)
    bound = 0.8 * float(np.max(np.abs(free)))  # the unconstrained update exceeds it
    for label, qp_model in (("condensed, dense G", lifted.lifted(lti, nq)), ("state-space", lti)):
        start = time.perf_counter()
        qp = variants.ConstrainedQP(qp_model, nq, Q, R, u_min=-bound, u_max=bound)
        t_setup = time.perf_counter() - start
        start = time.perf_counter()
        x = qp.solve(u[:nq], e[:nq], iteration=1)
        t_solve = time.perf_counter() - start
        print(
            f"constrained, {label}, N = {nq}: setup {t_setup:.2f} s, solve {t_solve:.2f} s, "
            f"{qp.info.iter} ADMM iterations, polish {qp.info.status_polish}, max |u⁺| "
            f"{np.max(np.abs(x)):.3f} ≤ {bound:.3f} V"
        )
    print(
        f"condensed Hessian at N = {n}: {n**2 * 8 / 1e9:.1f} GB dense (about as much again for OSQP's factor)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
