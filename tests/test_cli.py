import json
import subprocess
import sys

import numpy as np
import pytest

from ilc_mj.cli import format_iteration_table, format_task_list, main
from ilc_mj.config import task_names


def test_list_prints_every_task_with_plant_horizon_and_thesis(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in task_names():
        assert name in out
    assert "Table 3.2" in out and "4000 × 0.002 s = 8 s" in out


def test_run_open_loop_prints_a_summary(capsys):
    assert main(["run", "srv02_rigid/sine", "--set", "horizon_steps=600"]) == 0
    out = capsys.readouterr().out
    assert "one open-loop trial, 600 steps" in out and "servo_angle" in out


def test_unknown_task_is_one_line_exit_2(capsys):
    assert main(["run", "qdrone/xz"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "unknown task 'qdrone/xz'" in err and "qdrone/x" in err


def test_unknown_task_from_the_console_has_no_traceback():
    proc = subprocess.run(
        [sys.executable, "-m", "ilc_mj", "run", "nope/task"], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and proc.stderr.strip().count("\n") == 0


def test_bad_set_value_is_one_line(capsys):
    assert main(["run", "srv02_rigid/sine", "-c", "pd", "--set", "gamma=-1"]) == 2
    err = capsys.readouterr().err
    assert "controllers.pd.gamma: must be > 0.0, got -1" in err


def test_unknown_controller(capsys):
    assert main(["run", "srv02_rigid/sine", "-c", "pdd"]) == 2
    assert "no controller 'pdd'" in capsys.readouterr().err


def test_run_controller_prints_table_and_saves(tmp_path, capsys):
    code = main(
        [
            "run",
            "srv02_rigid/sine",
            "--controller",
            "pd",
            "--iterations",
            "3",
            "--set",
            "horizon_steps=1000",
            "--out",
            str(tmp_path),
            "--quiet",
        ]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "max|e|" in out and "not converged" in out
    summary = json.loads((tmp_path / "srv02_rigid_sine__pd.json").read_text())
    assert summary["iterations"] == 3 and summary["status"] == "complete"
    assert (tmp_path / "srv02_rigid_sine__pd.npz").exists()


def _fake_run(outputs, angular, actuators, iterations=3):
    """A Run with known metrics, for the table formats (no simulation)."""
    from ilc_mj.run.results import Run

    n, rng = 50, np.random.default_rng(0)
    shape = (iterations, n, len(outputs))
    e = rng.normal(size=shape) * np.geomspace(1.0, 0.01, iterations)[:, None, None]
    return Run(
        task="t",
        controller="c",
        law="l",
        dt=0.01,
        outputs=tuple(outputs),
        actuators=tuple(actuators),
        angular=tuple(angular),
        tolerance=0.05,
        t=np.arange(n) * 0.01,
        y_d=np.zeros(shape),
        y=-e,
        e=e,
        u=rng.normal(size=(iterations, n, len(actuators))),
    )


@pytest.mark.parametrize("width", [80, 120])
@pytest.mark.parametrize(
    "channels",
    [
        (["servo_angle"], [True], ["servo_voltage"]),
        (["x", "y", "z", "yaw"], [False, False, False, True], ["rotor_1", "rotor_2", "rotor_3", "rotor_4"]),
    ],
)
def test_iteration_table_fits_the_width_and_names_every_column_with_its_unit(width, channels):
    outputs, angular, actuators = channels
    run = _fake_run(outputs, angular, actuators)
    text = format_iteration_table(run, width=width)
    lines = text.splitlines()
    assert max(map(len, lines)) <= width, text
    units = run.display_units()
    for o, u in zip(outputs, units, strict=True):
        assert f"{o} [{u}]" in text  # never cut ("rms servo_")
    for a in actuators:
        assert f"{a} [{'V' if a.endswith('voltage') else 'N'}]" in text
    assert text.count("max|e|") >= 1 and "RMS e" in text and "max|u|" in text
    # Every iteration's row: in each block when the table is split.
    rows = [ln for ln in lines if ln.split() and ln.split()[0] in {"1", "2", "3"}]
    assert len(rows) % run.iterations == 0 and rows
    assert "tolerance on max|e|: " in text


def _tables(text):
    return sum(line.startswith("iter ") for line in text.splitlines())


def test_iteration_table_splits_only_when_too_wide():
    run = _fake_run(["servo_angle"], [True], ["servo_voltage"])
    assert _tables(format_iteration_table(run, width=200)) == 1
    drone = _fake_run(["x", "y", "z", "yaw"], [False, False, False, True], ["r1", "r2", "r3", "r4"])
    assert _tables(format_iteration_table(drone, width=80)) == 3
    assert _tables(format_iteration_table(drone, width=300)) == 1


@pytest.mark.parametrize("width", [80, 120])
def test_list_table_fits_the_width_and_keeps_every_word(width):
    thesis = "beyond the thesis (§3.3 reference, 1.5× amplitude)"
    rows = [
        (name, "srv02_flex", "20000 × 0.002 s = 40 s", thesis, ", ".join(f"ctrl_{i}" for i in range(12)))
        for name in ("srv02_flex/sine", "qdrone/xyz")
    ]
    text = format_task_list(rows, width=width)
    assert max(map(len, text.splitlines())) <= width, text
    assert text.splitlines()[0].split()[:3] == ["task", "plant", "horizon"]
    words = " ".join(text.split())
    assert words.count("ctrl_11") == 2 and words.count("1.5× amplitude)") == 2
    assert "20000 × 0.002 s = 40 s" in text


def test_list_table_is_one_line_a_task_when_it_fits():
    rows = [("srv02_rigid/sine", "srv02_rigid", "4000 × 0.002 s = 8 s", "Table 3.2", "pd, p")]
    text = format_task_list(rows, width=120)
    assert len(text.splitlines()) == 2 and text.splitlines()[0].split() == [
        "task",
        "plant",
        "horizon",
        "thesis",
        "controllers",
    ]
