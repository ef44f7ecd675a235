"""ilc_mj/bench/report.py on hand-made results directories (no simulation, no drawing):
every cell of the thesis tables (expect, tolerance, status, per-channel values), the
header, the sections a bench, a compare and a sweep get (Robustness, Matrix, Variants, the
flexible arm, Not finished) and the figures each names, pinned as text.

Runs are built from their max |e|: each trial's error is that peak at sample 0 and zero
after it (4 samples), so max |e| is the peak and RMS e half of it; the input likewise.
Drawing is replaced by a recorder (the figures module has its own tests): what is checked
is which figures the report asks for, under which names, and how it links them."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from ilc_mj.bench import figures as figs
from ilc_mj.bench import layout, report
from ilc_mj.bench import matrix as mx
from ilc_mj.plants.srv02_flex import TIP_SIGNAL
from ilc_mj.run.results import Run

RIGID = "srv02_rigid/sine"
DEG = math.pi / 180
TOL = 0.6 * DEG  # the rigid arm's tolerance, 0.6°
N = 4  # samples per trial


def _run(
    peaks=(10.0, 1.0, 0.5),
    inputs=(2.0, 1.5, 1.25),
    *,
    task=RIGID,
    controller="pd",
    law="pd",
    outputs=("servo_angle",),
    actuators=("servo_voltage",),
    angular=(True,),
    tolerance=TOL,
    status="complete",
    **fields,
) -> Run:
    """A run whose trial k has max |e| ``peaks[k]`` (degrees on angular outputs, else
    output units; a scalar per trial or one value per output) and max |u| ``inputs[k]``."""
    scale = np.where(np.asarray(angular, dtype=bool), DEG, 1.0)
    k = len(peaks)
    peaks = np.asarray(peaks, dtype=float).reshape(k, -1 if k else len(outputs)) * scale
    inputs = np.asarray(inputs, dtype=float).reshape(k, -1 if k else len(actuators))
    e = np.zeros((k, N, len(outputs)))
    e[:, 0, :] = peaks
    u = np.zeros((k, N, len(actuators)))
    u[:, 0, :] = inputs
    return Run(
        task=task,
        controller=controller,
        law=law,
        dt=0.002,
        outputs=tuple(outputs),
        actuators=tuple(actuators),
        angular=tuple(angular),
        tolerance=tolerance,
        t=np.arange(N) * 0.002,
        y_d=np.zeros_like(e),
        y=-e,
        e=e,
        u=u,
        status=status,
        **fields,
    )


def _drone(peaks=((0.2, 0.1), (0.012, 0.03)), inputs=((1.25, 3.0), (2.0, 2.5)), **fields) -> Run:
    base = dict(
        task="qdrone/xyz",
        controller="ilc",
        law="quadrotor_ilc",
        outputs=("x", "z"),
        actuators=("rotor_1", "rotor_2"),
        angular=(False, False),
        tolerance=0.05,
    )
    base.update(fields)
    return _run(peaks, inputs, **base)


def _entry(run: Run | None = None, **fields) -> dict:
    """A summary entry as ``ilc-mj bench`` writes it for ``run`` (or a job without one)."""
    task = fields.pop("task", run.task if run else RIGID)
    controller = fields.pop("controller", run.controller if run else "pd")
    condition = fields.get("condition", "")
    stem = f"{task.replace('/', '_')}__{controller}" + (f"@{condition}" if condition else "")
    entry = {
        "task": task,
        "controller": controller,
        "stem": stem,
        "status": run.status if run else "failed",
        "message": "",
        "law": run.law if run else "pd",
        "table": "",
        "baseline": False,
        "thesis": {},
        "expect": None,
        "tolerance": run.tolerance if run else TOL,
        "angular": list(run.angular) if run else [True],
        "condition": "",
    }
    entry.update(fields)
    return entry


def _results(directory: Path, items, kind: str = "bench", **summary) -> Path:
    """Writes a results directory: ``summary.json`` of the entries, each run saved."""
    for entry, run in items:
        if run is not None:
            run.save(directory / layout.RUNS, entry["stem"])
    data = {"run_id": "r1", "kind": kind, "created": "2026-01-02T03:04:05", **summary}
    layout.write_summary(directory, data, {e["stem"]: e for e, _ in items})
    return directory


class Drawn(list):
    """The drawing calls: (function, file name, title or None); ``args`` and ``kwargs`` by
    file name (the arguments before the path, the keywords)."""

    def __init__(self):
        super().__init__()
        self.args: dict[str, tuple] = {}
        self.kwargs: dict[str, dict] = {}


@pytest.fixture
def drawn(monkeypatch):
    """Replaces every drawing call of the report by a recorder that writes an empty file
    at the path asked for; returns the :class:`Drawn` calls."""
    calls = Drawn()

    def recorder(name, path_arg):
        def draw(*args, **kwargs):
            path = Path(args[path_arg] if len(args) > path_arg else kwargs["path"])
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(b"")
            calls.append((name, path.name, kwargs.get("title")))
            calls.args[path.name], calls.kwargs[path.name] = args[:path_arg], kwargs

        return draw

    for name, path_arg in [
        ("plot_convergence", 1),
        ("plot_comparison", 1),
        ("plot_signal", 3),
        ("plot_tracking", 2),
        ("plot_error", 2),
        ("plot_signal_peaks", 2),
    ]:
        monkeypatch.setattr(figs, name, recorder(name, path_arg))

    def run_figures(run, directory, stem):
        kinds = ["tracking", "error", "input", *(f"signal_{s}" for s in run.signals)]
        for k in kinds:
            (Path(directory) / f"{stem}_{k}.png").write_bytes(b"")
        calls.append(("run_figures", stem, None))

    monkeypatch.setattr(figs, "run_figures", run_figures)
    monkeypatch.setattr(mx, "heatmap", recorder("heatmap", 2))
    return calls


# --- small pieces -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "x, digits, text",
    [
        (None, 4, "—"),
        (math.nan, 4, "—"),
        (math.inf, 4, "—"),
        (-math.inf, 4, "—"),
        (np.float64(math.nan), 4, "—"),
        (0.123456, 4, "0.1235"),
        (0.123456, 3, "0.123"),
        (12345.6, 4, "1.235e+04"),
        (7, 4, "7"),
        (0.0, 4, "0"),
    ],
)
def test_numbers_show_with_4_significant_digits_and_a_dash_for_none_or_non_finite(x, digits, text):
    assert report._fmt(x, digits) == text


def test_numbers_default_to_4_significant_digits():
    assert report._fmt(2 / 3) == "0.6667"


@pytest.mark.parametrize(
    "text, expected",
    [
        ("Table 3.2", "table_3_2"),
        ("Figs 3.19–3.23", "figs_3_19_3_23"),
        ("A/B c", "a_b_c"),
        ("–", "x"),
        ("", "x"),
    ],
)
def test_slug(text, expected):
    assert report.slug(text) == expected


def test_table_keys_sort_by_the_first_number_and_other_runs_last():
    assert layout.table_key(report.OTHER) == (1, ())
    assert layout.table_key("Table 3.2") == (0, (3, 2), "Table 3.2")
    assert layout.table_key("Table 4") == (0, (4,), "Table 4")
    assert layout.table_key("Figs 3.19–3.23") == (0, (3, 19), "Figs 3.19–3.23")
    assert layout.table_key("Variants") == (0, (999,), "Variants")
    names = ["Variants", report.OTHER, "Table 4.1", "Table 3.10", "Table 3.2"]
    assert sorted(names, key=layout.table_key) == [
        "Table 3.2",
        "Table 3.10",
        "Table 4.1",
        "Variants",
        report.OTHER,
    ]


def test_thesis_values_floats_with_4_digits_the_rest_as_text_with_pipes_escaped():
    assert report._thesis_value(0.123456) == "0.1235"
    assert report._thesis_value(14) == "14"
    assert report._thesis_value("≤ 0.6° | 10") == "≤ 0.6° \\| 10"
    assert report._thesis_value(True) == "True"


def test_channels_one_angle_in_degrees_several_outputs_named_with_units():
    assert report._channels(_run(), np.array([0.39])) == "0.39°"
    assert report._channels(_drone(), np.array([0.012, 0.03])) == "x 0.012 m, z 0.03 m"
    mixed = _run(outputs=("x", "yaw"), angular=(False, True), peaks=[(1.0, 2.0)], inputs=[1.0])
    assert report._channels(mixed, np.array([0.5, 12.0])) == "x 0.5 m, yaw 12°"
    with pytest.raises(ValueError):  # one value per output, no fewer
        report._channels(_drone(), np.array([0.1, 0.2, 0.3]))


def test_md_table():
    assert report.md_table(["a", "b"], [["1", "2"], ["3", "4"]]) == [
        "| a | b |",
        "|---|---|",
        "| 1 | 2 |",
        "| 3 | 4 |",
    ]
    assert report.md_table(["only"], []) == ["| only |", "|---|"]


def test_image_links_are_relative_to_the_results_directory(tmp_path):
    assert report._image(tmp_path / "figures" / "a.png", tmp_path, "alt text") == "![alt text](figures/a.png)"


def test_thesis_figures_are_named_after_their_number():
    assert [f.stem for f in report.FLEX_FIGURES] == [
        "fig_3_19",
        "fig_3_20",
        "fig_3_21",
        "fig_3_22",
        "fig_3_23",
    ]
    assert report.ThesisFigure("4.7", "pd", "error", "").stem == "fig_4_7"


# --- the expect cell ----------------------------------------------------------------------


def _expect(run, within=3, status=None, **expect):
    entry = {
        "expect": {"converged_within": within, **expect},
        "status": status or (run.status if run else "failed"),
    }
    return report._expect_cell(entry, run)


@pytest.mark.parametrize(
    "peaks, within, cell",
    [
        ((10.0, 0.5, 0.5), 3, "yes (≤ 3)"),  # converged at 2
        ((10.0, 1.0, 0.5), 3, "yes (≤ 3)"),  # converged at 3: exactly the pin
        ((10.0, 1.0, 1.0, 0.5), 3, "**no** (≤ 3)"),  # converged at 4
        ((10.0, 1.0, 1.0), 3, "**no** (≤ 3)"),  # not converged in the 3 trials pinned
        ((10.0, 1.0), 3, "— (≤ 3; 2 run)"),  # not converged in 2 of the 3 trials pinned
        ((10.0, 0.5), 3, "yes (≤ 3)"),  # converged at 2 of the 3 pinned
        ((0.6, 0.6), 1, "yes (≤ 1)"),  # exactly the tolerance is within
        ((0.61, 0.5), 1, "**no** (≤ 1)"),
    ],
)
def test_expect_cell_on_complete_runs(peaks, within, cell):
    run = _run(peaks, [1.0] * len(peaks), tolerance=0.6 * DEG * (1 + 1e-12))
    assert _expect(run, within) == cell


def test_expect_cell_without_a_pin_or_without_a_run():
    assert report._expect_cell({"status": "complete"}, _run()) == "—"
    assert report._expect_cell({"expect": {}, "status": "complete"}, _run()) == "—"
    assert report._expect_cell({"expect": None, "status": "complete"}, None) == "—"
    assert _expect(None, 10) == "— (≤ 10)"


def test_expect_cell_reads_the_pin_s_own_tolerance_over_the_run_s():
    run = _run((10.0, 1.0, 0.5))  # within 0.6° from trial 3
    assert _expect(run, 2) == "**no** (≤ 2)"
    assert _expect(run, 2, tolerance=1.5 * DEG) == "yes (≤ 2)"
    assert _expect(run, 1, tolerance=20 * DEG) == "yes (≤ 1)"


def test_expect_cell_of_a_run_with_no_trials():
    assert _expect(_run((), ()), 3) == "— (≤ 3; 0 run)"


@pytest.mark.parametrize(
    "run_status, entry_status, cell",
    [
        ("diverged", "diverged", "**no** (≤ 3; diverged)"),
        ("diverging", "diverging", "**no** (≤ 3; diverging)"),
        ("diverged", "complete", "**no** (≤ 3; diverged)"),  # the run's own status first
        ("complete", "diverging", "**no** (≤ 3; diverging)"),  # else the job's
        ("interrupted", "interrupted", "— (≤ 3; interrupted)"),
        ("interrupted", "complete", "— (≤ 3; interrupted)"),
        ("complete", "failed", "— (≤ 3; failed)"),
        ("complete", "complete", "yes (≤ 3)"),
    ],
)
def test_expect_cell_follows_the_status_before_the_errors(run_status, entry_status, cell):
    run = _run((0.1, 0.1, 0.1), status=run_status)  # within the tolerance from trial 1
    assert report._expect_cell({"expect": {"converged_within": 3}, "status": entry_status}, run) == cell


def test_expect_cell_of_a_job_without_a_status_is_that_of_a_complete_one():
    assert report._expect_cell({"expect": {"converged_within": 3}}, _run((0.1,), (1.0,))) == "yes (≤ 3)"


# --- the tolerance cell -------------------------------------------------------------------


def test_tolerance_cell():
    assert report._tolerance_cell(_run(), {}) == "0.6°"
    assert report._tolerance_cell(_drone(), {}) == "0.05"
    assert report._tolerance_cell(_drone(tolerance=0.012345), {}) == "0.0123"
    assert report._tolerance_cell(_run(tolerance=None), {"tolerance": 0.1}) == "—"  # the run's, even None
    assert report._tolerance_cell(None, {"tolerance": TOL, "angular": [True]}) == "0.6°"
    assert report._tolerance_cell(None, {"tolerance": 0.05, "angular": [False]}) == "0.05"
    assert report._tolerance_cell(None, {"tolerance": 0.05}) == "0.05"
    assert report._tolerance_cell(None, {"angular": [True]}) == "—"
    # the job's angular flags first, the run's where the job has none
    assert report._tolerance_cell(_run(), {"angular": [False]}) == "0.0105"
    assert report._tolerance_cell(_run(), {"angular": []}) == "0.6°"
    # degrees only when every output is an angle
    mixed = _run(outputs=("x", "yaw"), angular=(False, True), peaks=[(1.0, 2.0)], inputs=[1.0], tolerance=0.5)
    assert report._tolerance_cell(mixed, {}) == "0.5"


# --- the thesis tables --------------------------------------------------------------------

HEADER_TAIL = [
    "converged at",
    "tolerance",
    "max \\|e\\| trial 1",
    "max \\|e\\| last",
    "RMS e last",
    "max \\|u\\| last",
    "iterations",
    "expect",
    "status",
]


def test_table_rows_thesis_columns_in_first_seen_order_then_ours():
    pd = _entry(
        _run(), thesis={"simulation_iterations": 10, "bound_deg": 0.6}, expect={"converged_within": 10}
    )
    ad = _entry(
        _run((5.0, 0.2), (3.0, 2.5), controller="adaptive", law="adaptive"),
        thesis={"experiment_iterations": 8, "bound_deg": 1.0},
        expect={"converged_within": 2},
    )
    header, rows = report.table_rows(
        [(pd, _run()), (ad, _run((5.0, 0.2), (3.0, 2.5), controller="adaptive"))]
    )
    assert header == [
        "task",
        "controller",
        "thesis: simulation iterations",
        "thesis: bound deg",
        "thesis: experiment iterations",
        *HEADER_TAIL,
    ]
    assert rows == [
        [
            RIGID,
            "pd (pd)",
            "10",
            "0.6",
            "—",
            "3",
            "0.6°",
            "10°",
            "0.5°",
            "0.25°",
            "1.25",
            "3",
            "yes (≤ 10)",
            "complete",
        ],
        [
            RIGID,
            "adaptive (adaptive)",
            "—",
            "1",
            "8",
            "2",
            "0.6°",
            "5°",
            "0.2°",
            "0.1°",
            "2.5",
            "2",
            "yes (≤ 2)",
            "complete",
        ],
    ]


def test_table_rows_baseline_condition_several_channels_and_not_converged():
    drone = _drone(tolerance=0.02)  # z is not within it
    entry = _entry(drone, baseline=True, condition="wind")
    header, rows = report.table_rows([(entry, drone)])
    assert header == ["task", "controller", *HEADER_TAIL]
    assert rows == [
        [
            "qdrone/xyz [wind]",
            "ilc (quadrotor_ilc, baseline)",
            "not converged",
            "0.02",
            "x 0.2 m, z 0.1 m",
            "x 0.012 m, z 0.03 m",
            "x 0.006 m, z 0.015 m",
            "2, 2.5",
            "2",
            "—",
            "complete",
        ]
    ]


def test_table_rows_of_jobs_without_trials_and_their_messages():
    long = "x" * 200
    failed = _entry(None, controller="p", status="failed", message="ValueError: a | b")
    cut = _entry(None, controller="q", status="failed", message=long)
    quiet = _entry(None, controller="r", status="incomplete")
    empty_run = _run((), (), controller="s", status="interrupted")
    empty = _entry(empty_run, message="stopped")
    done = _entry(_run(controller="t"), message="a note nobody needs")
    _, rows = report.table_rows(
        [(failed, None), (cut, None), (quiet, None), (empty, empty_run), (done, _run(controller="t"))]
    )
    no_run = ["—", "0.6°", "—", "—", "—", "—", "0", "—"]
    assert rows == [
        [RIGID, "p (pd)", *no_run, "failed: ValueError: a \\| b"],
        [RIGID, "q (pd)", *no_run, "failed: " + "x" * 158],
        [RIGID, "r (pd)", *no_run, "incomplete"],
        [RIGID, "s (pd)", *no_run, "interrupted: stopped"],
        [RIGID, "t (pd)", "3", "0.6°", "10°", "0.5°", "0.25°", "1.25", "3", "—", "complete"],
    ]


def test_table_rows_of_a_job_without_law():
    entry = _entry(None)
    del entry["law"]
    assert report.table_rows([(entry, None)])[1][0][1] == "pd ()"


# --- the header ---------------------------------------------------------------------------

SUMMARY = {
    "run_id": "20260102-030405",
    "kind": "bench",
    "created": "2026-01-02T03:04:05",
    "finished": "2026-01-02T03:05:00",
    "wall_time_s": 54.94,
    "host": {"cpus": 2},
    "workers": 2,
    "counts": {"failed": 1, "complete": 3},
    "jobs": [{}] * 4,
    "options": {"iterations": 3, "figures": False, "tasks": [], "sets": {}, "quick": None, "resume": True},
    "versions": {"python": "3.11.9", "mujoco": "4.0.1"},
    "provenance": {
        "ilc_mj": {"version": "0.9", "revision": "0123456789abcdef0123", "dirty": True},
        "platform": "Linux-x86_64",
    },
}

INTRO = (
    "Thesis columns come from each controller's `[thesis]` table in its task file; ours are "
    "measured on the full nonlinear MuJoCo model. max \\|e\\| is per output channel (° for "
    "angles, m otherwise); *converged at* is the first trial whose max \\|e\\| is within the "
    "tolerance and stays so (`docs/conventions.md` §6); *expect* checks the task file's "
    "`[expect]` (converged within N iterations)."
)


def test_header_of_a_finished_bench(tmp_path):
    assert report._header(SUMMARY, tmp_path) == [
        "# ilc_mj benchmark — 20260102-030405",
        "",
        "- jobs: 4 (3 complete, 1 failed)",
        "- started 2026-01-02T03:04:05, finished 2026-01-02T03:05:00, wall time 54.9 s "
        "on 2 cores (2 workers)",
        "- options: iterations = 3, resume = True",
        "- python 3.11.9, mujoco 4.0.1",
        "- ilc_mj 0.9, revision 0123456789ab with local changes, on Linux-x86_64",
        "",
        INTRO,
    ]


def test_header_of_an_interrupted_compare_with_little_known(tmp_path):
    summary = {
        "kind": "compare",
        "created": "2026-01-02",
        "jobs": [],
        "provenance": {"ilc_mj": {"revision": None, "dirty": False}},
    }
    (tmp_path / "recording.rrd").write_bytes(b"")
    assert report._header(summary, tmp_path) == [
        f"# ilc_mj compare — {tmp_path.name}",
        "",
        "- jobs: 0 ()",
        "- started 2026-01-02, **not finished** (interrupted) on ? cores (? workers)",
        "- ilc_mj ?, no git revision",
        "",
        INTRO,
        "",
        "Rerun recording: `recording.rrd` (open with `rerun recording.rrd`).",
    ]


def test_header_of_a_sweep_and_of_a_summary_without_dates(tmp_path):
    summary = {
        "kind": "sweep",
        "jobs": [{}],
        "counts": {"complete": 1},
        "host": {},
        "wall_time_s": 0.0,
        "options": {"dry": False},
        "provenance": {"platform": "Linux"},
    }
    (tmp_path / "recording.rrd").mkdir()  # a directory is not a recording
    assert report._header(summary, tmp_path) == [
        f"# ilc_mj sweep — {tmp_path.name}",
        "",
        "- jobs: 1 (1 complete)",
        "- started ?, **not finished** (interrupted) on ? cores (? workers)",
        "- options: ",
        "",
        "*converged at* is the first trial whose max \\|e\\| is within the tolerance and stays so "
        "(`docs/conventions.md` §6).",
    ]


# --- a bench's report ---------------------------------------------------------------------


def _bench(tmp_path: Path) -> Path:
    """Table 3.2 (pd, a baseline), Other runs (p, not converged; a failed job), pd under
    the noise set and a job that did not finish under it."""
    pd = _run()
    off = _run((20.0, 15.0, 12.0), (1.0, 1.0, 1.0), controller="adaptive_off", law="adaptive")
    p = _run((10.0, 12.0, 14.0), (0.5, 0.5, 0.5), controller="p", law="p")
    noisy = _run((10.0, 2.0, 0.8), (2.5, 2.5, 2.5))
    thesis = {"simulation_iterations": 10}
    items = [
        (_entry(pd, table="Table 3.2", thesis=thesis, expect={"converged_within": 10}), pd),
        (_entry(off, table="Table 3.2", baseline=True), off),
        (_entry(p), p),
        (_entry(None, controller="adaptive", table="Table 3.2", message="ValueError: x"), None),
        (_entry(noisy, condition="noise"), noisy),
        (_entry(None, controller="qpd", condition="noise", status="incomplete"), None),
    ]
    return _results(tmp_path / "bench", items, finished="2026-01-02T03:05:00", wall_time_s=12.0, workers=1)


TABLE_3_2 = [
    "## Table 3.2",
    "",
    "| task | controller | thesis: simulation iterations | " + " | ".join(HEADER_TAIL) + " |",
    "|---|---|---|---|---|---|---|---|---|---|---|---|",
    f"| {RIGID} | pd (pd) | 10 | 3 | 0.6° | 10° | 0.5° | 0.25° | 1.25 | 3 | yes (≤ 10) | complete |",
    f"| {RIGID} | adaptive_off (adaptive, baseline) | — | not converged | 0.6° | 20° | 12° | 6° | 1 | 3 "
    "| — | complete |",
    f"| {RIGID} | adaptive (pd) | — | — | 0.6° | — | — | — | — | 0 | — | failed: ValueError: x |",
]
OTHER_RUNS = [
    "## Other runs",
    "",
    "| task | controller | " + " | ".join(HEADER_TAIL) + " |",
    "|---|---|---|---|---|---|---|---|---|---|---|",
    f"| {RIGID} | p (p) | not converged | 0.6° | 10° | 14° | 7° | 0.5 | 3 | — | complete |",
]


def _section(text: str, title: str) -> list[str]:
    """Returns the lines of the section ``title`` up to the next section of its level."""
    lines = text.splitlines()
    start = lines.index(title)
    level = title.split(" ")[0] + " "
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith(level)), len(lines))
    return lines[start:end]


def test_bench_report_tables_robustness_and_what_did_not_finish(tmp_path):
    directory = _bench(tmp_path)
    path = report.build(directory, figures=False)
    assert path == directory / "report.md"
    text = path.read_text()
    resume = f"Run `ilc-mj bench --resume {directory}` to finish them."
    assert text.endswith("|\n" + "\n".join([*NOT_FINISHED, resume]) + "\n")
    lines = text.splitlines()
    assert lines[:6] == [
        "# ilc_mj benchmark — r1",
        "",
        "- jobs: 6 (4 complete, 1 failed, 1 incomplete)",
        "- started 2026-01-02T03:04:05, finished 2026-01-02T03:05:00, wall time 12.0 s "
        "on ? cores (1 workers)",
        "",
        INTRO,
    ]
    assert _section(text, "## Table 3.2") == TABLE_3_2 + [""]
    assert _section(text, "## Other runs") == OTHER_RUNS + [""]
    heads = [line for line in lines if line.startswith("## ")]
    assert heads == ["## Table 3.2", "## Other runs", "## Robustness", "## Not finished"]
    # the condition runs are the Robustness matrix's only, beside the same run as it is
    robust = _section(text, "## Robustness")
    group = [
        (e, r)
        for e, r in _saved(directory)
        if (e["task"], e["controller"]) == (RIGID, "pd") or e.get("condition")
    ]
    matrix = mx.build(group, "Robustness")
    assert robust == ["## Robustness", ""] + mx.explanation(matrix) + mx.markdown(matrix, {}, level=3) + [""]
    assert "### converged at" in robust and f"| {RIGID} [noise] | no | incomplete |" in robust
    assert (directory / mx.MATRIX_MD).is_file() and (directory / mx.MATRIX_JSON).is_file()
    assert not (directory / report.FIGURES).exists()
    assert json.loads((directory / mx.MATRIX_JSON).read_text())["title"] == "Robustness"


def test_bench_report_robustness_heat_maps_and_a_figure_per_task_under_its_condition_set(tmp_path, drawn):
    directory = _bench(tmp_path)
    text = report.build(directory).read_text()
    robust = _section(text, "## Robustness")
    images = [line for line in robust if line.startswith("![")]
    figure = f"![{RIGID} [noise] comparison](figures/robustness__srv02_rigid_sine_noise_comparison.png)"
    assert images == [f"![{m.title}](matrix/{m.key}.png)" for m in mx.METRICS] + [figure]
    assert [c[1] for c in drawn if c[0] == "heatmap"] == [f"{m.key}.png" for m in mx.METRICS]
    assert all(drawn.args[f"{m.key}.png"][0]["title"] == "Robustness" for m in mx.METRICS)
    # below the matrix: the finished runs under the set, together (the plain runs: their tables')
    how_to = _how_to(directory)
    assert robust[-7:] == ["", "### Each task under its condition set", "", figure, "", how_to, ""]
    (runs,) = drawn.args["robustness__srv02_rigid_sine_noise_comparison.png"]
    assert [(r.controller, r.max_error[-1, 0]) for r in runs] == [("pd", 0.8 * DEG)]
    title = drawn.kwargs["robustness__srv02_rigid_sine_noise_comparison.png"]["title"]
    assert title == f"{RIGID} [noise]: max |e| per iteration, last trial's |e(t)|"


def _saved(directory: Path):
    summary = layout.read_summary(directory)
    loaded = {e["stem"]: run for e, run, _ in layout.finished_runs(directory, summary)}
    return [(e, loaded.get(e["stem"])) for e in summary["jobs"]]


NOT_FINISHED = [
    "",
    "## Not finished",
    "",
    f"- {RIGID} · adaptive: failed — ValueError: x",
    f"- {RIGID} [noise] · qpd: incomplete",
    "",
]


def _how_to(directory: Path, which: str = "these runs") -> str:
    """The report's line saying how to draw the per-run figures it lacks."""
    return (
        "Per-run figures (tracking, error and input at trials 1, 2 and last; recorded signals) "
        f"are not drawn for {which}: `ilc-mj report {directory} --run-figures` draws them "
        "(`--run TASK/CONTROLLER` for one)."
    )


def _per_run_pngs(directory: Path, stem: str, kinds=("tracking", "error", "input")) -> None:
    (directory / "figures").mkdir(exist_ok=True)
    for kind in kinds:
        (directory / "figures" / f"{stem}_{kind}.png").write_bytes(b"")


def test_bench_report_one_figure_per_task_of_a_table_and_the_per_run_figures_there(tmp_path, drawn):
    drone = _drone()
    pd, p = _run(signals={"s": np.zeros((3, N, 1))}), _run(controller="p", law="p")
    minjerk = _run(task="srv02_rigid/minjerk", controller="p", law="p")
    items = [
        (_entry(pd, table="Table 3.2"), pd),
        (_entry(p, table="Table 3.2"), p),
        (_entry(None, controller="q"), None),  # a job without a run first: the others still get theirs
        (_entry(drone), drone),
        (_entry(minjerk), minjerk),
    ]
    directory = _results(tmp_path / "b", items)
    # pd's own figures are all there, p's only in part: p is not linked, and counted as missing
    _per_run_pngs(directory, "srv02_rigid_sine__pd", ("tracking", "error", "input", "signal_s"))
    _per_run_pngs(directory, "srv02_rigid_sine__p", ("tracking", "error"))
    text = report.build(directory).read_text()
    fig = "figures/srv02_rigid_sine__pd"
    assert _section(text, "## Table 3.2")[6:] == [
        "",
        "![srv02_rigid/sine comparison](figures/table_3_2__srv02_rigid_sine_comparison.png)",
        "",
        f"**{RIGID} · pd**: [tracking]({fig}_tracking.png), [error]({fig}_error.png), "
        f"[input]({fig}_input.png), [signal s]({fig}_signal_s.png)",
        "",
        _how_to(directory, "1 of these 2 runs"),
        "",
    ]
    # one figure per task, never one for several tasks; one line says how to draw the rest
    assert _section(text, "## Other runs")[7:] == [
        "",
        "![qdrone/xyz comparison](figures/other_runs__qdrone_xyz_comparison.png)",
        "",
        "![srv02_rigid/minjerk comparison](figures/other_runs__srv02_rigid_minjerk_comparison.png)",
        "",
        _how_to(directory),
        "",
    ]
    assert "tracking](" not in "\n".join(_section(text, "## Other runs"))
    assert drawn == [
        (
            "plot_comparison",
            "table_3_2__srv02_rigid_sine_comparison.png",
            f"{RIGID}: max |e| per iteration, last trial's |e(t)|",
        ),
        (
            "plot_comparison",
            "other_runs__qdrone_xyz_comparison.png",
            "qdrone/xyz: max |e| per iteration, last trial's |e(t)|",
        ),
        (
            "plot_comparison",
            "other_runs__srv02_rigid_minjerk_comparison.png",
            "srv02_rigid/minjerk: max |e| per iteration, last trial's |e(t)|",
        ),
    ]
    for name, controllers in [
        ("table_3_2__srv02_rigid_sine_comparison.png", ["pd", "p"]),
        ("other_runs__qdrone_xyz_comparison.png", ["ilc"]),
        ("other_runs__srv02_rigid_minjerk_comparison.png", ["p"]),
    ]:
        assert [r.controller for r in drawn.args[name][0]] == controllers, name
    assert drawn.args["other_runs__qdrone_xyz_comparison.png"][0][0].outputs == ("x", "z")
    # every link of the report names a file that is there
    links = [part.split(")")[0] for part in text.split("](")[1:]]
    assert len(links) == 7 and all((directory / link).is_file() for link in links)


def test_per_run_figures_are_drawn_when_missing_of_every_run_or_of_the_runs_named(tmp_path, drawn):
    pd, p = _run(signals={"s": np.zeros((3, N, 1))}), _run(controller="p")
    empty = _run((), (), controller="e")
    items = [(_entry(pd), pd), (_entry(p), p), (_entry(empty), empty)]
    directory = _results(tmp_path / "b", items)
    fig_dir = directory / report.FIGURES

    def drawn_runs(run_figures, figures=True):
        drawn.clear()
        text = report.build(directory, figures=figures, run_figures=run_figures).read_text()
        return [stem for name, stem, _ in drawn if name == "run_figures"], text

    assert drawn_runs(False)[0] == []  # the default: none
    assert report.build.__kwdefaults__["run_figures"] is False
    assert drawn_runs(True, figures=False)[0] == []  # no figures at all
    stems, text = drawn_runs(["srv02_rigid_sine__p"])
    assert stems == ["srv02_rigid_sine__p"]
    assert "**srv02_rigid/sine · p**: [tracking](figures/srv02_rigid_sine__p_tracking.png)" in text
    assert _how_to(directory, "1 of these 2 runs") in text  # pd's still missing; e has no trials
    assert drawn_runs(True)[0] == ["srv02_rigid_sine__pd"]  # p's are there: only the missing
    assert drawn_runs(True)[0] == []
    (fig_dir / "srv02_rigid_sine__pd_signal_s.png").unlink()
    stems, text = drawn_runs(True)
    assert stems == ["srv02_rigid_sine__pd"] and "Per-run figures (" not in text
    assert report.draw_run_figures([(_entry(empty), empty)], fig_dir) == []


def test_a_task_figure_per_task_in_order_of_appearance_whatever_the_number_of_runs(tmp_path, drawn):
    tasks = [RIGID, "srv02_rigid/minjerk"]
    group = []
    for k in range(9):
        run = _run(task=tasks[k % 2], controller=f"c{k}")
        group.append((_entry(run), run))
    lines = report._group_figures("Table 9.9", group, tmp_path, tmp_path / "figures")
    assert [line for line in lines if line.startswith("![")] == [
        f"![{RIGID} comparison](figures/table_9_9__srv02_rigid_sine_comparison.png)",
        "![srv02_rigid/minjerk comparison](figures/table_9_9__srv02_rigid_minjerk_comparison.png)",
    ]
    assert lines[-2:] == ["", _how_to(tmp_path)]
    by_file = {name: [r.controller for r in drawn.args[name][0]] for _, name, _ in drawn}
    assert by_file == {
        "table_9_9__srv02_rigid_sine_comparison.png": ["c0", "c2", "c4", "c6", "c8"],
        "table_9_9__srv02_rigid_minjerk_comparison.png": ["c1", "c3", "c5", "c7"],
    }


def test_a_table_without_trials_has_no_figures(tmp_path, drawn):
    empty = _run((), ())
    group = [(_entry(None), None), (_entry(empty), empty)]
    assert report._group_figures("T", group, tmp_path, tmp_path / "figures") == []
    assert report.row_figures(group, tmp_path, tmp_path / "figures", "R", conditions_only=False) == []
    assert drawn == []


def test_run_links_name_each_run_with_its_condition_and_say_once_how_to_draw_the_rest(tmp_path):
    pd, noisy, p = _run(), _run(), _run(controller="p")
    items = [(_entry(pd), pd), (_entry(noisy, condition="noise"), noisy), (_entry(p), p)]
    _per_run_pngs(tmp_path, "srv02_rigid_sine__pd@noise")
    assert report.run_links(items, tmp_path, tmp_path / "figures") == [
        "",
        f"**{RIGID} [noise] · pd**: [tracking](figures/srv02_rigid_sine__pd@noise_tracking.png), "
        "[error](figures/srv02_rigid_sine__pd@noise_error.png), "
        "[input](figures/srv02_rigid_sine__pd@noise_input.png)",
        "",
        _how_to(tmp_path, "2 of these 3 runs"),
    ]
    _per_run_pngs(tmp_path, "srv02_rigid_sine__pd")
    _per_run_pngs(tmp_path, "srv02_rigid_sine__p")
    lines = report.run_links(items, tmp_path, tmp_path / "figures")
    assert len(lines) == 6 and not any(line.startswith("Per-run") for line in lines)
    assert report.run_links([], tmp_path, tmp_path / "figures") == []


# --- the flexible arm (thesis §3.4.2) -------------------------------------------------------

FLEX = report.FLEX_TASK


def _flex(controller, peaks, s=None, tip=None):
    """A flexible-arm run; ``s`` and ``tip`` (m): per trial, the signal's constant value."""
    signals = {}
    if s is not None:
        signals["s"] = np.repeat(np.reshape(s, (-1, 1, 1)), N, axis=1) * np.ones((1, N, 1))
    if tip is not None:
        signals[TIP_SIGNAL] = np.repeat(np.reshape(tip, (-1, 1, 1)), N, axis=1)
        signals[TIP_SIGNAL][:, 1] *= -1  # |p| counts
    return _run(peaks, [1.0] * len(peaks), task=FLEX, controller=controller, law="adaptive", signals=signals)


def test_flexible_arm_section_rows_ratios_and_thesis_figures(tmp_path, drawn):
    # three trials, so that the last one is not the second; 4-digit values shown with 3
    with_inv = _flex("adaptive_dz", (8.0, 2.0, 1.4), s=(2.0, 1.0, 0.7), tip=(0.0041234, 0.003, 0.0021234))
    without = _flex("adaptive_nodz", (8.0, 5.0, 4.0))
    other = _run(controller="pd")  # another task of the same table: not in the block
    items = [(_entry(r, table="Figs 3.19–3.23"), r) for r in (with_inv, without, other)]
    directory = _results(tmp_path / "flex", items)
    text = report.build(directory).read_text()
    assert text.startswith("# ilc_mj benchmark — r1\n") and "\n## Figs 3.19–3.23\n" in text
    block = _section(text, f"### {FLEX}: dead-zone inverse, tip deflection, thesis Figs 3.19–3.23")
    # the block, then the table's own figures (one per task in it)
    assert block[-6:] == [
        "",
        "![srv02_flex/sine comparison](figures/figs_3_19_3_23__srv02_flex_sine_comparison.png)",
        "",
        f"![{RIGID} comparison](figures/figs_3_19_3_23__srv02_rigid_sine_comparison.png)",
        "",
        _how_to(directory),
    ]
    assert block[:-6] == [
        f"### {FLEX}: dead-zone inverse, tip deflection, thesis Figs 3.19–3.23",
        "",
        "| controller | K | RMS e trial 1 → K | RMS s [rad/s] trial 1 → K | max \\|p\\| [mm] run / trial K |",
        "|---|---|---|---|---|",
        "| adaptive_dz (adaptive) | 3 | 4° → 0.7° | 2 → 0.7 (×2.86) | 4.12 / 2.12 |",
        "| adaptive_nodz (adaptive) | 3 | 4° → 2° | — | — |",
        "",
        "- RMS s, trial 1 / trial 3 (adaptive_dz): ×2.86",
        "- RMS e at the last trial, without / with the inverse "
        "(adaptive_nodz, trial 3 / adaptive_dz, trial 3): ×2.86",
        "",
        "*Fig 3.19*: sliding variable s, with the smooth dead-zone inverse (adaptive_dz, trials 1 and 3)",
        "",
        "![Fig 3.19](figures/fig_3_19.png)",
        "",
        "*Fig 3.20*: θ_d and θ, with the inverse (adaptive_dz, trials 1 and 3)",
        "",
        "![Fig 3.20](figures/fig_3_20.png)",
        "",
        "*Fig 3.21*: tracking error e, with the inverse (adaptive_dz, trials 1 and 3)",
        "",
        "![Fig 3.21](figures/fig_3_21.png)",
        "",
        "*Fig 3.22*: θ_d and θ, without the inverse (adaptive_nodz, trials 1 and 3)",
        "",
        "![Fig 3.22](figures/fig_3_22.png)",
        "",
        "*Fig 3.23*: tracking error e, without the inverse (adaptive_nodz, trials 1 and 3)",
        "",
        "![Fig 3.23](figures/fig_3_23.png)",
        "",
        "*Tip deflection*: max \\|p\\| per iteration, every variant",
        "",
        f"![{FLEX} tip deflection](figures/srv02_flex_sine_tip_deflection.png)",
    ]
    flex_calls = [c for c in drawn if c[0] != "plot_comparison"]
    caption = {f.number: f.caption for f in report.FLEX_FIGURES}
    assert flex_calls == [
        (
            "plot_signal",
            "fig_3_19.png",
            f"Fig 3.19 (thesis): {caption['3.19']} — adaptive_dz, trials 1 and 3",
        ),
        (
            "plot_tracking",
            "fig_3_20.png",
            f"Fig 3.20 (thesis): {caption['3.20']} — adaptive_dz, trials 1 and 3",
        ),
        ("plot_error", "fig_3_21.png", f"Fig 3.21 (thesis): {caption['3.21']} — adaptive_dz, trials 1 and 3"),
        (
            "plot_tracking",
            "fig_3_22.png",
            f"Fig 3.22 (thesis): {caption['3.22']} — adaptive_nodz, trials 1 and 3",
        ),
        (
            "plot_error",
            "fig_3_23.png",
            f"Fig 3.23 (thesis): {caption['3.23']} — adaptive_nodz, trials 1 and 3",
        ),
        (
            "plot_signal_peaks",
            "srv02_flex_sine_tip_deflection.png",
            f"{FLEX}: tip deflection, max |p| per iteration",
        ),
    ]
    assert drawn.args["fig_3_19.png"][0].controller == "adaptive_dz"
    assert drawn.args["fig_3_19.png"][1:] == ("s", (1, -1))
    for name, controller in [
        ("fig_3_20.png", "adaptive_dz"),
        ("fig_3_21.png", "adaptive_dz"),
        ("fig_3_22.png", "adaptive_nodz"),
        ("fig_3_23.png", "adaptive_nodz"),
    ]:
        run, trials = drawn.args[name]
        assert (run.controller, trials) == (controller, (1, -1)), name
    assert drawn.kwargs["srv02_flex_sine_tip_deflection.png"]["scale"] == 1e3
    assert drawn.kwargs["srv02_flex_sine_tip_deflection.png"]["unit"] == "mm"
    runs, signal = drawn.args["srv02_flex_sine_tip_deflection.png"]
    assert [r.controller for r in runs] == ["adaptive_dz", "adaptive_nodz"] and signal == TIP_SIGNAL


def test_flexible_arm_without_figures_and_without_what_a_ratio_needs(tmp_path):
    with_inv = _flex("adaptive_dz", (8.0, 1.0), s=(2.0, 0.0))  # s at 0: no ratio
    lines = report.flexible_arm([with_inv], tmp_path, None)
    assert lines == [
        "",
        f"### {FLEX}: dead-zone inverse, tip deflection, thesis Figs 3.19–3.23",
        "",
        "| controller | K | RMS e trial 1 → K | RMS s [rad/s] trial 1 → K | max \\|p\\| [mm] run / trial K |",
        "|---|---|---|---|---|",
        "| adaptive_dz (adaptive) | 2 | 4° → 0.5° | 2 → 0 | — |",
    ]
    exact = _flex("adaptive_dz", (8.0, 1.0, 0.0), s=(2.0, 1.0, 0.5))  # no error left: no e ratio
    without = _flex("adaptive_nodz", (8.0, 3.0, 3.0))
    assert report.flexible_arm([exact, without], tmp_path, None)[-2:] == [
        "",
        "- RMS s, trial 1 / trial 3 (adaptive_dz): ×4",
    ]
    still = _flex("adaptive_dz", (8.0, 1.0, 0.5), s=(2.0, 0.5, 0.0))  # s at 0 in the last trial only
    assert (
        report.flexible_arm([still], tmp_path, None)[-1]
        == "| adaptive_dz (adaptive) | 3 | 4° → 0.25° | 2 → 0 | — |"
    )
    only_without = report.flexible_arm([without], tmp_path, None)
    assert only_without[-1] == "| adaptive_nodz (adaptive) | 3 | 4° → 1.5° | — | — |"


def test_flexible_arm_figures_skip_a_missing_run_or_signal(tmp_path, drawn):
    without = _flex("adaptive_nodz", (8.0, 3.0), tip=(0.001, 0.003))
    with_inv = _flex("adaptive_dz", (8.0, 1.0))  # no s recorded: no Fig 3.19
    lines = report.flexible_arm([without, with_inv], tmp_path, tmp_path / "figures")
    assert [c[1] for c in drawn] == [
        "fig_3_20.png",
        "fig_3_21.png",
        "fig_3_22.png",
        "fig_3_23.png",
        "srv02_flex_sine_tip_deflection.png",
    ]
    assert "| adaptive_nodz (adaptive) | 2 | 4° → 1.5° | — | 3 / 3 |" in lines
    drawn.clear()
    report.flexible_arm([_flex("pd", (1.0,))], tmp_path, tmp_path / "figures")
    assert drawn == []  # neither variant, no tip deflection


def test_rms_signal_is_none_for_a_missing_signal_or_one_of_other_trials():
    run = _flex("adaptive_dz", (8.0, 1.0), s=(3.0, 4.0))
    np.testing.assert_allclose(report._rms_signal(run, "s"), [3.0, 4.0])
    run.signals["s"] = np.concatenate([np.full((2, N, 1), 1.0), np.full((2, N, 1), 7.0)], axis=2)
    np.testing.assert_allclose(report._rms_signal(run, "s"), [5.0, 5.0])  # over time and channels
    assert report._rms_signal(run, "p") is None
    run.signals["s"] = run.signals["s"][:1]
    assert report._rms_signal(run, "s") is None
    run.signals[TIP_SIGNAL] = np.ones((1, N, 1))
    assert report.flexible_arm_rows([run])[1][0][3:] == ["—", "—"]


# --- the literature's variants --------------------------------------------------------------

VARIANTS_HEADER = (
    "| controller | converged at | max \\|e\\| trial 1 → last | RMS e last | max \\|u\\| last | "
    "iterations + extra | monotone | wall [s] | factor (model) | "
    "first update: predicted / observed max \\|e\\| |"
)
VARIANTS_INTRO = (
    "The literature's ILC variants (`ilc_mj/control/policies/variants.py`), feed-forward from "
    "u₁ = 0, beside the thesis' laws on the same task. *iterations + extra*: learning trials and "
    "the extra (probe) experiments a law needs (the model-free gradient: one per update). "
    "*monotone*: max \\|e\\| never rose (else the first iteration where it did). *factor "
    "(model)*: ‖I − GL‖₂ of the law on the controller's model; *first update*: max \\|e\\| at "
    "iteration 2 as the model predicted it and as measured, with (predicted − observed)/observed."
)


def _predicted(*deg):
    """A predicted iteration-2 error (N, outputs) whose max |e| per output is ``deg``."""
    pred = np.zeros((N, len(deg)))
    pred[1] = np.asarray(deg) * DEG
    return pred


def test_variants_section_per_plant_and_task_beside_the_thesis_laws(tmp_path, drawn):
    gradient = _run(
        (10.0, 2.0, 3.0, 0.5),
        (1.0, 2.0, 3.0, 4.0),
        controller="model_free",
        law="model_free",
        trial_kinds=("learn", "probe", "learn", "probe", "learn", "learn"),
        wall_time=12.3456,
        theory={"factor": 0.912345678, "predicted_error": _predicted(2.5)},
    )
    lifted = _run((10.0, 0.5, 0.5), controller="norm_optimal", law="norm_optimal", theory={"factor": 1})
    minjerk = _run(
        (1.0, 0.7), (1.0, 2.3456), task="srv02_rigid/minjerk", controller="inversion", law="inversion"
    )
    drone = _drone(controller="gradient", law="gradient")
    pd = _run()
    noisy = _run(controller="pd")
    items = [
        (_entry(gradient, table="Variants"), gradient),
        (_entry(lifted, table="Variants"), lifted),
        (_entry(None, controller="qpd", law="qpd", table="Variants", status="failed"), None),
        (_entry(minjerk, table="Variants"), minjerk),
        (_entry(drone, table="Variants"), drone),
        (_entry(pd, table="Table 3.2"), pd),
        (_entry(None, controller="adaptive", law="adaptive", table="Table 3.2"), None),
        (_entry(noisy, condition="noise"), noisy),
    ]
    directory = _results(tmp_path / "v", items)
    _per_run_pngs(directory, "srv02_rigid_sine__model_free")  # all of them: linked
    _per_run_pngs(directory, "srv02_rigid_sine__norm_optimal", ("error",))  # not all: not linked
    text = report.build(directory).read_text()
    section = _section(text, "## Variants")
    assert section == [
        "## Variants",
        "",
        VARIANTS_INTRO,
        "",
        "### qdrone",
        "",
        "#### qdrone/xyz",
        "",
        VARIANTS_HEADER,
        "|---|---|---|---|---|---|---|---|---|---|",
        "| gradient (gradient) | 2 | x 0.2 m, z 0.1 m → x 0.012 m, z 0.03 m | x 0.006 m, z 0.015 m | 2, 2.5 "
        "| 2 + 0 | yes | 0 | — | — |",
        "",
        "![qdrone/xyz variants convergence](figures/variants__qdrone_xyz_convergence.png)",
        "",
        "### srv02_rigid",
        "",
        "#### srv02_rigid/minjerk",
        "",
        VARIANTS_HEADER,
        "|---|---|---|---|---|---|---|---|---|---|",
        "| inversion (inversion) | not converged | 1° → 0.7° | 0.35° | 2.35 | 2 + 0 | yes | 0 | — | — |",
        "",
        "![srv02_rigid/minjerk variants convergence](figures/variants__srv02_rigid_minjerk_convergence.png)",
        "",
        f"#### {RIGID}",
        "",
        VARIANTS_HEADER,
        "|---|---|---|---|---|---|---|---|---|---|",
        "| model_free (model_free) | 4 | 10° → 0.5° | 0.25° | 4 | 4 + 2 | no (3) | 12.3 | 0.912346 "
        "| 2.5° / 2° (+0.25) |",
        "| norm_optimal (norm_optimal) | 2 | 10° → 0.5° | 0.25° | 1.25 | 3 + 0 | yes | 0 | — | — |",
        "| qpd (qpd) | — | — | — | — | — | — | — | — | failed |",
        "| pd (pd), thesis | 3 | 10° → 0.5° | 0.25° | 1.25 | 3 + 0 | yes | 0 | — | — |",
        "| adaptive (adaptive), thesis | — | — | — | — | — | — | — | — | failed |",
        "",
        f"![{RIGID} variants convergence](figures/variants__srv02_rigid_sine_convergence.png)",
        "",
        f"**{RIGID} · model_free**: [tracking](figures/srv02_rigid_sine__model_free_tracking.png), "
        "[error](figures/srv02_rigid_sine__model_free_error.png), "
        "[input](figures/srv02_rigid_sine__model_free_input.png)",
        "",
        _how_to(directory, "3 of these 4 runs"),  # once, at the end of the section
        "",
    ]
    convergence = [(c[1], c[2]) for c in drawn if c[1].startswith("variants__")]
    assert convergence == [
        ("variants__qdrone_xyz_convergence.png", "qdrone/xyz: the variants, max |e| per iteration"),
        (
            "variants__srv02_rigid_minjerk_convergence.png",
            "srv02_rigid/minjerk: the variants, max |e| per iteration",
        ),
        ("variants__srv02_rigid_sine_convergence.png", f"{RIGID}: the variants, max |e| per iteration"),
    ]
    rigid = drawn.kwargs["variants__srv02_rigid_sine_convergence.png"]
    assert rigid["labels"] == ["model_free (+2 probe trials)", "norm_optimal"]
    assert [r.controller for r in drawn.args["variants__srv02_rigid_sine_convergence.png"][0]] == [
        "model_free",
        "norm_optimal",
    ]
    assert [line for line in text.splitlines() if line.startswith("## ")] == [
        "## Table 3.2",
        "## Variants",
        "## Robustness",
        "## Not finished",
    ]


def test_variants_section_without_figures(tmp_path):
    run = _run((1.0, 0.1), (1.0, 1.0), controller="inversion", law="inversion")
    entry = _entry(run, table="Variants")
    lines = report.variants_section([(entry, run)], [entry], {entry["stem"]: (run, None)}, tmp_path, None)
    assert lines[:4] == ["", "## Variants", "", VARIANTS_INTRO]
    assert lines[-8:] == [
        "",
        "### srv02_rigid",
        "",
        f"#### {RIGID}",
        "",
        VARIANTS_HEADER,
        "|---|---|---|---|---|---|---|---|---|---|",
        "| inversion (inversion) | 2 | 1° → 0.1° | 0.05° | 1 | 2 + 0 | yes | 0 | — | — |",
    ]


def test_a_variant_without_trials_gets_no_figure(tmp_path, drawn):
    empty = _run((), (), controller="inversion", law="inversion", status="interrupted")
    entry = _entry(empty, table="Variants")
    del entry["law"]
    lines = report.variants_section([(entry, empty)], [entry], {}, tmp_path, tmp_path / "figures")
    assert lines[-1] == "| inversion () | — | — | — | — | — | — | — | — | interrupted |"
    assert drawn == []


@pytest.mark.parametrize(
    "peaks, cell",
    [((10.0, 2.0, 2.0), "yes"), ((10.0, 2.0, 3.0, 1.0), "no (3)"), ((1.0, 2.0), "no (2)"), ((1.0,), "yes")],
)
def test_monotone_cell(peaks, cell):
    assert report._monotone_cell(_run(peaks, [1.0] * len(peaks))) == cell


def test_monotone_cell_over_the_largest_channel():
    # x falls, z rises: the largest of the two, z from trial 2, rose
    assert report._monotone_cell(_drone(((0.5, 0.1), (0.1, 0.2), (0.05, 0.3)), [(1, 1)] * 3)) == "no (3)"
    assert report._monotone_cell(_drone(((0.5, 0.1), (0.1, 0.2), (0.05, 0.15)), [(1, 1)] * 3)) == "yes"


def test_first_update_cell():
    assert report._first_update_cell(_run()) == "—"
    assert report._first_update_cell(_run(theory={"factor": 0.5})) == "—"
    run = _run((10.0, 2.0), (1.0, 1.0), theory={"predicted_error": _predicted(1.5)})
    assert report._first_update_cell(run) == "1.5° / 2° (-0.25)"
    drone = _drone(theory={"predicted_error": _predicted(0.0, 0.0) + [[0.01, 0.0]] + np.zeros((N, 2))})
    drone.e[1] = 0.0
    drone.e[1, 0] = [0.02, 0.0]
    assert report._first_update_cell(drone) == "x 0.01 m, z 0 m / x 0.02 m, z 0 m (-0.5, —)"


# --- a compare's and a sweep's report -------------------------------------------------------

COMPARISON_HEADER = "| task | controller | " + " | ".join(HEADER_TAIL) + " |"


def test_compare_report_on_one_task_a_table_and_one_comparison_figure(tmp_path, drawn):
    pd, qpd = _run(), _run((10.0, 0.3), (1.0, 1.0), controller="qpd", law="qpd")
    items = [(_entry(pd), pd), (_entry(qpd), qpd), (_entry(None, controller="p", status="failed"), None)]
    directory = _results(tmp_path / "c", items, kind="compare")
    text = report.build(directory).read_text()
    assert text.splitlines()[0] == "# ilc_mj compare — r1"
    assert _section(text, "## Comparison") == [
        "## Comparison",
        "",
        COMPARISON_HEADER,
        "|---|---|---|---|---|---|---|---|---|---|---|",
        f"| {RIGID} | pd (pd) | 3 | 0.6° | 10° | 0.5° | 0.25° | 1.25 | 3 | — | complete |",
        f"| {RIGID} | qpd (qpd) | 2 | 0.6° | 10° | 0.3° | 0.15° | 1 | 2 | — | complete |",
        f"| {RIGID} | p (pd) | — | 0.6° | — | — | — | — | 0 | — | failed |",
        "",
        "![comparison](figures/comparison.png)",
        "",
        _how_to(directory),
        "",
    ]
    assert "## Matrix" not in text
    comparison = [c for c in drawn if c[0] == "plot_comparison"]
    assert comparison == [("plot_comparison", "comparison.png", None)]
    assert [r.controller for r in drawn.args["comparison.png"][0]] == ["pd", "qpd"]
    # the matrix's own files, always
    matrix = json.loads((directory / mx.MATRIX_JSON).read_text())
    assert matrix["title"] == "compare r1" and matrix["columns"] == ["pd", "qpd", "p"]
    assert sorted(c[1] for c in drawn if c[0] == "heatmap") == sorted(f"{m.key}.png" for m in mx.METRICS)
    assert text.endswith(f"Run `ilc-mj bench --resume {directory}` to finish them.\n")


def test_compare_report_over_conditions_has_the_matrix_and_a_figure_per_row(tmp_path, drawn):
    pd, noisy = _run(), _run((10.0, 2.0, 0.8), (2.5, 2.5, 2.5))
    items = [(_entry(pd), pd), (_entry(noisy, condition="noise"), noisy)]
    directory = _results(tmp_path / "c", items, kind="compare")
    del_id = json.loads((directory / layout.SUMMARY).read_text())
    del del_id["run_id"]
    (directory / layout.SUMMARY).write_text(json.dumps(del_id))
    text = report.build(directory, figures=False).read_text()
    assert _section(text, "## Comparison")[-2:] == [
        f"| {RIGID} [noise] | pd (pd) | not converged | 0.6° | 10° | 0.8° | 0.4° | 2.5 | 3 | — | complete |",
        "",
    ]
    group = [(e, r) for e, r in _saved(directory)]
    matrix = mx.build(group, "compare c")
    assert _section(text, "## Matrix") == ["## Matrix", ""] + mx.explanation(matrix) + mx.markdown(
        matrix, {}, level=3
    )
    assert json.loads((directory / mx.MATRIX_JSON).read_text())["title"] == "compare c"
    assert drawn == [] and "Not finished" not in text and "![" not in text
    assert "# ilc_mj compare — c\n\n" in text and INTRO + "\n\n## Comparison\n\n| task |" in text
    _per_run_pngs(directory, "srv02_rigid_sine__pd@noise")
    with_maps = _section(report.build(directory).read_text(), "## Matrix")
    rows = [
        f"![{RIGID} comparison](figures/compare__srv02_rigid_sine_comparison.png)",
        f"![{RIGID} [noise] comparison](figures/compare__srv02_rigid_sine_noise_comparison.png)",
    ]
    assert [line for line in with_maps if line.startswith("![")] == [
        f"![{m.title}](matrix/{m.key}.png)" for m in mx.METRICS
    ] + rows
    # a row per task and condition, the task as it is too; the runs under the set linked
    assert with_maps[-10:] == [
        "",
        "### Each task and condition",
        "",
        rows[0],
        "",
        rows[1],
        "",
        f"**{RIGID} [noise] · pd**: [tracking](figures/srv02_rigid_sine__pd@noise_tracking.png), "
        "[error](figures/srv02_rigid_sine__pd@noise_error.png), "
        "[input](figures/srv02_rigid_sine__pd@noise_input.png)",
        "",
        _how_to(directory, "1 of these 2 runs"),
    ]
    assert [c[1] for c in drawn if c[0] == "plot_comparison"] == [
        "compare__srv02_rigid_sine_comparison.png",
        "compare__srv02_rigid_sine_noise_comparison.png",
    ]
    assert [r.max_error[-1, 0] for r in drawn.args["compare__srv02_rigid_sine_noise_comparison.png"][0]] == [
        0.8 * DEG
    ]


def test_compare_report_without_trials_draws_no_comparison(tmp_path, drawn):
    empty = _run((), (), status="interrupted")
    directory = _results(tmp_path / "c", [(_entry(empty), empty)], kind="compare")
    text = report.build(directory).read_text()
    assert "![comparison]" not in text and not any(c[0] == "plot_comparison" for c in drawn)
    assert "## Not finished" in text and f"- {RIGID} · pd: interrupted" in text


def _sweep_summary():
    jobs = []
    for index, (gamma, status, conv, final) in enumerate(
        [
            (0.5, "complete", 3, 0.5),
            (1.0, "complete", None, 2.0),
            (2.0, "diverged", None, None),
            (4.0, "incomplete", None, None),
        ]
    ):
        jobs.append(
            {
                "task": RIGID,
                "controller": "pd",
                "stem": f"p{index}",
                "index": index,
                "status": status,
                "message": "",
                "gains": {"gamma": gamma},
                "converged_at": conv,
                "angular": [True],
                "tolerance": TOL,
                "final_max_abs_error": None if final is None else [final * DEG],
                "final_max_abs_error_display": None if final is None else [final],
            }
        )
    sweep = {"task": RIGID, "controller": "pd", "grid": [["gamma", [0.5, 1.0, 2.0, 4.0]]], "iterations": 3}
    return {"run_id": "s1", "kind": "sweep", "created": "2026-01-02", "sweep": sweep, "jobs": jobs}


def test_sweep_report_reads_its_summary_only_and_resumes_with_sweep(tmp_path, monkeypatch):
    directory = tmp_path / "s"
    summary = _sweep_summary()
    layout.write_summary(directory, summary, {e["stem"]: e for e in summary["jobs"]})
    drew = []
    monkeypatch.setattr(report.sw, "write_figures", lambda s, d: drew.append((s["sweep"], Path(d))))
    (directory / report.FIGURES).mkdir()
    (directory / report.FIGURES / "sweep_map.png").write_bytes(b"")  # drawn before: not linked
    text = report.build(directory, figures=False).read_text()
    summary = layout.read_summary(directory)
    expected = report._header(summary, directory) + report.sw.report_lines(summary, directory, False)
    expected += ["", "## Not finished", "", f"- {RIGID} · pd: incomplete", ""]
    expected += [f"Run `ilc-mj sweep --resume {directory}` to finish them."]
    assert text == "\n".join(expected) + "\n"
    assert "## Sweep" in text and "| 0 | 0.5 | complete | 3 | 0.5 |" in text
    assert drew == [] and "![sweep]" not in text
    text = report.build(directory).read_text()
    assert drew == [(summary["sweep"], directory)]
    assert "\n\n![sweep](figures/sweep_map.png)\n" in text


# --- what the first pass with the tests above left -------------------------------------------


def test_cells_with_4_significant_digits_show_3():
    run = _run((10.0, 0.5), (1.0, 2.3456), tolerance=1.2345 * DEG)
    entry = _entry(run)
    del entry["thesis"], entry["tolerance"]  # a job of an older bench: the run's tolerance
    header, rows = report.table_rows([(entry, run)])
    assert header == ["task", "controller", *HEADER_TAIL]
    assert rows[0][2:9] == ["2", "1.23°", "10°", "0.5°", "0.25°", "2.35", "2"]
    assert report._tolerance_cell(None, {"tolerance": 1.2345 * DEG, "angular": [True]}) == "1.23°"


def test_a_job_without_thesis_numbers_beside_one_with_them():
    with_thesis = _entry(_run(), thesis={"simulation_iterations": 10})
    without = _entry(_run(controller="p"))
    del without["thesis"]  # a summary written before jobs carried the key
    header, rows = report.table_rows([(with_thesis, _run()), (without, _run(controller="p"))])
    assert header[2] == "thesis: simulation iterations"
    assert [r[2] for r in rows] == ["10", "—"]


def test_a_summary_without_kind_is_a_bench_s(tmp_path):
    summary = {"jobs": [], "created": "x"}
    assert report._header(summary, tmp_path)[0] == f"# ilc_mj benchmark — {tmp_path.name}"
    assert report._header(summary, tmp_path)[-1] == INTRO


def test_bench_report_without_figures_draws_none_and_asks_for_them_as_told(tmp_path, drawn):
    variant = _run(controller="inversion", law="inversion")
    flex = _flex("adaptive_dz", (8.0, 1.0), s=(2.0, 1.0), tip=(0.004, 0.002))
    pd = _run()
    items = [
        (_entry(variant, table="Variants"), variant),
        (_entry(flex, table="Figs 3.19–3.23"), flex),
        (_entry(pd), pd),  # Other runs: after the Variants section
    ]
    directory = _results(tmp_path / "b", items)
    text = report.build(directory, figures=False).read_text()
    assert drawn == [] and "![" not in text and "*Fig" not in text
    heads = [line for line in text.splitlines() if line.startswith("## ")]
    assert heads == ["## Figs 3.19–3.23", "## Variants", "## Other runs"]
    # figures: no per-run ones by default, the missing ones of every run as told
    text = report.build(directory).read_text()
    assert [c for c in drawn if c[0] == "run_figures"] == []
    assert text.count("\n" + _how_to(directory) + "\n") == 3  # once in each section
    drawn.clear()
    text = report.build(directory, run_figures=True).read_text()
    assert [c[1] for c in drawn if c[0] == "run_figures"] == [
        "srv02_rigid_sine__inversion",  # in the summary's order, every section's runs
        "srv02_flex_sine__adaptive_dz",
        "srv02_rigid_sine__pd",
    ]
    assert "Per-run figures (" not in text and text.count("[tracking](figures/") == 3
    drawn.clear()
    for png in (directory / report.FIGURES).glob("*_tracking.png"):
        png.unlink()
    report.build(directory, run_figures=False)
    assert [c for c in drawn if c[0] == "run_figures"] == []


def test_report_order_tables_by_number_then_other_runs_then_condition_sets():
    entries = [
        {"stem": "v", "table": "Variants"},
        {"stem": "o", "table": None},
        {"stem": "r", "table": "Table 3.2", "condition": "noise"},
        {"stem": "t41", "table": "Table 4.1"},
        {"stem": "t32", "table": "Table 3.2"},
        {"stem": "t32b", "table": "Table 3.2"},
    ]
    ordered = sorted(entries, key=layout.report_order)  # stable within a table
    assert [e["stem"] for e in ordered] == ["t32", "t32b", "t41", "v", "o", "r"]
