"""report.md: thesis tables with our numbers beside them, rebuilt from saved results."""

import json
import shutil

import pytest

from ilc_mj.bench import report
from ilc_mj.bench.execute import execute, run_job
from ilc_mj.bench.plan import plan
from ilc_mj.cli import main
from ilc_mj.config import load_task


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    jobs = plan(["srv02_rigid/sine"], ["pd", "adaptive", "adaptive_off", "p"], 2, {"horizon_steps": 300})
    outcome = execute(jobs, out, workers=1)
    assert outcome.exit_code == 0, outcome.summary
    report.build(out)
    return out


def test_report_has_a_table_per_thesis_table_with_thesis_numbers(results):
    text = (results / "report.md").read_text()
    spec = load_task("srv02_rigid/sine")
    ran = ("pd", "adaptive", "adaptive_off", "p")  # the results fixture's controllers
    tables = {spec.controllers[c].table or report.OTHER for c in ran}
    for name in tables:
        assert f"## {name}" in text, name
    assert text.index("## Table 3.2") < text.index(f"## {report.OTHER}")
    header = next(line for line in text.splitlines() if line.startswith("| task |"))
    for key in spec.controllers["pd"].thesis:
        assert f"thesis: {key.replace('_', ' ')}" in header, key
    for col in ("converged at", "max \\|e\\| trial 1", "max \\|e\\| last", "expect"):
        assert col in header, col
    pd_row = next(line for line in text.splitlines() if "| pd (pd) |" in line)
    cells = [c.strip() for c in pd_row.strip("|").split("|")]
    thesis = spec.controllers["pd"].thesis
    assert str(thesis["simulation_iterations"]) in cells
    assert str(thesis["experiment_iterations"]) in cells
    assert "adaptive_off (adaptive, baseline)" in text


def test_report_numbers_are_ours_from_the_saved_runs(results):
    from ilc_mj.run.results import Run

    run = Run.load(results / "runs" / "srv02_rigid_sine__adaptive.json")
    text = (results / "report.md").read_text()
    row = next(line for line in text.splitlines() if "| adaptive (adaptive) |" in line)
    last = run.max_error[-1, 0] * 180 / 3.141592653589793
    assert f"{last:.4g}°" in row, row


def test_report_images_exist(results):
    text = (results / "report.md").read_text()
    links = [part.split(")")[0] for part in text.split("](")[1:]]
    assert links and all((results / link).is_file() for link in links), links
    # one figure per task of each table (the thesis' Table 3.2: pd, adaptive, its baseline)
    images = [line for line in text.splitlines() if line.startswith("![")]
    assert "![srv02_rigid/sine comparison](figures/table_3_2__srv02_rigid_sine_comparison.png)" in images
    assert not any("tracking" in link for link in links)  # per-run figures: on demand only
    assert "`ilc-mj report " + str(results) + " --run-figures` draws them" in text
    png = (results / "figures" / "table_3_2__srv02_rigid_sine_comparison.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) > 10_000


def _tables(text):
    return [line for line in text.splitlines() if line.startswith(("|", "## ", "!["))]


def test_report_command_rebuilds_report_and_figures(results, tmp_path, capsys):
    copy = tmp_path / "copy"
    shutil.copytree(results, copy)
    before = (copy / "report.md").read_text()
    shutil.rmtree(copy / "figures")
    (copy / "report.md").unlink()
    (copy / "recording.rrd").unlink(missing_ok=True)
    assert main(["report", str(copy), "--quiet"]) == 0
    after = (copy / "report.md").read_text()
    assert _tables(after) == _tables(before)
    assert "recording.rrd" in after
    figures = sorted(p.name for p in (copy / "figures").iterdir())
    assert figures == [f"{t}__srv02_rigid_sine_comparison.png" for t in ("other_runs", "table_3_2")]
    assert (copy / "recording.rrd").is_file()


def test_report_draws_per_run_figures_of_the_runs_named(results, tmp_path, capsys):
    copy = tmp_path / "copy"
    shutil.copytree(results, copy)
    assert main(["report", str(copy), "--run-figures", "--run", "srv02_rigid/sine/pd", "-q"]) == 0
    drawn = sorted(p.name for p in (copy / "figures").glob("*__*_*.png") if "comparison" not in p.name)
    assert drawn == [f"srv02_rigid_sine__pd_{k}.png" for k in ("error", "input", "tracking")]
    text = (copy / "report.md").read_text()
    assert "**srv02_rigid/sine · pd**: [tracking](figures/srv02_rigid_sine__pd_tracking.png), " in text
    assert "are not drawn for 2 of these 3 runs" in text  # Table 3.2's others
    links = [part.split(")")[0] for part in text.split("](")[1:]]
    assert all((copy / link).is_file() for link in links)
    # (--run-figures of every run: tests/test_report_mutants.py, without drawing)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--run-figures", "--run", "zz"], "--run: zz: no such run (runs: srv02_rigid/sine/pd, "),
        (["--run-figures", "--run", "srv02_rigid/sine/pdd"], "(closest: srv02_rigid/sine/pd, "),
        (["--run", "srv02_rigid/sine/pd"], "--run: give --run-figures"),
    ],
)
def test_report_run_names_a_run_of_the_directory(results, tmp_path, capsys, args, message):
    copy = tmp_path / "copy"
    shutil.copytree(results, copy)
    capsys.readouterr()
    assert main(["report", str(copy), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.strip().count("\n") == 0, err
    assert "srv02_rigid/sine/adaptive, srv02_rigid/sine/adaptive_off, srv02_rigid/sine/p)" in err or (
        "give" in message
    )
    assert not list((copy / "figures").glob("*_tracking.png"))


def test_a_job_redone_without_its_figures_leaves_none_of_the_old_run(tmp_path):
    (job,) = plan(["srv02_rigid/sine"], ["pd"], 2, {"horizon_steps": 100})
    run_job(job, tmp_path, figures=True)
    kinds = sorted(p.name for p in (tmp_path / "figures").iterdir())
    assert kinds == [f"srv02_rigid_sine__pd_{k}.png" for k in ("error", "input", "tracking")]
    (tmp_path / "figures" / "srv02_rigid_sine__p_tracking.png").write_bytes(b"")  # another run's
    run_job(job, tmp_path)
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == ["srv02_rigid_sine__p_tracking.png"]


def test_report_without_summary_is_exit_2(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no summary.json" in err and err.strip().count("\n") == 0


def test_report_lists_unfinished_jobs(results, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(results, copy)
    summary = json.loads((copy / "summary.json").read_text())
    summary["jobs"][-1].update(status="incomplete", message="stopped before it finished")
    (copy / "summary.json").write_text(json.dumps(summary))
    text = report.build(copy, figures=False).read_text()
    assert "## Not finished" in text and "srv02_rigid/sine · p: incomplete" in text
    assert f"ilc-mj bench --resume {copy}" in text


def test_tables_sort_by_thesis_number():
    names = ["Table 4.1", report.OTHER, "Figs 3.19–3.23", "Table 3.2"]
    assert sorted(names, key=report.table_key) == ["Table 3.2", "Figs 3.19–3.23", "Table 4.1", report.OTHER]
