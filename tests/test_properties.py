"""Property-based tests (hypothesis): whatever a user writes in a task file, a ``--set``, a
trajectory table or a command line, the loader, the override parser, the trajectories, the
dead-zone and the CLI parser either work or raise the project's own one-line errors
(IlcError, ConfigError), never anything else; and the dead-zone and its inverses keep their
algebra (thesis eqs. 3.61–3.64) for every valid parameter set.

Case counts come from a hypothesis settings profile: ``ci`` (the default: 1,000 cases per
test, derandomised so that CI is reproducible), ``dev`` (100, random) and ``deep``
(10,000, random); pick one with ``HYPOTHESIS_PROFILE=deep .venv/bin/python -m pytest
tests/test_properties.py``.
"""

from __future__ import annotations

import atexit
import contextlib
import copy
import functools
import io
import math
import os
import shutil
import string
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from ilc_mj import cli
from ilc_mj.config import load_task, merge_layers, parse_set, parse_task, read_layers
from ilc_mj.control.laws.deadzone import deadzone_inverse, smooth_inverse, smooth_weights
from ilc_mj.env import references
from ilc_mj.env.deadzone import deadzone
from ilc_mj.env.spec import TaskSpec
from ilc_mj.errors import ConfigError, IlcError

_COMMON = dict(deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("ci", max_examples=1000, derandomize=True, **_COMMON)
settings.register_profile("dev", max_examples=100, **_COMMON)
settings.register_profile("deep", max_examples=10_000, **_COMMON)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

# --- values a user may write --------------------------------------------------------------

_WORDS = st.sampled_from(
    ["", "x", "sine", "hold", "srv02_rigid", "servo_voltage", "servo_angle", "qdrone", "nan", "é", "a.b"]
)
_SCALARS = st.one_of(
    st.booleans(),
    st.integers(),
    st.integers(min_value=-3, max_value=5),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-10, max_value=10),
    st.sampled_from([0, 1, -1, 0.0, 1e308, -1e308, 5e-324, math.nan, math.inf, -math.inf, 2**63, 10**400]),
    _WORDS,
    st.text(max_size=8),
)
#: what TOML can hold (no None: TOML has none): tables, arrays, scalars
TOML_VALUES = st.recursive(
    _SCALARS,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.one_of(_WORDS, st.text(max_size=6)), inner, max_size=4),
    ),
    max_leaves=8,
)


def _own_errors_only(call, *args, where: tuple[str, ...] = (), **kwargs):
    """Calls ``call``; returns its result, or None if it raised one of the project's errors
    (any other exception propagates and fails the test). A ConfigError must be one line
    that starts with the file (or ``--set``) it blames, one of ``where`` when given."""
    try:
        return call(*args, **kwargs)
    except ConfigError as err:
        text = str(err)
        assert "\n" not in text, text
        assert not where or text.startswith(where), text
        assert err.where and text.startswith(err.where), text
        return None
    except IlcError:
        return None


# --- the loader ---------------------------------------------------------------------------

_BASES = ("srv02_rigid/sine", "gimbal/roll", "qdrone/x", "srv02_flex/sine")


@functools.cache
def _merged(name: str):
    """The merged raw table and sources of a catalogue task (read once)."""
    return merge_layers(read_layers(name))


def _paths(table, prefix=()):
    """Every key path of a nested table (lists of tables indexed)."""
    out = []
    items = table.items() if isinstance(table, dict) else enumerate(table)
    for key, value in items:
        path = (*prefix, key)
        out.append(path)
        if isinstance(value, dict | list):
            out += _paths(value, path)
    return out


def _get(table, path):
    for key in path:
        table = table[key]
    return table


def _set(table, path, value):
    _get(table, path[:-1])[path[-1]] = value


def _delete(table, path):
    del _get(table, path[:-1])[path[-1]]


@given(data=st.data())
def test_parse_task_generated_tables_raise_only_config_errors(data):
    """A real task table with some keys replaced, deleted or added (any TOML value) is a
    TaskSpec or a ConfigError."""
    name = data.draw(st.sampled_from(_BASES), label="base")
    raw, sources = _merged(name)
    raw = copy.deepcopy(raw)
    for _ in range(data.draw(st.integers(1, 4), label="edits")):
        paths = _paths(raw)
        action = data.draw(st.sampled_from(["replace", "delete", "add"]) if paths else st.just("add"))
        if action == "add":
            parents = [()] + [p for p in paths if isinstance(_get(raw, p), dict)]
            parent = data.draw(st.sampled_from(parents), label="parent")
            key = data.draw(st.one_of(_WORDS, st.sampled_from(["type", "enabled", "mass", "law", "gamma"])))
            _set(raw, (*parent, key), data.draw(TOML_VALUES, label="value"))
        else:
            path = data.draw(st.sampled_from(paths), label="path")
            if action == "delete":
                _delete(raw, path)
            else:
                _set(raw, path, data.draw(TOML_VALUES, label="value"))
    spec = _own_errors_only(parse_task, raw, name, f"tasks/{name}.toml", sources, where=("tasks/",))
    assert spec is None or isinstance(spec, TaskSpec)


_OVERRIDE_KEYS = st.sampled_from(
    [
        "horizon_steps",
        "control_timestep",
        "tolerance",
        "tolerance_deg",
        "plant",
        "title",
        "deadzone",
        "deadzone.b_r",
        "deadzone.enabled",
        "deadzone.actuators",
        "disturbances",
        "reference",
        "reference.servo_angle",
        "reference.roll",
        "reference.x",
        "reference.servo_angle.amplitude",
        "open_loop.servo_voltage",
        "model",
        "model.n_segments",
        "sensing.encoder_counts",
        "controllers",
        "controllers.pd.gamma",
        "controllers.pd.iterations",
        "controllers.pd.law",
        "controllers.pd.expect",
        "controllers.ilc.l_xy",
        "controllers.new.law",
        "shared_controllers",
        "nope",
        "a..b",
        ".",
    ]
)
_OVERRIDE_VALUES = st.one_of(
    TOML_VALUES,
    st.none(),  # the Python API takes any object
    st.sampled_from(["pd", "adaptive", "p", "ilc", "no_such_law"]),  # law names (no module:Name imports)
    st.integers(1, 50),
    st.floats(1e-4, 1.0),
)


@given(
    name=st.sampled_from(_BASES[:3]),
    overrides=st.dictionaries(_OVERRIDE_KEYS, _OVERRIDE_VALUES, max_size=4),
)
def test_load_task_overrides_raise_only_config_errors(name, overrides):
    """load_task(name, **overrides) with any overrides (values of any type, dotted keys in
    any order) is a TaskSpec or an IlcError."""
    spec = _own_errors_only(load_task, name, where=("tasks/", "--set"), **overrides)
    assert spec is None or isinstance(spec, TaskSpec)


_TMP = Path(tempfile.mkdtemp(prefix="ilc_mj_props_"))  # generated task and data files
atexit.register(shutil.rmtree, _TMP, ignore_errors=True)


@given(
    content=st.one_of(st.binary(max_size=64), st.text(max_size=64).map(str.encode)),
    encoding=st.integers(0, 3),
)
def test_task_file_bytes_raise_only_config_errors(content, encoding):
    """A task file of any bytes (binary, Latin-1, UTF-16, TOML-ish text, deep nesting)
    loads or is an IlcError."""
    text = b'plant = "srv02_rigid"\ncontrol_timestep = 0.002\n' + content
    if encoding == 1:
        text = text.decode("utf-8", "replace").encode("utf-16")
    elif encoding == 2:
        text = "plant = 'srv02_rigid'\ntitle = 'caf\u00e9'\n".encode("latin-1") + content
    elif encoding == 3:
        text = b"a = " + b"[" * 2000 + content
    path = _TMP / "task.toml"
    path.write_bytes(text)
    spec = _own_errors_only(load_task, path, where=(str(_TMP),))
    assert spec is None or isinstance(spec, TaskSpec)


# --- --set parsing ------------------------------------------------------------------------


@given(items=st.lists(st.text(max_size=20), max_size=5))
def test_parse_set_raises_only_config_errors(items):
    """Any --set items give a dict of str keys or a ConfigError."""
    out = _own_errors_only(parse_set, items)
    assert out is None or all(isinstance(k, str) for k in out)


def _word(head: str, tail: str, max_tail: int) -> st.SearchStrategy[str]:
    """A character of ``head`` then up to ``max_tail`` of ``tail``: the strings of the regex
    ``[head][tail]{0,max_tail}``, cheaper to draw than ``st.from_regex``'s."""
    return st.builds(str.__add__, st.sampled_from(head), st.text(tail, max_size=max_tail))


_LOWER = string.ascii_lowercase + "_"
# [a-z_][a-z0-9_]{0,8}(\.[a-z_][a-z0-9_]{0,8}){0,2}: one to three dotted segments
_KEY = st.lists(_word(_LOWER, _LOWER + string.digits, 8), min_size=1, max_size=3).map(".".join)
_LETTERS = string.ascii_letters + "_"
_BARE_WORD = _word(_LETTERS, _LETTERS + string.digits + "./:-", 12)  # [A-Za-z_][A-Za-z0-9_./:-]{0,12}


@given(key=_KEY, value=st.one_of(st.integers(), st.floats(allow_nan=False), st.booleans()))
def test_parse_set_reads_toml_literals(key, value):
    """key=<TOML literal> gives back the key and the value of that literal."""
    text = {True: "true", False: "false"}[value] if isinstance(value, bool) else repr(value)
    if isinstance(value, float) and math.isinf(value):
        text = "inf" if value > 0 else "-inf"
    assert parse_set([f"{key}={text}"]) == {key: value}


@given(key=_KEY, word=_BARE_WORD)
def test_parse_set_bare_word_is_a_string(key, word):
    """key=word (not a TOML literal) is the string word; a TOML literal word keeps its value."""
    value = parse_set([f"{key}={word}"])[key]
    assert value == word or word in ("true", "false", "inf", "nan") or word.isdigit()


# --- trajectories ---------------------------------------------------------------------------

# Magnitudes a task can mean (1e-6 … 1e6 in its unit); beyond those, overflow is the loader's
# concern (test_load_task_overrides…), not the trajectory algebra's.
_NUM = st.one_of(st.floats(-1e6, 1e6), st.integers(-1000, 1000))
_POS = st.one_of(st.floats(1e-3, 1e3), st.integers(1, 100))
_BAD = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, True, "1.0", None, [], {}, 0, -1.0]),
    TOML_VALUES,
)


def _maybe_bad(good):
    """Mostly a good value, sometimes anything."""
    return st.one_of(good, good, good, _BAD)


def _table(kind: str, **fields):
    """A strategy for a trajectory table of ``kind``: each optional field may be absent."""
    return st.fixed_dictionaries(
        {"type": st.just(kind)}, optional={k: _maybe_bad(v) for k, v in fields.items()}
    )


def _samples_file(draw) -> str:
    n = draw(st.integers(0, 12))
    times = np.cumsum(draw(st.lists(st.floats(1e-3, 10.0), min_size=n, max_size=n)))
    values = draw(st.lists(st.floats(-1e3, 1e3), min_size=n, max_size=n))
    if draw(st.booleans()) and n > 2:
        times = times[::-1]  # not increasing
    path = _TMP / f"s{draw(st.integers(0, 3))}.csv"
    rows = ["t,y"] + [f"{t!r},{v!r}" for t, v in zip(times, values, strict=True)]
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return str(path)


@st.composite
def _samples_table(draw):
    table = {"type": "samples", "file": _samples_file(draw), "column": draw(st.sampled_from(["y", "t", "z"]))}
    optional = {
        "interpolation": st.sampled_from(["quintic", "cubic", "linear", 3]),
        "ends": st.sampled_from(["rest", "free", "x"]),
        "scale": _maybe_bad(_NUM),
        "offset": _maybe_bad(_NUM),
    }
    for key, strategy in optional.items():
        if draw(st.booleans()):
            table[key] = draw(strategy)
    return table


_SINE = _table("sine", amplitude=_NUM, frequency=_POS, omega=_POS, phase_deg=_NUM, offset=_NUM, fade_in=_POS)
_MULTI = st.integers(1, 3).flatmap(
    lambda n: _table(
        "multisine",
        amplitudes=st.lists(_NUM, min_size=n, max_size=n),
        frequencies=st.lists(_POS, min_size=n, max_size=n),
        omegas=st.lists(_POS, min_size=n, max_size=n),
        phases_deg=st.lists(_NUM, min_size=n, max_size=n),
        offset=_NUM,
        fade_in=_POS,
    )
)
_SIMPLE = st.one_of(
    _table("hold", value=_NUM),
    _SINE,
    _table("t5exp", gain=_NUM, rate=_POS),
    _table("step", before=_NUM, after=_NUM, at=_NUM),
    _MULTI,
    _table("minjerk", **{"from": _NUM, "to": _NUM, "at": _NUM, "duration": _POS}),
)


@st.composite
def _piecewise(draw):
    """A piecewise table: 1–3 segments, each but the last with a (mostly increasing) ``until``."""
    segments = [dict(s) for s in draw(st.lists(_SIMPLE, min_size=1, max_size=3))]
    bound = 0.0
    for seg in segments[:-1]:
        bound += draw(st.floats(0.0, 50.0))
        seg["until"] = draw(_maybe_bad(st.just(bound)))
    if draw(st.integers(0, 9)) == 0:
        segments[-1]["until"] = bound + 1.0  # the last segment has none
    return {"type": "piecewise", "segments": segments}


TRAJECTORY_TABLES = st.one_of(
    _SIMPLE,
    _piecewise(),
    _samples_table(),
    _table("nosuchtype", value=_NUM),
    TOML_VALUES,
)


@given(table=TRAJECTORY_TABLES, times=st.lists(st.floats(0.0, 1e3), min_size=1, max_size=5))
def test_trajectories_evaluate_finite_or_config_error(table, times):
    """Every trajectory type with generated parameters either is rejected (ConfigError) or
    evaluates to finite values and derivatives (orders 0, 1, 2) of the shape of t, at any
    time of a trial, a scalar t giving the same value as an array."""
    traj = _own_errors_only(
        references.build, table, "tasks/x.toml: reference.y", where=("tasks/x.toml: reference.y",)
    )
    if traj is None:
        return
    t = np.asarray(times)
    for order in (0, 1, 2):
        value = np.asarray(traj.evaluate(t, order))
        assert value.shape == t.shape
        assert np.all(np.isfinite(value)), (table, order, value)
        scalar = np.asarray(traj.evaluate(float(t[0]), order))
        assert scalar.shape == () and np.isclose(scalar, value[0], rtol=1e-12, atol=1e-12)


_A = st.floats(-10.0, 10.0)
_W = st.floats(0.05, 10.0)


@st.composite
def _smooth_tables(draw):
    """A valid table of a smooth type, of magnitudes whose differences keep their digits."""
    kind = draw(st.sampled_from(["hold", "sine", "sine_fade", "t5exp", "multisine", "minjerk"]))
    if kind == "hold":
        return {"type": "hold", "value": draw(_A)}
    if kind.startswith("sine"):
        table = {"type": "sine", "amplitude": draw(_A), "omega": draw(_W), "phase_deg": draw(_A) * 36}
        table["offset"] = draw(_A)
        if kind == "sine_fade":
            table["fade_in"] = draw(st.floats(0.5, 20.0))
        return table
    if kind == "t5exp":
        return {"type": "t5exp", "gain": draw(st.floats(-2.0, 2.0)), "rate": draw(st.floats(0.5, 4.0))}
    if kind == "multisine":
        n = draw(st.integers(1, 3))
        return {
            "type": "multisine",
            "amplitudes": draw(st.lists(_A, min_size=n, max_size=n)),
            "frequencies": draw(st.lists(st.floats(0.01, 1.0), min_size=n, max_size=n)),
        }
    return {
        "type": "minjerk",
        "from": draw(_A),
        "to": draw(_A),
        "at": draw(st.floats(0.0, 10.0)),
        "duration": draw(st.floats(0.5, 20.0)),
    }


def _near_kink(table, t, h):
    ends = []
    if table["type"] == "minjerk":
        ends = [table["at"], table["at"] + table["duration"]]
    if "fade_in" in table:
        ends.append(table["fade_in"])
    return any(abs(t - end) < h for end in ends)


@given(table=_smooth_tables(), t=st.floats(0.01, 50.0))
def test_trajectory_derivatives_match_finite_differences(table, t):
    """Orders 1 and 2 are the derivatives of order 0 (central differences), away from the
    ends of a minimum-jerk move or a fade-in (where the second derivative has a kink)."""
    traj = references.build(table, "x")
    assume(not _near_kink(table, t, 1e-3))
    h = 1e-4
    f = [float(traj.evaluate(t + k * h)) for k in (-1, 0, 1)]
    d1, d2 = float(traj.evaluate(t, 1)), float(traj.evaluate(t, 2))
    scale = max(1.0, *(abs(v) for v in f), abs(d1), abs(d2))
    fd1 = (f[2] - f[0]) / (2 * h)
    fd2 = (float(traj.evaluate(t + h, 1)) - float(traj.evaluate(t - h, 1))) / (2 * h)
    assert math.isclose(fd1, d1, abs_tol=1e-3 * scale), (table, t, fd1, d1)
    assert math.isclose(fd2, d2, abs_tol=1e-3 * scale), (table, t, fd2, d2)


# --- dead-zone and its inverses -------------------------------------------------------------

_BR = st.floats(0.0, 5.0)
_BL = st.floats(-5.0, 0.0)
_SLOPE = st.floats(0.05, 20.0)
_V = st.floats(-1e3, 1e3)


@given(b_r=_BR, b_l=_BL, m_r=_SLOPE, m_l=_SLOPE, v1=_V, v2=_V)
def test_deadzone_is_monotone_and_zero_in_the_gap(b_r, b_l, m_r, m_l, v1, v2):
    """DZ (eq. 3.61) is non-decreasing, 0 on [b_l, b_r], of the sign of v, and its scalar
    and array paths agree."""
    lo, hi = sorted((v1, v2))
    assert deadzone(lo, b_r, b_l, m_r, m_l) <= deadzone(hi, b_r, b_l, m_r, m_l)
    for v in (v1, v2):
        out = deadzone(v, b_r, b_l, m_r, m_l)
        if b_l <= v <= b_r:
            assert out == 0.0
        assert out == float(deadzone(np.array([v]), b_r, b_l, m_r, m_l)[0])
        assert np.sign(out) in (0.0, np.sign(v))


@given(b_r=_BR, b_l=_BL, m_r=_SLOPE, m_l=_SLOPE, u=_V)
def test_exact_inverse_is_a_right_inverse(b_r, b_l, m_r, m_l, u):
    """DZ(DZ⁻¹(u)) = u for every desired output u (eq. 3.62), and DZ⁻¹(u) is outside the gap."""
    v = float(deadzone_inverse(u, b_r, b_l, m_r, m_l))
    assert math.isclose(deadzone(v, b_r, b_l, m_r, m_l), u, rel_tol=1e-9, abs_tol=1e-9)
    if u > 0:
        assert v >= b_r
    elif u < 0:
        assert v <= b_l
    else:
        assert v == 0.0


@given(b_r=_BR, b_l=_BL, m_r=_SLOPE, m_l=_SLOPE, v=_V)
def test_exact_inverse_undoes_the_deadzone_outside_the_gap(b_r, b_l, m_r, m_l, v):
    """DZ⁻¹(DZ(v)) = v for every command v outside the gap [b_l, b_r]."""
    assume(v > b_r + 1e-9 or v < b_l - 1e-9)
    back = float(deadzone_inverse(deadzone(v, b_r, b_l, m_r, m_l), b_r, b_l, m_r, m_l))
    assert math.isclose(back, v, rel_tol=1e-9, abs_tol=1e-9)


@given(u1=_V, u2=_V, b_r=_BR, b_l=_BL, m_r=_SLOPE, m_l=_SLOPE)
def test_exact_inverse_is_monotone(u1, u2, b_r, b_l, m_r, m_l):
    lo, hi = sorted((u1, u2))
    assert deadzone_inverse(lo, b_r, b_l, m_r, m_l) <= deadzone_inverse(hi, b_r, b_l, m_r, m_l)


@given(
    b_r=_BR,
    b_l=_BL,
    m_r=_SLOPE,
    m_l=_SLOPE,
    eps0=st.floats(1e-3, 1.0),
    u=st.one_of(_V, st.floats(allow_nan=False)),
)
def test_smooth_inverse_tends_to_the_exact_one(b_r, b_l, m_r, m_l, eps0, u):
    """φ_r + φ_l = 1 with both in [0, 1] (eq. 3.64), for any finite u; with exact estimates
    ξ = [m_r, m_r b_r, m_l, m_l b_l] (eq. 3.71) the smooth inverse of eq. 3.63 equals the
    exact one wherever |u| ≫ ε₀, and DZ of it gives u back."""
    with np.errstate(over="ignore"):  # u/ε₀ may overflow to ±inf: tanh(±inf) = ±1
        phi_r, phi_l = (float(x) for x in smooth_weights(u, eps0))
    assert 0.0 <= phi_r <= 1.0 and 0.0 <= phi_l <= 1.0 and math.isclose(phi_r + phi_l, 1.0)
    assume(abs(u) <= 1e3)
    xi = [m_r, m_r * b_r, m_l, m_l * b_l]
    v = float(smooth_inverse(u, xi, eps0))
    assert math.isfinite(v)
    if abs(u) >= 40 * eps0:
        assert math.isclose(v, float(deadzone_inverse(u, b_r, b_l, m_r, m_l)), rel_tol=1e-9, abs_tol=1e-9)
        assert math.isclose(deadzone(v, b_r, b_l, m_r, m_l), u, rel_tol=1e-8, abs_tol=1e-8)


@given(
    v=st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=6),
    params=st.tuples(*(st.floats(allow_nan=True, allow_infinity=True) for _ in range(4))),
)
def test_deadzone_functions_never_raise(v, params):
    """The pure dead-zone functions take any floats (NaN, inf, out-of-range breakpoints)
    without raising: validating parameters is the loader's job, NaN controls the runner's."""
    with np.errstate(all="ignore"):
        deadzone(np.asarray(v), *params)
        for x in v:
            deadzone(x, *params)
        deadzone_inverse(np.asarray(v), *params)
        smooth_weights(np.asarray(v), 0.1)
        if all(p != 0 and math.isfinite(p) for p in params):
            smooth_inverse(np.asarray(v), params, 0.1)


# --- the CLI parser -------------------------------------------------------------------------

_TOKENS = st.one_of(
    st.sampled_from(
        [
            "list",
            "show",
            "run",
            "bench",
            "compare",
            "score",
            "report",
            "verify",
            "srv02_rigid/sine",
            "qdrone/x",
            "pd",
            "-c",
            "--controller",
            "--law",
            "-k",
            "--iterations",
            "--set",
            "gamma=0.5",
            "deadzone=false",
            "--out",
            "--rrd",
            "--quiet",
            "-q",
            "--quick",
            "--resume",
            "--tasks",
            "--controllers",
            "-j",
            "--jobs",
            "--alone",
            "--recording",
            "--debug",
            "--help",
            "-h",
            "--",
            "-",
            "0",
            "-1",
            "3",
            "",
            "--no-such-option",
        ]
    ),
    st.text(max_size=10),
    st.integers(-5, 20).map(str),
)


@pytest.fixture(scope="module")
def no_running():
    """Every ``ilc-mj`` sub-command replaced by a stub returning 0: what is tested is the
    parsing and validation of the arguments, not the runs."""
    patch = pytest.MonkeyPatch()
    for name in [n for n in vars(cli) if n.startswith("_cmd_") and callable(getattr(cli, n))]:
        patch.setattr(cli, name, lambda args: 0)
    # One parser (built after the stubs, so that it dispatches to them) for every case:
    # parse_args keeps no state in it, and building it was 9/10 of a case's time.
    parser = cli.build_parser()
    patch.setattr(cli, "build_parser", lambda: parser)
    yield
    patch.undo()


@settings(suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(argv=st.lists(_TOKENS, max_size=7))
def test_cli_arguments_exit_or_return_a_code(no_running, argv):
    """Any argv makes ``ilc-mj`` return a documented exit code or exit through argparse
    (SystemExit 0 for --help, 2 for a usage error), never raise anything else."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli.main(argv)
        except SystemExit as stop:
            assert stop.code in (0, 2, None), (argv, stop.code)
            return
    assert isinstance(code, int) and code in (0, 1, 2, 130, 143), (argv, code)
