"""Flexible-link adaptive ILC with the smooth dead-zone inverse (thesis §3.2.3, Figs 3.19–3.23).

Unit tests of the pure laws in ``ilc_mj.control.laws.flexible``, the gains' validation,
the task file's controllers, a short closed-loop smoke run, and (``slow``) the claims of
the issue on the full 40 s task: RMS s falls ≥ 5× from trial 1 to 10, RMS e at trial 10
is ≥ 2× lower with the smooth inverse than without, the tip deflection stays bounded, and
each variant converges by its pinned iteration. The two 10-trial runs are the ones
tests/test_convergence.py pins (made once per worker, tests/conftest.py), saved and read
back from their files, as the report reads them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import run_group

import ilc_mj
from ilc_mj.bench import report
from ilc_mj.bench.execute import execute
from ilc_mj.bench.layout import finished_runs
from ilc_mj.bench.plan import plan
from ilc_mj.config import load_task
from ilc_mj.control.laws import flexible as fx
from ilc_mj.control.laws.deadzone import smooth_inverse
from ilc_mj.control.policies.flexible import FlexibleGains
from ilc_mj.control.registry import LAWS
from ilc_mj.env.deadzone import deadzone
from ilc_mj.errors import ConfigError
from ilc_mj.plants.srv02_flex import TIP_SIGNAL
from ilc_mj.run.results import Run
from ilc_mj.run.runner import run_controller

TASK = "srv02_flex/sine"
# Our targets for Figs 3.19–3.23, not thesis numbers: the thesis gives none
# (docs/thesis_notes.md, "Figs 3.19–3.23").
MIN_RMS_S_DROP = 5.0  # RMS s, trial 1 / trial 10, with the inverse
MIN_WITH_WITHOUT_RATIO = 2.0  # RMS e at trial 10, without / with the inverse
MAX_TIP_MM = 5.0  # |p| bound over all trials (link length 435 mm)
XI = (1.0, 0.28, 0.85, 0.85 * -0.10)  # the benchmark dead-zone as ξ (docs/conventions.md §3)


# --- pure laws ---------------------------------------------------------------------------


def test_sliding_variable_vanishes_on_the_reference_and_has_the_thesis_sign():
    assert fx.sliding_s(0.0, 0.0, 5.0) == 0.0
    # θ = θ_d − e: s = θ̇ − θ̇_r with θ̇_r = θ̇_d − λ(θ − θ_d) (eq. 3.74 with θ̇_d).
    th_d, thd_dot, e, e_dot, lam = -0.4, 0.2, 0.03, -0.1, 5.0
    th, th_dot = th_d - e, thd_dot - e_dot
    th_dot_r, _ = fx.reference_velocity(e, e_dot, thd_dot, 0.0, lam)
    assert math.isclose(th_dot_r, thd_dot - lam * (th - th_d))
    assert math.isclose(fx.sliding_s(e, e_dot, lam), th_dot - th_dot_r)
    # hub ahead of the reference (θ > θ_d, e < 0) gives s > 0, as in the thesis
    assert fx.sliding_s(-0.01, 0.0, lam) > 0


def test_reference_acceleration_is_the_derivative_of_the_reference_velocity():
    _, th_dd_r = fx.reference_velocity(0.1, 0.3, 0.0, 0.7, 5.0)
    assert math.isclose(th_dd_r, 0.7 + 5.0 * 0.3)


@pytest.mark.parametrize("xi", [XI, (0.9, 0.2, 1.1, -0.05), (1.0, 0.01, 1.0, -0.01)])
def test_scalar_smooth_inverse_matches_the_array_one(xi):
    for u in np.linspace(-2.0, 2.0, 41):
        assert math.isclose(
            fx.smooth_inverse_scalar(float(u), xi, 0.01), float(smooth_inverse(u, xi, 0.01)), abs_tol=1e-12
        )


def test_psi_bar_parametrises_the_inverse_away_from_zero():
    # eq. 3.70: u_d = −ψ̄ᵀ ξ̂ for v = DI(u_d), once |u_d| ≫ ε₀ (φ_r or φ_l ≈ 1)
    for u_d in (-1.5, -0.3, 0.2, 2.0):
        v = fx.smooth_inverse_scalar(u_d, XI, 0.01)
        psi = np.array(fx.psi_bar(u_d, v, 0.01))
        assert math.isclose(-psi @ np.array(XI), u_d, abs_tol=1e-9)
        # and the smooth inverse with exact ξ̂ undoes the dead-zone there
        assert math.isclose(float(deadzone(v, 0.28, -0.10, 1.0, 0.85)), u_d, abs_tol=1e-9)


def test_xi_adaptation_raises_the_right_breakpoint_when_the_hub_lags():
    xi0 = (1.0, 0.01, 1.0, -0.01)
    u_d = 0.2
    v = fx.smooth_inverse_scalar(u_d, xi0, 0.01)
    # lagging on a positive command: s < 0 → m̂_r b̂_r up, m̂_r down (v grows)
    xi = fx.xi_step(xi0, u_d, v, -0.1, 0.5, 0.01, 0.002, 0.1, 10.0, 2.0)
    assert xi[1] > xi0[1] and xi[0] < xi0[0]
    assert xi[2:] == pytest.approx(xi0[2:], abs=1e-12)  # φ_l ≈ 0: left side untouched
    assert fx.smooth_inverse_scalar(u_d, xi, 0.01) > v
    # lagging on a negative command: s > 0 → m̂_l b̂_l more negative
    xi = fx.xi_step(
        xi0, -0.2, fx.smooth_inverse_scalar(-0.2, xi0, 0.01), 0.1, 0.5, 0.01, 0.002, 0.1, 10.0, 2.0
    )
    assert xi[3] < xi0[3]


def test_xi_projection_keeps_slopes_positive_and_signs_of_the_products():
    xi = fx.xi_step((0.1, 0.0, 0.1, 0.0), 1.0, 5.0, 100.0, 10.0, 0.01, 1.0, 0.1, 10.0, 2.0)
    assert xi[0] >= 0.1 and xi[2] >= 0.1 and xi[1] >= 0.0 and xi[3] <= 0.0
    xi = fx.xi_step((1.0, 0.3, 1.0, -0.1), 1.0, 5.0, -100.0, 10.0, 0.01, 1.0, 0.1, 10.0, 2.0)
    assert xi[0] <= 10.0 and xi[1] <= 2.0


def test_theta_law_gradient_branch_and_epsilon_branch():
    y_theta, y_p = fx.regressors(0.5, -0.2, 0.1, 0.01, 0.002)
    theta = (0.1,) * 6
    rate = fx.theta_rate(theta, y_theta, y_p, 0.3, -0.05, 0.5, 1e-3, 1e-5)
    expected = -0.5 * (np.array(y_theta) * 0.3 + np.array(y_p) * -0.05)
    assert np.allclose(rate, expected)
    # below ε every entry is pushed up, even where Θ_u is negative
    low = fx.theta_rate((1e-4,) * 6, y_theta, y_p, 0.3, -0.05, 0.5, 1e-3, 1e-5)
    assert all(d > 0 for d in low)
    assert np.allclose(low, 0.5 * np.sqrt(expected**2 / 0.25 + 1e-5))
    stepped = fx.theta_step((0.5, 1e-4, 9.99, 0.1, 0.1, 0.1), (1.0, -1.0, 10.0, 0, 0, 0), 0.01, 10.0)
    assert stepped[0] == pytest.approx(0.51) and stepped[1] == 0.0 and stepped[2] == 10.0


def test_regressors_split_hub_and_link_rows():
    y_theta, y_p = fx.regressors(1.0, 2.0, 3.0, 4.0, 5.0)
    assert y_theta == (1.0, 2.0, 3.0, 0.0, 0.0, 0.0)
    assert y_p == (0.0, 0.0, 0.0, 3.0, 4.0, 5.0)


def test_tracking_torque_is_eq_3_79():
    y_theta = (0.5, 0.3, 0.0, 0.0, 0.0, 0.0)
    theta = (0.1, 0.6, 0.1, 0.1, 0.1, 0.1)
    u = fx.tracking_torque(0.2, y_theta, theta, 0.05, 0.2, 2.0)
    assert math.isclose(u, -0.2 * math.tanh(0.4) + 0.05 + 0.18 - 0.05)


def test_p_reference_solves_eq_3_75():
    theta = (0.1, 0.1, 0.1, 0.2, 0.3, 0.4)
    p_dot_r, p, r, w_p = 0.01, 0.002, 0.003, 0.001
    p_dd_r = fx.p_reference_accel(p_dot_r, p, r, w_p, theta, 0.1, 1e-3)
    _, y_p = fx.regressors(0.0, 0.0, p_dd_r, p_dot_r, p)
    assert math.isclose(sum(a * b for a, b in zip(y_p, theta, strict=True)), 0.1 * math.tanh(r) + w_p)


def test_disturbance_learning_and_q_filter():
    n, dt = 20000, 0.002
    t = np.arange(n) * dt
    s = 0.01 * np.sin(2 * np.pi * 0.05 * t)
    w = fx.learn_disturbance(np.zeros(n), s, 0.5, 10.0)
    assert np.allclose(w, 0.5 * s)
    assert np.all(np.abs(fx.learn_disturbance(np.zeros(n), 100 * np.ones(n), 1.0, 2.0)) <= 2.0)
    fast = 0.01 * np.sin(2 * np.pi * 5.0 * t)
    assert np.array_equal(
        fx.learn_disturbance(np.zeros(n), s + fast, 0.5, 10.0, 0.0, dt), 0.5 * (s + fast)
    )  # cutoff 0: the thesis' Q = 1
    w = fx.learn_disturbance(np.zeros(n), s + fast, 0.5, 10.0, 1.0, dt)
    inner = slice(1000, n - 1000)
    assert np.max(np.abs(w[inner] - 0.5 * s[inner])) < 0.05 * 0.5 * 0.01  # slow part kept
    assert np.std(w[inner] - 0.5 * s[inner]) < 0.05 * np.std(0.5 * fast)  # 5 Hz removed


# --- configuration -----------------------------------------------------------------------


def test_gains_defaults_are_table_3_1():
    g = FlexibleGains()
    assert (g.lam, g.alpha, g.eps, g.eps1, g.beta, g.gamma, g.delta, g.phi, g.mu, g.eps0) == (
        5.0,
        0.1,
        1e-3,
        1e-5,
        2.0,
        0.5,
        0.1,
        0.5,
        0.2,
        0.01,
    )
    assert g.xi0 == (1.0, 0.01, 1.0, -0.01) and g.inverse == "smooth"
    assert LAWS["flexible"].gains is FlexibleGains


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"inverse": "magic"}, "inverse"),
        ({"inverse": "exact"}, "oracle"),
        ({"oracle": True}, "only for inverse"),
        ({"xi0": (1.0, 0.01, 1.0, 0.01)}, "m_l b_l"),
        ({"xi0": (1.0, 0.01, 1.0)}, "4 entries"),
    ],
)
def test_gains_reject_inconsistent_settings(kwargs, match):
    with pytest.raises(ValueError, match=match):
        FlexibleGains(**kwargs)


def test_task_file_declares_every_flexible_arm_variant():
    spec = load_task(TASK)
    for name in ("adaptive_dz", "adaptive_nodz", "adaptive_oracle", "pd", "adaptive"):
        ctrl = spec.controllers[name]
        assert ctrl.table == "Flexible arm", name
        assert ctrl.iterations == 10, name
    assert spec.controllers["adaptive_dz"].gains.inverse == "smooth"
    assert spec.controllers["adaptive_nodz"].gains.inverse == "none"
    oracle = spec.controllers["adaptive_oracle"].gains
    dz = spec.deadzone
    assert oracle.oracle and (oracle.oracle_b_r, oracle.oracle_b_l, oracle.oracle_m_r, oracle.oracle_m_l) == (
        dz.b_r,
        dz.b_l,
        dz.m_r,
        dz.m_l,
    )
    # the non-oracle variants carry no dead-zone parameters at all
    assert spec.controllers["adaptive_dz"].gains.oracle_b_r is None


def test_exact_inverse_without_oracle_flag_is_a_config_error():
    with pytest.raises(ConfigError, match="oracle"):
        load_task(TASK, **{"controllers.adaptive_oracle.oracle": False})


# --- closed loop -------------------------------------------------------------------------


def test_short_run_adapts_within_and_learns_between_trials():
    spec = load_task(TASK, horizon_steps=1000)  # 2 s trials
    run = run_controller(spec, "adaptive_dz", iterations=3)
    assert run.status == "complete", run.message
    assert set(run.signals) >= {"s", "r", "u_d", "p"}
    assert run.signals["s"].shape == (3, 1000, 1)
    assert np.all(np.isfinite(run.u)) and np.all(np.abs(run.u) <= 10.0)
    # trial 2 starts where trial 1 left off: identical resets, different inputs
    assert not np.allclose(run.u[0], run.u[1])
    assert abs(run.signals["r"][0, 0, 0]) < 1e-12  # r_i(0) = 0 (ṗ_r(0) = ṗ(0))


@pytest.mark.parametrize("horizon", [2, 5])
def test_every_variant_runs_on_very_short_trials(horizon):
    # the Q-filter's padding must fit a horizon shorter than its default pad length
    spec = load_task(TASK, horizon_steps=horizon)
    for name in spec.controllers:
        run = run_controller(spec, name, iterations=2)
        assert run.status == "complete", f"{TASK} · {name} (N = {horizon}): {run.message}"


def test_inverse_none_sends_the_desired_output():
    spec = load_task(TASK, horizon_steps=200)
    run = run_controller(spec, "adaptive_nodz", iterations=1)
    assert np.allclose(run.u[0, :, 0], np.clip(run.signals["u_d"][0, :, 0], -10, 10))
    run = run_controller(spec, "adaptive_dz", iterations=1)
    assert not np.allclose(run.u[0, :, 0], run.signals["u_d"][0, :, 0])


def test_every_run_records_the_tip_deflection_the_policy_sees():
    spec = load_task(TASK, horizon_steps=300)
    run = run_controller(spec, "adaptive_dz", 2)
    assert run.signals[TIP_SIGNAL].shape == run.signals["p"].shape == (2, 300, 1)
    assert np.array_equal(run.signals[TIP_SIGNAL], run.signals["p"])  # sample t_k, bitwise
    assert np.max(np.abs(run.signals[TIP_SIGNAL])) > 0
    # a law that does not know p (the rigid-arm PD law) gets it recorded all the same
    assert run_controller(spec, "pd", 1).signals[TIP_SIGNAL].shape == (1, 300, 1)


def test_report_flexible_arm_section_from_saved_runs(tmp_path):
    with_inverse = report.FLEX_WITH
    jobs = plan([TASK], [with_inverse, report.FLEX_WITHOUT, "pd"], 2, {"horizon_steps": 300})
    assert execute(jobs, tmp_path, workers=1).exit_code == 0
    text = report.build(tmp_path).read_text()
    section = text[text.index("## Flexible arm") :]
    table = [line for line in section.splitlines() if line.startswith("| ")]
    assert any("RMS s [rad/s] trial 1 → K" in line for line in table), table
    rows = {line.split("|")[1].strip(): line for line in table}
    assert f"{with_inverse} (flexible)" in rows and "pd (pd)" in rows
    saved = {r.controller: r for _, r, _ in finished_runs(tmp_path)}
    peak = np.abs(saved["pd"].signals[TIP_SIGNAL]).max() * 1e3
    assert f"{peak:.3g} /" in rows["pd (pd)"], rows["pd (pd)"]  # max |p| in mm, from the saved run
    assert f"RMS s, trial 1 / trial 2 ({with_inverse})" in section
    for fig in report.FLEX_FIGURES:
        assert f"](figures/{fig.stem}.png)" in section, fig
        assert (tmp_path / "figures" / f"{fig.stem}.png").is_file(), fig
    assert (tmp_path / "figures" / "srv02_flex_sine_tip_deflection.png").is_file()


# --- the claims on the full task (slow) ------------------------------------------


@pytest.fixture(scope="session")  # not module: a worker running other modules' tests between
def flex_runs(runs, tmp_path_factory):  # these would tear a module fixture down and load again
    """The two 10-trial runs, as saved and read back (the report reads them so): the very
    runs tests/test_convergence.py pins, made once in this worker (tests/conftest.py)."""
    saved, out = tmp_path_factory.mktemp("flex"), {}
    for name in ("adaptive_dz", "adaptive_nodz"):
        run = runs.run(TASK, name, load_task(TASK).controllers[name].iterations)
        assert run.status == "complete", f"{TASK} · {name}: {run.message}"
        assert run.iterations == 10, f"{TASK} · {name}: {run.iterations} trials"
        out[name] = Run.load(run.save(saved))
    return out


#: the tests on ``flex_runs`` run in the worker that made the runs (``make test``:
#: ``--dist loadgroup``)
FLEX_RUNS = run_group(TASK)


def _rms(x):
    return np.sqrt(np.mean(np.square(x[..., 0]), axis=1))


@pytest.mark.slow
@FLEX_RUNS
def test_rms_s_falls_five_fold_by_trial_10(flex_runs):
    s = _rms(flex_runs["adaptive_dz"].signals["s"])
    assert s[0] / s[9] >= MIN_RMS_S_DROP, (
        f"{TASK} · adaptive_dz: RMS s trial 1 {s[0]:.4g} / trial 10 {s[9]:.4g} = "
        f"{s[0] / s[9]:.2f} < {MIN_RMS_S_DROP}; per trial: {np.round(s, 5).tolist()}"
    )


@pytest.mark.slow
@FLEX_RUNS
def test_smooth_inverse_halves_the_trial_10_error(flex_runs):
    with_inv = flex_runs["adaptive_dz"].rms_error[9, 0]
    without = flex_runs["adaptive_nodz"].rms_error[9, 0]
    assert without / with_inv >= MIN_WITH_WITHOUT_RATIO, (
        f"{TASK}: RMS e at trial 10 without the inverse {np.degrees(without):.4f}° / with it "
        f"{np.degrees(with_inv):.4f}° = {without / with_inv:.2f} < {MIN_WITH_WITHOUT_RATIO}"
    )


@pytest.mark.slow
@FLEX_RUNS
@pytest.mark.parametrize("name", ["adaptive_dz", "adaptive_nodz"])
def test_converges_by_the_pinned_iteration(flex_runs, name):
    run = flex_runs[name]
    expect = load_task(TASK).controllers[name].expect
    run.tolerance = expect.tolerance
    trace = np.round(np.degrees(run.max_error[:, 0]), 3).tolist()
    assert run.converged_at is not None and run.converged_at <= expect.converged_within, (
        f"{TASK} · {name}: converged at {run.converged_at}, pinned ≤ {expect.converged_within} "
        f"(tolerance {np.degrees(expect.tolerance):.3g}°); max|e| per trial [°]: {trace}"
    )


@pytest.mark.slow
@FLEX_RUNS
@pytest.mark.parametrize("name", ["adaptive_dz", "adaptive_nodz"])
def test_tip_deflection_stays_bounded(flex_runs, name):
    tip = np.abs(flex_runs[name].signals[TIP_SIGNAL][..., 0]).max(axis=1) * 1e3  # mm per trial
    assert tip.max() <= MAX_TIP_MM, f"{TASK} · {name}: max |p| per trial [mm] {tip.round(3)}"
    # no trial-to-trial growth at the end (the learning does not excite the link)
    assert tip[9] <= 1.1 * tip[4], f"{TASK} · {name}: max |p| grows: {tip.round(3)}"


def test_policy_never_reads_the_true_dead_zone():
    # the dead-zone parameters reach the policy only through its gains, and only the oracle
    # variant has them; the smooth and none variants see the environment's observation only
    spec = load_task(TASK)
    env = ilc_mj.make(spec)
    for name in ("adaptive_dz", "adaptive_nodz"):
        gains = spec.controllers[name].gains
        assert all(getattr(gains, f"oracle_{k}") is None for k in ("b_r", "b_l", "m_r", "m_l"))
    assert "deadzone" not in " ".join(env.reset().observation)
