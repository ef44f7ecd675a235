"""Laws from other packages: the ``ilc_mj.laws`` entry points and ``package.module:Name``
(ilc_mj/control/registry.py), found, checked and run without editing ilc_mj; the example
package of examples/ilc_mj_example_law installed into a scratch target and scored."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from importlib.metadata import EntryPoint
from pathlib import Path

import pytest

from ilc_mj.cli import main
from ilc_mj.config import load_task
from ilc_mj.control import registry
from ilc_mj.control.registry import ENTRY_POINT_GROUP, Law, as_law, get_law, law_names
from ilc_mj.errors import ConfigError, IlcError
from ilc_mj.run.runner import run_controller

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "ilc_mj_example_law"

MODULE = '''
from dataclasses import dataclass, field
from ilc_mj.control.policies.classic import FeedforwardPolicy
from ilc_mj.control.registry import Law
from ilc_mj.schema import bounds


@dataclass(frozen=True)
class HalfGains:
    gain: float = field(default=0.5, metadata=bounds(lo=0.0, lo_open=True))


class HalfPolicy(FeedforwardPolicy):
    """Learns half the error rate (a PD-type law with R = 0, for the test)."""

    Gains = HalfGains
    plants = ("srv02_rigid",)

    def learn(self, record):
        self.u_ff = self.u_ff + self.gains.gain * record["error_rate"]


class NoPlants(HalfPolicy):
    plants = ()


class Elsewhere(HalfPolicy):
    plants = ("mars_rover",)


RECORD = Law(HalfGains, HalfPolicy, "the same law as a Law record", ("srv02_rigid", "srv02_flex"))
NOT_A_LAW = 42
'''


@pytest.fixture
def plugin_module(tmp_path, monkeypatch):
    """A module ``my_laws`` importable from a scratch directory; the registry's cache
    cleared before and after."""
    (tmp_path / "my_laws.py").write_text(MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    get_law.cache_clear()
    yield "my_laws"
    get_law.cache_clear()
    sys.modules.pop("my_laws", None)


@pytest.fixture
def entry_points(monkeypatch):
    """Replaces the installed ``ilc_mj.laws`` entry points by the ones a test gives."""
    found: dict[str, EntryPoint] = {}

    def add(name: str, value: str) -> None:
        found[name] = EntryPoint(name=name, value=value, group=ENTRY_POINT_GROUP)

    monkeypatch.setattr(registry, "_entry_points", lambda: dict(found))
    get_law.cache_clear()
    yield add
    get_law.cache_clear()


def test_module_name_law_runs_on_a_task_of_its_plant(plugin_module):
    law = get_law("my_laws:HalfPolicy")
    assert law.plants == ("srv02_rigid",) and law.gains.__name__ == "HalfGains"
    assert law.summary.startswith("Learns half the error rate") and law.origin == "law 'my_laws:HalfPolicy'"
    spec = load_task(
        "srv02_rigid/sine",
        **{"controllers.half.law": "my_laws:HalfPolicy", "controllers.half.gain": 0.8, "horizon_steps": 300},
    )
    ctrl = spec.controllers["half"]
    assert ctrl.gains.gain == 0.8 and ctrl.sources["gain"] == "--set"
    run = run_controller(spec, "half", 3)
    assert run.status == "complete" and run.max_error[2, 0] < run.max_error[0, 0]


def test_a_law_record_is_accepted_and_keeps_its_plants(plugin_module):
    law = get_law("my_laws:RECORD")
    assert isinstance(law, Law) and law.plants == ("srv02_rigid", "srv02_flex")
    assert law.origin == "law 'my_laws:RECORD'"


def test_a_law_on_a_plant_it_does_not_declare_is_refused(plugin_module):
    with pytest.raises(ConfigError) as err:
        load_task("srv02_flex/sine", **{"controllers.half.law": "my_laws:HalfPolicy"})
    message = str(err.value)
    assert (
        "controllers.half.law: law 'my_laws:HalfPolicy' applies to srv02_rigid, not to plant 'srv02_flex'"
        in (message)
    )
    assert "\n" not in message
    with pytest.raises(
        ConfigError, match="law 'pd' applies to srv02_rigid, srv02_flex, not to plant 'qdrone'"
    ):
        load_task("qdrone/x", **{"controllers.ilc.law": "pd"})


@pytest.mark.parametrize(
    "name, fragment",
    [
        ("my_laws:Missing", "law 'my_laws:Missing': cannot load: AttributeError"),
        ("no_such_package.laws:Law", "law 'no_such_package.laws:Law': cannot load: ModuleNotFoundError"),
        ("my_laws:NoPlants", "law 'my_laws:NoPlants': declares no plants"),
        ("my_laws:Elsewhere", "law 'my_laws:Elsewhere': unknown plant 'mars_rover'"),
        ("my_laws:NOT_A_LAW", "expected an ilc_mj Law or a policy class with class attributes Gains"),
        ("my_laws:", "expected package.module:Name"),
    ],
)
def test_a_broken_module_law_is_one_line_naming_it(plugin_module, name, fragment):
    with pytest.raises(IlcError) as err:
        get_law(name)
    assert fragment in str(err.value) and "\n" not in str(err.value), str(err.value)
    # in a task file the same line, behind the file and key
    with pytest.raises(ConfigError) as err:
        load_task("srv02_rigid/sine", **{"controllers.mine.law": name})
    assert str(err.value).startswith("tasks/srv02_rigid/sine.toml: controllers.mine.law: ")
    assert fragment in str(err.value) and "\n" not in str(err.value)


def test_entry_point_laws_are_found_by_name_and_loaded_on_first_use(plugin_module, entry_points):
    entry_points("half", "my_laws:HalfPolicy")
    entry_points("broken", "my_laws_gone:Law")
    assert law_names()[: len(registry.LAWS)] == tuple(registry.LAWS)
    assert {"half", "broken"} <= set(law_names())
    # a broken plug-in costs nothing until it is named
    spec = load_task("srv02_rigid/sine", **{"controllers.half.law": "half", "horizon_steps": 200})
    assert spec.controllers["half"].law == "half"
    assert get_law("half").origin == "entry point 'half' = 'my_laws:HalfPolicy' (group ilc_mj.laws)"
    with pytest.raises(ConfigError) as err:
        load_task("srv02_rigid/sine", **{"controllers.b.law": "broken"})
    message = str(err.value)
    assert (
        "entry point 'broken' = 'my_laws_gone:Law' (group ilc_mj.laws): cannot load: ModuleNotFoundError"
        in (message)
    )
    assert "\n" not in message


def test_a_broken_plugin_is_one_line_on_the_command_line(plugin_module, entry_points, capsys):
    entry_points("broken", "my_laws:NoPlants")
    assert main(["score", "broken", "--out", "unused"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        "ilc-mj: error: entry point 'broken' = 'my_laws:NoPlants' (group ilc_mj.laws): declares no plants "
        "(plants = a tuple of gimbal, qdrone, srv02_flex, srv02_rigid)"
    )
    assert main(["score", "nonesuch"]) == 2
    assert "unknown law 'nonesuch'" in capsys.readouterr().err


def test_a_plugin_installed_at_run_time_is_seen_after_refresh_plugins(plugin_module, tmp_path, monkeypatch):
    # the entry points are scanned once per process (registry._scan_entry_points): a
    # distribution that appears later is unseen until refresh_plugins(), then found and run
    registry.refresh_plugins()
    assert "late" not in law_names() and get_law("late") is None
    info = tmp_path / "late_law-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: late-law\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\nlate = my_laws:HalfPolicy\n")
    assert "late" not in law_names()
    registry.refresh_plugins()
    try:
        assert law_names()[-1] == "late" and get_law("late").gains.__name__ == "HalfGains"
        monkeypatch.undo()  # the scratch directory leaves sys.path
        assert "late" in law_names()
        registry.refresh_plugins()
        assert "late" not in law_names() and get_law("late") is None
    finally:
        registry.refresh_plugins()


def test_as_law_checks_the_gains_are_a_dataclass():
    class Bad:
        Gains = dict
        plants = ("srv02_rigid",)

    with pytest.raises(IlcError, match="origin: Gains must be a dataclass"):
        as_law(Bad, "origin")


def test_run_law_on_the_command_line(plugin_module, tmp_path, capsys):
    out = tmp_path / "runs"
    code = main(
        [
            "run",
            "srv02_rigid/sine",
            "--law",
            "my_laws:HalfPolicy",
            "-k",
            "2",
            "--set",
            "horizon_steps=200",
            "--set",
            "gain=0.6",
            "--out",
            str(out),
            "-q",
        ]
    )
    assert code == 0, capsys.readouterr().err
    saved = json.loads((out / "srv02_rigid_sine__halfpolicy.json").read_text())
    assert saved["law"] == "my_laws:HalfPolicy" and saved["gains"] == {"gain": 0.6}
    assert main(["run", "srv02_rigid/sine", "--law", "pd", "-c", "pd"]) == 2
    assert "not both" in capsys.readouterr().err


def test_the_example_package_installs_and_scores_from_its_entry_point(tmp_path, pip_build_flags):
    # pip builds the example as any user's package: into a scratch target that the
    # interpreter (which has ilc_mj) sees through PYTHONPATH; nothing of ilc_mj changes.
    source, target, out = tmp_path / "src", tmp_path / "site", tmp_path / "score"
    shutil.copytree(EXAMPLE, source, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--no-deps",
            "--quiet",
            *pip_build_flags,
            "--target",
            str(target),
            str(source),
        ],
        check=True,
    )
    env = {**os.environ, "PYTHONPATH": str(target), "MUJOCO_GL": "disable"}
    cmd = [sys.executable, "-m", "ilc_mj", "score", "pq", "--tasks", "srv02_rigid/sine", "--iterations", "3"]
    cmd += [
        "--set",
        "horizon_steps=300",
        "--out",
        str(out),
        "--jobs",
        "2",
        "--quiet",
        "--conditions",
        "none",  # the default conditions: tests/test_score.py
    ]
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    card = json.loads((out / "scorecard.json").read_text())
    assert card["law"] == "pq" and card["controller"] == "pq"
    assert card["origin"] == "entry point 'pq' = 'ilc_mj_example_law.law:PQPolicy' (group ilc_mj.laws)"
    assert card["plants"] == ["srv02_rigid", "srv02_flex"] and card["tasks"] == ["srv02_rigid/sine"]
    assert list(card["conditions"]) == ["none"]
    rows = card["conditions"]["none"]["rows"]
    variants = ["qpd", "gradient", "norm_optimal", "constrained", "inversion", "model_free"]
    assert [r["controller"] for r in rows] == ["pq", "pd", "adaptive", "adaptive_off", "p", *variants]
    mine = rows[0]
    assert mine["scored"] and mine["status"] == "complete" and mine["iterations"] == 3
    assert len(mine["error_floor"]) == 1 and mine["error_floor"][0] > 0
    assert "**pq (pq)**" in (out / "scorecard.md").read_text()
    # the example's feedback tracks from trial 1 and its learning lowers the error
    saved = json.loads((out / "none" / "runs" / "srv02_rigid_sine__pq.json").read_text())
    errors = saved["metrics"]["max_abs_error"]
    assert errors[2][0] < errors[0][0]
