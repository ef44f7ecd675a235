"""Fault injection (issue 14, items 2-12): every bad input, failed write and interrupt ends
in one line naming what was wrong and where, with the documented exit code (2 bad input,
1 run failure, 130/143 interrupted), no traceback, and no finished trial lost."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import ilc_mj
from ilc_mj import cli, testing
from ilc_mj.bench import execute as execute_module
from ilc_mj.config import load_task
from ilc_mj.errors import ConfigError, IlcError
from ilc_mj.run.results import Run

TASK = "srv02_rigid/sine"
SHORT = ["--set", "horizon_steps=200", "-k", "2"]  # a run of 2 trials of 0.4 s

GOOD = """
plant = "srv02_rigid"
control_timestep = 0.002
horizon_steps = 100
tolerance_deg = 0.6
[reference.servo_angle]
type = "sine"
amplitude = 1.0
frequency = 0.125
[controllers.pd]
law = "pd"
"""

DRONE = """
plant = "qdrone"
horizon_steps = 100
tolerance = 0.05
[reference]
z = 1.0
"""


def write(tmp_path, text: str, name: str = "case.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_line(err: str, *fragments: str) -> str:
    """Asserts ``err`` is one ``ilc-mj:`` line holding every fragment; returns it."""
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ilc-mj: "), err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


# --- item 8: task files that are not UTF-8 TOML, or nested too deep ---------------------


@pytest.mark.parametrize(
    "content",
    [
        'plant = "srv02_rigid"\n'.encode("utf-16"),
        'title = "caf\xe9"\nplant = "srv02_rigid"\n'.encode("latin-1"),
        bytes(range(256)),
        ("x = " + "[" * 50_000 + "]" * 50_000 + "\n").encode(),
    ],
    ids=["utf16", "latin1", "binary", "nested"],
)
def test_unreadable_task_file_is_one_line_exit_2(tmp_path, capsys, content):
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    with pytest.raises(ConfigError, match="bad.toml"):
        load_task(path)
    code, _, err = run_cli(capsys, "show", path)
    assert code == 2
    one_line(err, "bad.toml")


# --- item 6: a key set and keys inside it set too --------------------------------------


@pytest.mark.parametrize(
    "sets",
    [["deadzone=false", "deadzone.b_r=0.3"], ["deadzone.b_r=0.3", "deadzone=false"]],
    ids=["value-then-inner", "inner-then-value"],
)
def test_set_a_key_and_inside_it_is_one_line(capsys, sets):
    code, _, err = run_cli(capsys, "show", "srv02_flex/sine", *(x for s in sets for x in ("--set", s)))
    assert code == 2
    one_line(err, "--set", "deadzone")


# --- item 4: non-finite numbers --------------------------------------------------------


@pytest.mark.parametrize(
    "override, key",
    [
        ({"tolerance_deg": float("inf")}, "tolerance_deg"),
        ({"tolerance_deg": float("nan")}, "tolerance_deg"),
        ({"reference.servo_angle": float("nan")}, "reference.servo_angle"),
        ({"reference.servo_angle": float("inf")}, "reference.servo_angle"),
        # finite parameters whose value overflows
        (
            {
                "reference.servo_angle.amplitude": 1e308,
                "reference.servo_angle.offset": 1e308,
                "reference.servo_angle.phase_deg": 90.0,
            },
            "reference.servo_angle",
        ),
        ({"reference.servo_angle.frequency": 1e306}, "reference.servo_angle"),
        ({"controllers.pd.gamma": float("inf")}, "controllers.pd.gamma"),
        ({"open_loop.servo_voltage": float("nan")}, "open_loop.servo_voltage"),
        ({"controllers.pd.thesis.max_error_deg": float("inf")}, "controllers.pd.thesis"),
        (
            {"controllers.pd.expect.converged_within": 3, "controllers.pd.expect.tolerance": float("nan")},
            "expect",
        ),
        ({"control_timestep": float("nan")}, "control_timestep"),
    ],
)
def test_non_finite_input_is_a_config_error(tmp_path, override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_task(write(tmp_path, GOOD), **override)


@pytest.mark.parametrize(
    "table, key",
    [
        ('type = "payload"\nbody = "qdrone"\nmass = inf', "disturbances[0].mass"),
        ('type = "payload"\nbody = "qdrone"\nmass = nan', "disturbances[0].mass"),
        ('type = "actuator_gain"\nactuator = "rotor_1"\nscale = inf', "disturbances[0].scale"),
        ('type = "force"\nbody = "qdrone"\nx = nan', "disturbances[0].x"),
    ],
)
def test_non_finite_disturbance_is_a_config_error(tmp_path, table, key):
    path = write(tmp_path, DRONE + f"[[disturbances]]\n{table}\n")
    with pytest.raises(ConfigError, match=key.replace(".", r"\.").replace("[", r"\[").replace("]", r"\]")):
        load_task(path)


# --- item 10: what a task file may not say ---------------------------------------------


def test_disabled_disturbance_is_still_validated(tmp_path):
    path = write(
        tmp_path, DRONE + '[[disturbances]]\ntype = "payload"\nbody = "nobody"\nmass = 0.1\nenabled = false\n'
    )
    with pytest.raises(ConfigError, match=r"disturbances\[0\]\.body: unknown body 'nobody'"):
        load_task(path)
    path = write(
        tmp_path, DRONE + '[[disturbances]]\ntype = "payload"\nbody = "qdrone"\nmass = -1\nenabled = false\n'
    )
    with pytest.raises(ConfigError, match=r"disturbances\[0\]\.mass"):
        load_task(path)


def test_drone_task_rejects_tolerance_in_degrees(tmp_path):
    text = DRONE.replace("tolerance = 0.05", "tolerance_deg = 3")
    with pytest.raises(ConfigError, match="case.toml: tolerance_deg: only where every output is an angle"):
        load_task(write(tmp_path, text))
    with pytest.raises(ConfigError, match="tolerance_deg"):
        load_task("qdrone/x", tolerance_deg=3.0)
    assert load_task("gimbal/roll", tolerance_deg=3.0).tolerance == pytest.approx(np.radians(3.0))


@pytest.mark.parametrize(
    "actuators, message",
    [([], "is empty"), (["servo_voltage", "servo_voltage"], "'servo_voltage' twice")],
)
def test_deadzone_actuators_empty_or_twice(actuators, message):
    with pytest.raises(ConfigError, match=f"deadzone.actuators: .*{message}"):
        load_task("srv02_flex/sine", **{"deadzone.actuators": actuators})


# --- item 9: controller names are file names -------------------------------------------


@pytest.mark.parametrize("name", ["..", "../up", "a/b", "x\x07y", "-dash", "n" * 65, ""])
def test_unsafe_controller_name_is_a_config_error(tmp_path, name):
    text = GOOD.replace("[controllers.pd]", f"[controllers.{json.dumps(name)}]")
    with pytest.raises(ConfigError, match="case.toml: controllers.*controller names are file names"):
        load_task(write(tmp_path, text))


def test_unsafe_controller_name_from_set_writes_nothing(tmp_path, capsys):
    code, _, err = run_cli(
        capsys, "run", TASK, "-c", "../../x", "--set", "controllers.../../x.law=pd", "--out", tmp_path / "o"
    )
    assert code == 2
    one_line(err)
    assert not list(tmp_path.rglob("*.json"))


# --- item 12: the Python API's numbers -------------------------------------------------


def test_numpy_integers_are_integers():
    spec = load_task(TASK, horizon_steps=np.int64(200), **{"controllers.pd.iterations": np.int32(3)})
    assert spec.horizon_steps == 200 and type(spec.horizon_steps) is int
    assert spec.controllers["pd"].iterations == 3
    assert load_task("srv02_rigid/sine", **{"controllers.pd.gamma": np.float32(0.5)}).controllers[
        "pd"
    ].gains.gamma == pytest.approx(0.5)


def test_a_task_keeps_its_name_when_its_disturbances_have_signals(tmp_path):
    assert load_task("qdrone/x").name == "qdrone/x"
    assert (
        load_task(
            write(tmp_path, DRONE + '[[disturbances]]\ntype = "force"\nbody = "qdrone"\nx = 0.1\n')
        ).name
        == "case"
    )


# --- item 12: the Python API -----------------------------------------------------------


def test_api_unknown_controller_names_the_known_ones():
    spec = load_task(TASK, horizon_steps=50)
    with pytest.raises(ConfigError, match=r"no controller 'pdd' \(configured: .*pd.*closest: pd"):
        ilc_mj.run_controller(spec, "pdd")
    with pytest.raises(ConfigError, match="no controller 'nope'"):
        testing.assert_converges(spec, "nope", within=3)


@pytest.mark.parametrize("iterations", [-3, 0, 1.5, True])
def test_api_iterations_below_one_are_an_error(iterations):
    spec = load_task(TASK, horizon_steps=50)
    with pytest.raises(IlcError, match="iterations must be an integer >= 1"):
        ilc_mj.run_controller(spec, "pd", iterations)


def test_api_takes_numpy_integers_for_iterations():
    run = ilc_mj.run_controller(load_task(TASK, horizon_steps=np.int64(50)), "pd", np.int64(2))
    assert run.iterations == 2 and run.t.shape == (50,)


def test_assert_monotone_fails_when_there_is_nothing_to_check():
    run = ilc_mj.run_controller(load_task(TASK, horizon_steps=50), "pd", 2)
    with pytest.raises(AssertionError, match="checks nothing"):
        testing.assert_monotone(run, 0)
    with pytest.raises(AssertionError, match="3 updates need 4 trials; the run has 2"):
        testing.assert_monotone(run, 3)


# --- the CLI: exit codes, one line, --debug --------------------------------------------


def test_help_documents_the_exit_codes(capsys):
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    out = capsys.readouterr().out
    for code in ("0", "1", "2", "130", "143"):
        assert f"\n  {code} " in out, out


def test_debug_shows_the_traceback(capsys):
    args = ["show", TASK, "--set", "deadzone=false", "--set", "deadzone.b_r=0.3"]
    with pytest.raises(ConfigError):
        cli.main(["--debug", *args])
    with pytest.raises(ConfigError):
        cli.main([*args, "--debug"])
    code, _, err = run_cli(capsys, *args)
    assert code == 2
    one_line(err, "deadzone")


def test_usage_error_is_one_line(capsys):
    with pytest.raises(SystemExit) as stop:
        cli.main(["run", TASK, "--no-such-option"])
    assert stop.value.code == 2
    one_line(capsys.readouterr().err, "--no-such-option")


def test_internal_error_is_one_line_exit_1(capsys, monkeypatch):
    def broken(args):
        raise ZeroDivisionError("planted")

    monkeypatch.setattr(cli, "_cmd_show", broken)
    code, _, err = run_cli(capsys, "show", TASK)
    assert code == 1
    one_line(err, "internal error", "ZeroDivisionError: planted", "--debug")


# --- item 10: selectors and counts -----------------------------------------------------


@pytest.mark.parametrize(
    "argv, flag",
    [
        (["bench", "--tasks", ""], "--tasks"),
        (["bench", "--tasks", " , "], "--tasks"),
        (["bench", "--controllers", ""], "--controllers"),
        (["bench", "--tasks", TASK, "-j", "0"], "--jobs"),
        (["bench", "--tasks", TASK, "-j", "-2"], "--jobs"),
        (["compare", TASK, "-j", "0"], "--jobs"),
        (["run", TASK, "-c", "pd", "-k", "0"], "--iterations"),
        (["run", TASK, "-c", "pd", "-k", "-3"], "--iterations"),
        (["sweep", TASK, "-c", "pd", "-j", "0"], "--workers"),
        (["sweep", TASK, "-c", "pd", "--samples", "0"], "--samples"),
        (["score", "pd", "-j", "0"], "--jobs"),
    ],
)
def test_empty_selector_or_count_below_one_is_an_error(tmp_path, capsys, monkeypatch, argv, flag):
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli(capsys, *argv)
    assert code == 2
    one_line(err, flag)
    assert not (tmp_path / "results").exists(), "something ran"


# --- item 7: an open-loop run that diverges --------------------------------------------


def test_open_loop_divergence_is_one_line_exit_1(tmp_path, capsys):
    path = write(
        tmp_path,
        DRONE + '[[disturbances]]\ntype = "force"\nbody = "qdrone"\n'
        'x = { type = "sine", amplitude = 1e12, frequency = 0.5 }\n',
    )
    code, _, err = run_cli(capsys, "run", path)
    assert code == 1
    one_line(err, "case: open-loop trial diverged at t = ")


# --- items 2, 3, 9: outputs checked before running -------------------------------------


@pytest.mark.parametrize("command", ["run", "bench", "compare"])
def test_out_naming_a_file_is_refused_before_running(tmp_path, capsys, command):
    target = tmp_path / "a_file"
    target.write_text("mine")
    argv = {
        "run": ["run", TASK, "-c", "pd"],
        "bench": ["bench", "--tasks", TASK, "--controllers", "pd"],
        "compare": ["compare", TASK, "-c", "pd"],
    }[command]
    code, _, err = run_cli(capsys, *argv, *SHORT, "--out", target)
    assert code == 2
    one_line(err, f"--out {target}: is a file")
    assert target.read_text() == "mine"
    code, _, err = run_cli(capsys, *argv, *SHORT, "--out", target / "sub")
    assert code == 2
    one_line(err, "cannot write there")


@pytest.mark.parametrize("command", ["run", "compare"])
def test_rrd_naming_a_directory_is_refused_before_running(tmp_path, capsys, command):
    argv = ["run", TASK, "-c", "pd"] if command == "run" else ["compare", TASK, "-c", "pd"]
    code, _, err = run_cli(capsys, *argv, *SHORT, "--out", tmp_path / "out", "--rrd", tmp_path)
    assert code == 2
    one_line(err, f"--rrd {tmp_path}: is a directory")
    assert not list(tmp_path.rglob("*.json"))


# --- item 2: `ilc-mj run` keeps every finished trial -----------------------------------

STEM = "srv02_rigid_sine__pd"


def test_run_saves_each_trial_as_it_finishes(tmp_path, capsys, monkeypatch):
    saves = []
    original = Run.save

    def save(run, directory, stem=None, checkpoint=False):
        saves.append((run.iterations, run.status, checkpoint))
        return original(run, directory, stem, checkpoint)

    monkeypatch.setattr(Run, "save", save)
    code, out, _ = run_cli(
        capsys, "run", TASK, "-c", "pd", "--set", "horizon_steps=100", "-k", "3", "--out", tmp_path
    )
    assert code == 0, out
    # a checkpoint after every trial (uncompressed, no fsync), then the run compressed
    assert saves == [
        (1, "interrupted", True),
        (2, "interrupted", True),
        (3, "complete", True),
        (3, "complete", False),
    ]
    run = Run.load(tmp_path / f"{STEM}.json")
    assert run.iterations == 3 and run.status == "complete" and run.gains["gamma"] == 0.8


def test_interrupt_right_after_the_last_trial_keeps_every_trial(tmp_path, capsys, monkeypatch):
    original = cli.run_controller

    def then_ctrl_c(*args, **kwargs):
        original(*args, **kwargs)
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "run_controller", then_ctrl_c)
    code, _, err = run_cli(
        capsys, "run", TASK, "-c", "pd", "--set", "horizon_steps=100", "-k", "3", "--out", tmp_path
    )
    assert code == 130
    one_line(err, "interrupted by SIGINT", "3 finished trials kept")
    assert Run.load(tmp_path / f"{STEM}.json").iterations == 3


def test_save_failure_keeps_the_trials_saved_before(tmp_path, capsys, monkeypatch):
    original = np.savez  # the checkpoints' writer
    calls = []

    def disk_full(file, **arrays):
        calls.append(1)
        if len(calls) == 2:  # the second save: half written, then the disk is full
            file.write(b"PK\x03\x04 half")
            raise OSError(28, "No space left on device", str(tmp_path / f"{STEM}.npz"))
        return original(file, **arrays)

    monkeypatch.setattr(np, "savez", disk_full)
    code, _, err = run_cli(
        capsys, "run", TASK, "-c", "pd", "--set", "horizon_steps=100", "-k", "3", "--out", tmp_path
    )
    assert code == 1
    one_line(err, "No space left on device", STEM)
    run = Run.load(tmp_path / f"{STEM}.json")
    assert run.iterations == 1 and run.status == "interrupted"
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{STEM}.json", f"{STEM}.npz"], "a .tmp was left"


def test_sigint_during_a_save_waits_for_the_save_then_stops(tmp_path, capsys, monkeypatch):
    original = Run.save

    def save(run, directory, stem=None, checkpoint=False):
        if run.iterations == 2:  # Ctrl-C in the middle of writing trial 2's checkpoint
            os.kill(os.getpid(), signal.SIGINT)
        return original(run, directory, stem, checkpoint)

    monkeypatch.setattr(Run, "save", save)
    argv = ["run", TASK, "-c", "pd", "--set", "horizon_steps=100", "-k", "5", "--out", tmp_path]
    code, _, err = run_cli(capsys, *argv)
    assert code == 130
    one_line(err, "interrupted by SIGINT", "2 finished trials kept")
    run = Run.load(tmp_path / f"{STEM}.json")  # the .json and the .npz of trial 2, paired
    assert run.iterations == 2 and run.status == "interrupted"
    assert json.loads((tmp_path / f"{STEM}.json").read_text())["iterations"] == 2


def test_sigterm_during_a_run_keeps_every_finished_trial(tmp_path):
    signum = signal.SIGTERM
    argv = ["run", TASK, "-c", "pd", "-k", "1000", "--set", "horizon_steps=500", "--path", "dm_control"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "ilc_mj", *argv, "--out", str(tmp_path), "-q"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "MUJOCO_GL": "disable"},
    )
    saved = tmp_path / f"{STEM}.json"
    try:
        deadline = time.monotonic() + 120
        while not (saved.is_file() and json.loads(saved.read_text())["iterations"] >= 2):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no trial saved in 120 s"
            time.sleep(0.05)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signum, err
    one_line(err, f"interrupted by {signal.Signals(signum).name}", "finished trials kept")
    run = Run.load(saved)
    assert run.status == "interrupted" and 2 <= run.iterations < 1000
    assert np.all(np.isfinite(run.e)) and run.e.shape == (run.iterations, 500, 1)
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{STEM}.json", f"{STEM}.npz"]


# --- items 3, 5, 11: bench and compare results -----------------------------------------

BENCH = ["--tasks", TASK, "--controllers", "pd", "--set", "horizon_steps=100", "-k", "1", "-j", "1", "-q"]


def test_damaged_run_is_reported_and_redone_on_resume(tmp_path, capsys):
    out = tmp_path / "b"
    assert run_cli(capsys, "bench", *BENCH, "--out", out)[0] == 0
    npz = out / "runs" / f"{STEM}.npz"
    npz.write_bytes(npz.read_bytes()[:100])  # truncated beside an intact .json
    code, _, err = run_cli(capsys, "report", out)
    assert code == 1
    one_line(err, "damaged run", STEM, "--resume")
    assert (out / "report.md").is_file()
    code, _, err = run_cli(capsys, "bench", "--resume", out, "-q", "-j", "1")
    assert code == 0, err
    assert Run.load(npz).iterations == 1
    assert json.loads((out / "summary.json").read_text())["counts"] == {"complete": 1}


def test_report_write_failure_is_one_line_exit_1(tmp_path, capsys):
    out = tmp_path / "b"
    assert run_cli(capsys, "bench", *BENCH, "--out", out)[0] == 0
    (out / "report.md").unlink()
    (out / "report.md").mkdir()  # the report cannot be written there
    code, _, err = run_cli(capsys, "report", out)
    assert code == 1
    one_line(err, "report.md")
    assert not list(out.rglob("*.tmp"))


def test_compare_resumed_stays_a_compare_and_strays_are_cleaned(tmp_path, capsys):
    out = tmp_path / "c"
    argv = ["compare", TASK, "-c", "pd,adaptive", "--set", "horizon_steps=100", "-k", "1", "-j", "1", "-q"]
    assert run_cli(capsys, *argv, "--out", out)[0] == 0
    # as an interrupt leaves it: one job not finished, a temporary file, arrays without a JSON
    summary = json.loads((out / "summary.json").read_text())
    job = next(j for j in summary["jobs"] if j["controller"] == "adaptive")
    job["status"] = "incomplete"
    summary["interrupted"] = True
    (out / "summary.json").write_text(json.dumps(summary))
    (out / "runs" / f"{job['stem']}.json").unlink()
    strays = [out / "runs" / f".{job['stem']}.npz.123.tmp", out / "runs" / "orphan__x.npz"]
    for stray in strays:
        stray.write_bytes(b"x")
    code, _, err = run_cli(capsys, "bench", "--resume", out, "-q", "-j", "1")
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["kind"] == "compare" and summary["counts"] == {"complete": 2}
    assert not any(s.exists() for s in strays)
    assert (out / "figures" / "comparison.png").is_file()


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_while_writing_the_report_keeps_the_runs(tmp_path, capsys, monkeypatch, signum):
    def stopped(*args, **kwargs):
        os.kill(os.getpid(), signum)
        time.sleep(1)  # the handler runs at once; this is not reached
        raise AssertionError("the signal did not stop the report")

    monkeypatch.setattr(cli.report, "build", stopped)
    out = tmp_path / "b"
    code, _, err = run_cli(capsys, "bench", *BENCH, "--out", out)
    assert code == 128 + signum
    one_line(err, f"interrupted by {signal.Signals(signum).name} while writing the report", "ilc-mj report")
    assert json.loads((out / "summary.json").read_text())["counts"] == {"complete": 1}
    assert Run.load(out / "runs" / f"{STEM}.json").iterations == 1


def _disk_full(path):
    def fail(*args, **kwargs):
        raise OSError(28, "No space left on device", str(path))

    return fail


def test_bench_summary_write_failure_is_one_line_exit_1_runs_kept(tmp_path, capsys, monkeypatch):
    out = tmp_path / "b"
    original = execute_module.write_summary
    calls = []

    def full_at_the_end(directory, summary, entries):
        calls.append(1)
        if len(calls) > 2:  # the final summary (the job has finished: its run is on disk)
            _disk_full(out / "summary.json")()
        original(directory, summary, entries)

    monkeypatch.setattr(execute_module, "write_summary", full_at_the_end)
    code, _, err = run_cli(capsys, "bench", *BENCH, "--out", out)
    assert code == 1
    one_line(err, "No space left on device", "summary.json")
    assert Run.load(out / "runs" / f"{STEM}.json").iterations == 1
    assert not list(out.rglob("*.tmp"))


def test_compare_recording_write_failure_is_one_line_exit_1(tmp_path, capsys, monkeypatch):
    out, rrd = tmp_path / "c", tmp_path / "c.rrd"
    monkeypatch.setattr(cli, "write_recording", _disk_full(rrd))
    argv = ["compare", TASK, "-c", "pd", "--set", "horizon_steps=100", "-k", "1", "-j", "1", "-q"]
    code, _, err = run_cli(capsys, *argv, "--out", out, "--rrd", rrd)
    assert code == 1
    one_line(err, "No space left on device", "c.rrd")
    assert Run.load(out / "runs" / f"{STEM}.json").iterations == 1


def test_run_recording_write_failure_keeps_the_run(tmp_path, capsys, monkeypatch):
    rrd = tmp_path / "r.rrd"
    monkeypatch.setattr(cli.LiveRun, "close", _disk_full(rrd))
    argv = ["run", TASK, "-c", "pd", "--set", "horizon_steps=100", "-k", "2", "--out", tmp_path / "o"]
    code, _, err = run_cli(capsys, *argv, "--rrd", rrd)
    assert code == 1
    one_line(err, "No space left on device", "r.rrd")
    run = Run.load(tmp_path / "o" / f"{STEM}.json")
    assert run.iterations == 2 and run.status == "complete"


@pytest.mark.parametrize(
    "text, message, commands",
    [
        ("nope", "cannot read", ("bench", "report")),
        ("[1]", "no 'jobs' list", ("bench", "report")),
        ('{"jobs": [{"task": 1}]}', "jobs[0]: damaged entry", ("bench", "report")),
        # what a report needs is there; what a resumed job needs (its law, horizon …) is not
        (
            '{"jobs": [{"task": "t", "controller": "c", "stem": "s", "status": "incomplete"}]}',
            "job entry",
            ("bench",),
        ),
    ],
)
def test_damaged_summary_is_one_line_exit_2(tmp_path, capsys, text, message, commands):
    (tmp_path / "summary.json").write_text(text)
    for command in commands:
        argv = ["bench", "--resume", tmp_path] if command == "bench" else ["report", tmp_path]
        code, _, err = run_cli(capsys, *argv)
        assert code == 2, (argv, err)
        one_line(err, "summary.json", message)
