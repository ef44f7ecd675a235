"""ilc_mj/bench/figures.py: the per-task comparison figure (what the report draws per task)
and the per-run figures drawn on demand, on hand-made runs (no simulation)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from matplotlib.colors import to_hex

from ilc_mj.bench import figures as figs
from ilc_mj.run.results import Run

DEG = math.pi / 180
N = 5  # samples per trial


def _run(peaks, controller="pd", tolerance=0.6 * DEG, angular=(True,), signals=None) -> Run:
    """A run whose trial k has |e| = peaks[k] (output units) at sample 1, half of it at
    sample 3 and 0 elsewhere, on one output per entry of ``angular``."""
    k, width = len(peaks), len(angular)
    e = np.zeros((k, N, width))
    e[:, 1, :] = np.reshape(peaks, (k, 1))
    e[:, 3, :] = -0.5 * np.reshape(peaks, (k, 1))
    return Run(
        task="srv02_rigid/sine",
        controller=controller,
        law=controller,
        dt=0.01,
        outputs=tuple(f"y{c}" for c in range(width)),
        actuators=("u",),
        angular=tuple(angular),
        tolerance=tolerance,
        t=np.arange(N) * 0.01,
        y_d=np.zeros_like(e),
        y=-e,
        e=e,
        u=np.ones((k, N, 1)),
        signals=signals or {},
    )


def test_comparison_convergence_per_controller_log_scale_one_line_per_tolerance(tmp_path):
    pd = _run([10 * DEG, 1 * DEG, 0.1 * DEG])
    p = _run([10 * DEG, 5 * DEG], controller="p")
    other = _run([1.0, 0.5], controller="x", tolerance=0.3 * DEG)
    path = tmp_path / "t.png"
    fig = figs.plot_comparison([pd, p, other], path, title="T")
    assert path.read_bytes().startswith(b"\x89PNG")
    ax_c, ax_e = fig.axes
    assert ax_c.get_yscale() == "log" and ax_c.get_title() == "T"
    curves = [line for line in ax_c.get_lines() if line.get_marker() == "o"]
    assert [line.get_label() for line in curves] == ["pd (converged at 3)", "p", "x"]
    np.testing.assert_allclose(curves[0].get_ydata(), [10, 1, 0.1])  # degrees
    np.testing.assert_allclose(curves[1].get_xdata(), [1, 2])  # iterations from 1
    colours = [to_hex(line.get_color()) for line in curves]
    assert colours == [c.lower() for c in figs.VARIANT_COLOURS[:3]]
    # each distinct tolerance once, in the colour of its first run, named in the legend
    tol = [line for line in ax_c.get_lines() if line.get_linestyle() == ":"]
    assert [line.get_ydata()[0] for line in tol] == pytest.approx([0.6, 0.3])
    assert [to_hex(line.get_color()) for line in tol] == [colours[0], colours[2]]
    assert [line.get_label() for line in tol] == ["tolerance 0.6 deg", "tolerance 0.3 deg"]
    legend = [t.get_text() for t in ax_c.get_legend().get_texts()]
    assert legend == ["pd (converged at 3)", "p", "x", "tolerance 0.6 deg", "tolerance 0.3 deg"]
    # the last trial's |e(t)| (max over channels), no tolerance line
    e_lines = ax_e.get_lines()
    assert [line.get_label() for line in e_lines] == ["pd, trial 3", "p, trial 2", "x, trial 2"]
    np.testing.assert_allclose(e_lines[0].get_ydata(), [0, 0.1, 0, 0.05, 0])
    np.testing.assert_allclose(e_lines[2].get_xdata(), pd.t)
    # on a log scale from a hundredth of the smallest peak to twice the largest
    peaks = [float(np.max(line.get_ydata())) for line in e_lines]
    assert ax_e.get_yscale() == "log" and min(peaks) < max(peaks)
    assert ax_e.get_ylim() == pytest.approx((min(peaks) / 100, max(peaks) * 2))
    assert ax_c.get_ylabel() == "max |e| [deg]" and ax_e.get_ylabel() == "|e(t)| [deg]"
    assert ax_e.get_xlabel() == "time [s]" and ax_c.get_xlabel() == "iteration"
    # one legend, the top one; the colours say the same below
    assert ax_e.get_legend() is None and ax_e.get_title() == "each one's last trial, colours as above"


def test_comparison_past_the_palette_the_colours_again_dashed():
    n = len(figs.VARIANT_COLOURS)
    runs = [_run([1.0, 0.5], controller=f"c{j}") for j in range(n + 2)]
    ax_c, ax_e = figs.plot_comparison(runs).axes
    curves = [line for line in ax_c.get_lines() if line.get_marker() == "o"]
    assert [line.get_linestyle() for line in curves] == ["-"] * n + ["--"] * 2
    assert [line.get_linestyle() for line in ax_e.get_lines()] == ["-"] * n + ["--"] * 2
    assert to_hex(curves[n].get_color()) == to_hex(curves[0].get_color())


def test_comparison_in_the_task_units_and_with_the_default_title():
    drone = _run([0.2, 0.01], controller="ilc", tolerance=0.05, angular=(False, False))
    fig = figs.plot_comparison([drone, _run([0.3], controller="lqr", tolerance=0.05, angular=(False, False))])
    ax_c, ax_e = fig.axes
    assert ax_c.get_title() == "srv02_rigid/sine: ilc, lqr"
    assert ax_c.get_ylabel() == "max |e| [m]"
    np.testing.assert_allclose(ax_e.get_lines()[0].get_ydata(), [0, 0.01, 0, 0.005, 0])  # metres
    tol = [line for line in ax_c.get_lines() if line.get_linestyle() == ":"]
    assert len(tol) == 1 and tol[0].get_label() == "tolerance 0.05 m"
    # a value of 0 is drawn at 1e-12 (log scale), not lost
    zero = figs.plot_comparison([_run([1.0, 0.0], angular=(False,), tolerance=None)])
    assert zero.axes[0].get_lines()[0].get_ydata()[-1] == 1e-12
    assert not [line for line in zero.axes[0].get_lines() if line.get_linestyle() == ":"]
    # a last trial without error has no log scale to draw on: linear
    assert np.max(zero.axes[1].get_lines()[0].get_ydata()) == 0 and zero.axes[1].get_yscale() == "linear"


def test_run_figure_kinds_paths_and_removal(tmp_path):
    signals = {"s": np.zeros((2, N, 1)), "none": np.zeros((0, N, 1))}
    run = _run([1.0, 0.5], signals=signals)
    assert figs.run_figure_kinds(run) == ["tracking", "error", "input", "signal_s"]
    assert figs.run_figure_kinds(_run([])) == []
    assert figs.run_figure_path(tmp_path, "a__pd", "error") == tmp_path / "a__pd_error.png"
    assert not figs.has_run_figures(run, tmp_path, "a__pd")
    drawn = figs.run_figures(run, tmp_path, "a__pd", trials=(1, -1))
    assert list(drawn) == ["tracking", "error", "input", "signal_s"]
    assert all(p.read_bytes().startswith(b"\x89PNG") for p in drawn.values())
    assert figs.has_run_figures(run, tmp_path, "a__pd")
    assert not figs.has_run_figures(_run([]), tmp_path, "a__pd")  # no trials: none to have
    (tmp_path / "a__pd_x_tracking.png").write_bytes(b"")  # another run's
    figs.remove_run_figures(run, tmp_path, "a__pd")
    assert [p.name for p in tmp_path.iterdir()] == ["a__pd_x_tracking.png"]
    # a run without trials removes the kinds every run has
    for kind in ("tracking", "error", "input", "signal_s"):
        figs.run_figure_path(tmp_path, "b", kind).write_bytes(b"")
    figs.remove_run_figures(_run([]), tmp_path, "b")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a__pd_x_tracking.png", "b_signal_s.png"]
    assert figs.run_figures(_run([]), tmp_path, "c") == {}
