import json
import subprocess
import sys

from ilc_mj.cli import main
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
