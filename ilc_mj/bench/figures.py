"""Report figures (PNG), drawn the same way for every task: matplotlib with the Agg canvas.

Each ``plot_*`` function takes saved or fresh :class:`~ilc_mj.run.results.Run` objects, returns
the matplotlib ``Figure`` and, given ``path``, also writes it there atomically (a PNG).
No pyplot state is used, so the functions are safe in worker processes and threads.

Trials are numbered from 1 as in the thesis; a negative number counts from the end
(``-1`` is the last trial). Angles are drawn in degrees (``Run.display_scale``), time in s.

    plot_tracking(run, (1, 2, -1), "fig.png")   # y_d and y at trials 1, 2 and last
    plot_error(run, (1, 2, -1), "err.png")      # e(t) at those trials
    plot_signal(run, "s", (1, 2, -1), "s.png")  # a recorded signal (sliding variable s)
    plot_convergence([run_a, run_b], "c.png")   # max |e| per iteration, log y, one line each
    plot_signal_peaks([run_a, run_b], "tip_deflection", "p.png", scale=1e3, unit="mm")
                                                # max |signal| per iteration, one line each
    plot_comparison([run_a, run_b], "t.png")    # a task's controllers: max |e| per
                                                # iteration and last trial's |e(t)|
    run_figures(run, "figures", stem)           # the per-run set: tracking, error, input,
                                                # signals (on demand: --run-figures)

The report draws one :func:`plot_comparison` per task (its controllers together); the
thesis figures of the report are the other plots of chosen runs and trials, with a
``title`` naming the figure.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ilc_mj.run.results import Run, atomic_write

DPI = 110
#: at most TICKS + 1 major ticks per axis of a time plot
TICKS = 4
#: tick steps (times a power of ten) as matplotlib's default locator takes them
STEPS = (1, 2, 2.5, 5, 10)
#: trial colours, first to last (colour-blind safe: Okabe–Ito)
TRIAL_COLOURS = ("#E69F00", "#56B4E9", "#009E73", "#CC79A7", "#0072B2", "#D55E00")
VARIANT_COLOURS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442")


def resolve_trials(run: Run, trials: Sequence[int]) -> list[int]:
    """Returns the 1-based trial numbers ``trials`` names in ``run`` (negative counts from
    the end), in order, without duplicates or trials the run does not have."""
    out: list[int] = []
    for k in trials:
        i = k if k > 0 else run.iterations + 1 + k
        if 1 <= i <= run.iterations and i not in out:
            out.append(i)
    return out


def _new_figure(rows: int, width: float = 7.5, row_height: float = 2.4) -> Figure:
    # Fixed margins (in inches, converted to fractions): constrained layout would cost
    # about half the drawing time of a figure.
    height = 0.9 + row_height * rows
    fig = Figure(figsize=(width, height), dpi=DPI)
    FigureCanvasAgg(fig)
    fig.subplots_adjust(
        left=0.9 / width,
        right=1 - 0.2 / width,
        bottom=0.5 / height,
        top=1 - 0.35 / height,
        hspace=0.45 * 2.4 / row_height,
    )
    return fig


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Writes ``fig`` as a PNG to ``path`` atomically; returns the path."""
    path = Path(path)
    buf = io.BytesIO()
    # zlib level 1 instead of PIL's 6: 6 % of a figure's CPU for files ~8 % larger
    fig.savefig(buf, format="png", dpi=DPI, pil_kwargs={"compress_level": 1})
    atomic_write(path, lambda f: f.write(buf.getvalue()))
    return path


def _finish(fig: Figure, path: str | Path | None) -> Figure:
    if path is not None:
        save_figure(fig, path)
    return fig


def _title(run: Run, what: str, title: str = "") -> str:
    return title or f"{run.task} · {run.controller} ({run.law}): {what}"


def _channel_plot(
    run: Run,
    arrays: dict[str, np.ndarray],
    trials: Sequence[int],
    what: str,
    reference: np.ndarray | None,
    names: Sequence[str],
    scale: np.ndarray,
    units: Sequence[str],
    path,
    title: str = "",
) -> Figure:
    chosen = resolve_trials(run, trials)
    n = len(names)
    fig = _new_figure(n)
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    for c, ax in enumerate(axes):
        if reference is not None and reference.shape[0]:
            ax.plot(run.t, reference[0, :, c] * scale[c], color="black", lw=1.2, ls="--", label="reference")
        for j, i in enumerate(chosen):
            ax.plot(
                run.t,
                arrays["data"][i - 1, :, c] * scale[c],
                lw=1.0,
                color=TRIAL_COLOURS[j % len(TRIAL_COLOURS)],
                label=f"trial {i}",
            )
        ax.set_ylabel(f"{names[c]} [{units[c]}]" if units[c] else names[c])
        # at most TICKS + 1 ticks per axis (matplotlib's default asks for up to 9 on a 7.5 in axis):
        # each tick is a line, a gridline and a label laid out on every draw, the bulk
        # of a figure's drawing time (15-20 % less CPU per figure)
        ax.xaxis.set_major_locator(MaxNLocator(TICKS, steps=STEPS))
        ax.yaxis.set_major_locator(MaxNLocator(TICKS, steps=STEPS))
        ax.grid(True, alpha=0.3)
    # y given: the title is not re-placed above the axes' decorations on every draw (a
    # fifth of a figure's drawing time; nothing is drawn above the top panel)
    axes[0].set_title(_title(run, what, title), fontsize=9, y=1.0)
    axes[0].legend(fontsize=7, loc="best", ncol=min(4, len(chosen) + 1))
    axes[-1].set_xlabel("time [s]")
    return _finish(fig, path)


def plot_tracking(
    run: Run, trials: Sequence[int] = (1, 2, -1), path: str | Path | None = None, title: str = ""
) -> Figure:
    """Plots y_d (dashed) and y at the given trials, one panel per output channel."""
    scale = run.display_scale()
    units = run.display_units()
    return _channel_plot(
        run, {"data": run.y}, trials, "tracking", run.y_d, run.outputs, scale, units, path, title
    )


def plot_error(
    run: Run, trials: Sequence[int] = (1, 2, -1), path: str | Path | None = None, title: str = ""
) -> Figure:
    """Plots e = y_d − y over time at the given trials, one panel per output channel."""
    scale = run.display_scale()
    units = run.display_units()
    what = "tracking error e = y_d − y"
    return _channel_plot(run, {"data": run.e}, trials, what, None, run.outputs, scale, units, path, title)


def plot_input(run: Run, trials: Sequence[int] = (1, 2, -1), path: str | Path | None = None) -> Figure:
    """Plots the control input u over time at the given trials, one panel per actuator."""
    ones = np.ones(len(run.actuators))
    return _channel_plot(
        run, {"data": run.u}, trials, "input u", None, run.actuators, ones, [""] * len(run.actuators), path
    )


def plot_signal(
    run: Run, name: str, trials: Sequence[int] = (1, 2, -1), path: str | Path | None = None, title: str = ""
) -> Figure:
    """Plots a recorded signal (``run.signals[name]``: the controller's, e.g. the sliding
    variable ``s``, or a sensor the plant records, e.g. ``tip_deflection``)."""
    if name not in run.signals:
        raise KeyError(
            f"{run.task} · {run.controller}: no signal {name!r} (has: {', '.join(run.signals) or 'none'})"
        )
    data = run.signals[name]
    width = data.shape[-1]
    labels = [name] if width == 1 else [f"{name}[{c}]" for c in range(width)]
    return _channel_plot(
        run, {"data": data}, trials, f"signal {name}", None, labels, np.ones(width), [""] * width, path, title
    )


def convergence_metric(run: Run) -> tuple[np.ndarray, str, float | None]:
    """Returns (max |e| per iteration over all channels (K,), its unit, the tolerance in
    that unit). Degrees when every output is an angle, else the task's units, so the
    curve crosses the tolerance line where ``converged_at`` says."""
    values = run.max_error.max(axis=1) if run.iterations else np.zeros(0)
    tol = run.tolerance
    if run.angular and all(run.angular):
        scale = 180.0 / np.pi
        return values * scale, "deg", None if tol is None else tol * scale
    unit = "m" if not any(run.angular) else "task units"
    return values, unit, tol


def plot_convergence(
    runs: Sequence[Run], path: str | Path | None = None, labels: Sequence[str] | None = None, title: str = ""
) -> Figure:
    """Plots max |e| per iteration on a log scale, one line per run (variant), with each
    run's tolerance as a dotted line of the same colour."""
    fig = _new_figure(1, row_height=3.4)
    ax = fig.subplots()
    units = set()
    tolerances: dict[float, str] = {}
    for j, run in enumerate(runs):
        values, unit, tol = convergence_metric(run)
        units.add(unit)
        colour = VARIANT_COLOURS[j % len(VARIANT_COLOURS)]
        label = (
            labels[j]
            if labels is not None
            else (
                f"{run.controller}" if len({r.task for r in runs}) == 1 else f"{run.task} · {run.controller}"
            )
        )
        if run.converged_at is not None:
            label += f" (converged at {run.converged_at})"
        ax.semilogy(
            np.arange(1, len(values) + 1),
            np.maximum(values, 1e-12),
            marker="o",
            ms=3,
            lw=1.2,
            color=colour,
            label=label,
        )
        if tol is not None and tol not in tolerances:
            tolerances[tol] = colour
    for tol, colour in tolerances.items():
        ax.axhline(tol, color=colour, ls=":", lw=1.0)
    ax.set_xlabel("iteration")
    ax.set_ylabel(f"max |e| [{' / '.join(sorted(units))}]" if units else "max |e|")
    ax.grid(True, which="both", alpha=0.3)
    ax.xaxis.get_major_locator().set_params(integer=True)
    if runs:
        ax.set_title(
            title or (runs[0].task if len({r.task for r in runs}) == 1 else "max |e| per iteration"),
            fontsize=9,
        )
        ax.legend(fontsize=7, loc="best")
    return _finish(fig, path)


def plot_signal_peaks(
    runs: Sequence[Run],
    name: str,
    path: str | Path | None = None,
    scale: float = 1.0,
    unit: str = "",
    title: str = "",
) -> Figure:
    """Plots max |signal| per iteration (over time and channels, times ``scale``, in ``unit``),
    one line per run that records ``name``."""
    fig = _new_figure(1, row_height=3.0)
    ax = fig.subplots()
    drawn = 0
    for j, run in enumerate(runs):
        data = run.signals.get(name)
        if data is None or not data.shape[0]:
            continue
        peaks = np.abs(data).reshape(data.shape[0], -1).max(axis=1) * scale
        ax.plot(
            np.arange(1, len(peaks) + 1),
            peaks,
            marker="o",
            ms=3,
            lw=1.2,
            color=VARIANT_COLOURS[j % len(VARIANT_COLOURS)],
            label=run.controller if len({r.task for r in runs}) == 1 else f"{run.task} · {run.controller}",
        )
        drawn += 1
    ax.set_xlabel("iteration")
    ax.set_ylabel(f"max |{name}| [{unit}]" if unit else f"max |{name}|")
    ax.grid(True, alpha=0.3)
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.set_title(title or f"max |{name}| per iteration", fontsize=9)
    if drawn:
        ax.legend(fontsize=7, loc="best")
    return _finish(fig, path)


def plot_comparison(runs: Sequence[Run], path: str | Path | None = None, title: str = "") -> Figure:
    """Plots, for the controllers (variants) of one task: max |e| per iteration (log y, a
    line per run, each distinct tolerance dotted in the colour of its first run) and
    |e(t)| of each run's last trial (max over channels; log y from a hundredth of the
    smallest run's peak, so that a converged run's error reads beside a baseline's 1000×
    larger one; no tolerance line), in the units of :func:`convergence_metric`."""
    fig = _new_figure(2, row_height=3.0)
    ax_c, ax_e = fig.subplots(2, 1)
    tolerances: dict[float, str] = {}
    units: set[str] = set()
    peaks: list[float] = []  # each last trial's largest |e(t)|
    for j, run in enumerate(runs):
        colour = VARIANT_COLOURS[j % len(VARIANT_COLOURS)]
        # past the palette's colours, the same colours dashed (dotted: the tolerances)
        style = ("-", "--", "-.")[j // len(VARIANT_COLOURS) % 3]
        values, unit, tol = convergence_metric(run)
        units.add(unit)
        label = run.controller + (
            f" (converged at {run.converged_at})" if run.converged_at is not None else ""
        )
        ax_c.semilogy(
            np.arange(1, len(values) + 1),
            np.maximum(values, 1e-12),
            marker="o",
            ms=3,
            color=colour,
            ls=style,
            label=label,
        )
        if tol is not None and tol not in tolerances:
            tolerances[tol] = colour
        if run.iterations:
            scale = 180.0 / np.pi if unit == "deg" else 1.0
            abs_e = np.max(np.abs(run.e[-1]), axis=1) * scale
            last = f"{run.controller}, trial {run.iterations}"
            ax_e.plot(run.t, abs_e, lw=0.9, color=colour, ls=style, label=last)
            peaks.append(float(np.max(abs_e, initial=0.0)))
    unit = " / ".join(sorted(units))
    for tol, colour in tolerances.items():
        ax_c.axhline(tol, color=colour, ls=":", lw=1.0, label=f"tolerance {tol:.3g} {unit}")
    ax_c.set_ylabel(f"max |e| [{unit}]" if units else "max |e|")
    ax_e.set_ylabel(f"|e(t)| [{unit}]" if units else "|e(t)|")
    ax_c.set_xlabel("iteration")
    ax_e.set_xlabel("time [s]")
    # few ticks on the time axes, as on the per-run figures (their labels' layout is most
    # of a figure's drawing time)
    ax_e.xaxis.set_major_locator(MaxNLocator(TICKS, steps=STEPS))
    positive = [p for p in peaks if np.isfinite(p) and p > 0]
    if positive:  # zeros (e(0) = 0, a sign change) clipped to the axis' bottom
        ax_e.set_yscale("log", nonpositive="clip")
        ax_e.set_ylim(min(positive) / 100.0, max(positive) * 2.0)
    else:
        ax_e.yaxis.set_major_locator(MaxNLocator(TICKS, steps=STEPS))
    for ax in (ax_c, ax_e):
        ax.grid(True, which="both", alpha=0.3)
    ax_c.xaxis.set_major_locator(MaxNLocator(TICKS + 4, integer=True))
    if runs:
        ax_c.set_title(
            title or f"{runs[0].task}: " + ", ".join(r.controller for r in runs), fontsize=9, y=1.0
        )
        ax_c.legend(fontsize=7, loc="best")
        # one legend, the top one (same colours below): a "best" legend over the time
        # series' thousands of points was a third of the figure's drawing time
        ax_e.set_title("each one's last trial, colours as above", fontsize=8, y=1.0)
    return _finish(fig, path)


#: the per-run figures every run with trials gets, besides one per recorded signal
RUN_FIGURE_KINDS = ("tracking", "error", "input")


def run_figure_kinds(run: Run) -> list[str]:
    """Returns the kinds of per-run figure :func:`run_figures` draws for ``run``
    (``tracking``, ``error``, ``input``, ``signal_<name>`` per recorded signal), none for a
    run without trials."""
    if run.iterations == 0:
        return []
    return [*RUN_FIGURE_KINDS, *(f"signal_{n}" for n, data in run.signals.items() if data.shape[0])]


def run_figure_path(directory: str | Path, stem: str, kind: str) -> Path:
    """Returns where the per-run figure ``kind`` of the run ``stem`` is
    (``<directory>/<stem>_<kind>.png``)."""
    return Path(directory) / f"{stem}_{kind}.png"


def has_run_figures(run: Run, directory: str | Path, stem: str) -> bool:
    """Returns whether every per-run figure of ``run`` is in ``directory`` (False for a run
    without trials: it has none)."""
    kinds = run_figure_kinds(run)
    return bool(kinds) and all(run_figure_path(directory, stem, k).is_file() for k in kinds)


def remove_run_figures(run: Run, directory: str | Path, stem: str) -> None:
    """Removes the per-run figures of the run ``stem`` that ``run`` would have: when a run
    is redone without them, no figure of the run it replaces is left to be linked."""
    for kind in run_figure_kinds(run) or RUN_FIGURE_KINDS:
        run_figure_path(directory, stem, kind).unlink(missing_ok=True)


def run_figures(
    run: Run, directory: str | Path, stem: str, trials: Sequence[int] = (1, 2, -1)
) -> dict[str, Path]:
    """Writes the per-run figures (tracking, error, input and every signal:
    :func:`run_figure_kinds`) as ``<directory>/<stem>_<kind>.png``; returns {kind: path}.
    Nothing for an empty run."""
    draw = {
        "tracking": lambda p: plot_tracking(run, trials, p),
        "error": lambda p: plot_error(run, trials, p),
        "input": lambda p: plot_input(run, trials, p),
    }
    out: dict[str, Path] = {}
    for kind in run_figure_kinds(run):
        path = run_figure_path(directory, stem, kind)
        if kind in draw:
            draw[kind](path)
        else:
            plot_signal(run, kind.removeprefix("signal_"), trials, path)
        out[kind] = path
    return out
