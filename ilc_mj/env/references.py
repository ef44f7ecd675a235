"""Named trajectory types: references, open-loop inputs and disturbance signals.

Every trajectory is built from a TOML table ``{type = "...", <parameters>}`` by
:func:`build`; nothing is evaluated from strings. A trajectory is a frozen dataclass
with ``evaluate(t, order)`` returning the value (order 0) or its first or second time
derivative (order 1, 2) at the times ``t`` (s), analytically, in the unit of the channel
it drives (rad, m, V, N).

Types:

* ``hold``: ``value``.
* ``sine``: ``amplitude·sin(ω t + phase) + offset`` with exactly one of ``frequency``
  (Hz, ω = 2π·frequency) or ``omega`` (rad/s); ``phase_deg`` in degrees.
* ``t5exp``: ``gain · t⁵ · exp(−rate·t)`` (thesis eq. 4.72 with gain R = 2, rate 2).
* ``step``: ``before`` until ``at`` (s), then ``after``.
* ``piecewise``: ``segments``, a list of trajectory tables; every segment but the last
  has ``until`` (s, strictly increasing) and is active for ``t ≤ until``. Segments are
  evaluated at absolute time, as the thesis writes them (e.g. eq. 4.71).
* ``multisine``: ``Σ_j amplitudes[j]·sin(ω_j t + phase_j) + offset`` with exactly one of
  ``frequencies`` (Hz) or ``omegas`` (rad/s), lists as long as ``amplitudes``;
  ``phases_deg`` (default all 0). Phases of 90° (cosines) start it at zero velocity.
* ``fade_in`` (s, on ``sine`` and ``multisine``): the oscillation (not the offset) is
  multiplied by the minimum-jerk ramp from 0 to 1 over [0, fade_in], so the reference
  starts at rest at its offset, with zero velocity and acceleration. Every ILC trial
  starts at rest; a reference that moves at t = 0 leaves an error at the start of the
  trial that no learning removes (docs/limits.md).
* ``minjerk``: the minimum-jerk move from ``from`` to ``to`` over ``duration`` (s) starting
  at ``at`` (s, default 0): ``from + (to − from)·(10τ³ − 15τ⁴ + 6τ⁵)``, τ = (t − at)/duration,
  holding ``from`` before and ``to`` after; velocity and acceleration are 0 at both ends.
* ``samples``: a reference read from a data file (a measured trajectory), interpolated
  by a spline whose derivatives are those of the interpolant itself (analytic, consistent
  with its values). ``file``: a ``.csv`` (a header row naming the columns, then one row
  per sample; ``#`` lines are comments) or ``.npz`` (one 1-D array per column), relative
  to the task file it is named in (:func:`anchor_files`); ``column``: the values;
  ``time_column`` (default ``"t"``): the sample times (s), strictly increasing;
  ``interpolation``: ``"quintic"`` (default) or ``"cubic"``; ``ends``: ``"rest"``
  (default: zero velocity — and, quintic, zero acceleration — at the first and last
  sample, so that holding the end values outside the samples keeps the derivatives
  continuous) or ``"free"`` (not-a-knot ends: the spline follows the data to the ends,
  and the derivatives jump to 0 outside them); ``scale`` and ``offset`` map the file's
  unit onto the channel's (value·scale + offset). Outside the sampled times the first
  or last value is held.
"""

from __future__ import annotations

import csv
import math
import zipfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ilc_mj.errors import ConfigError
from ilc_mj.schema import check_keys


class Trajectory(Protocol):
    def evaluate(self, t: np.ndarray | float, order: int = 0) -> np.ndarray: ...


def _zeros_like(t: np.ndarray | float) -> np.ndarray:
    return np.zeros_like(np.asarray(t, dtype=float))


@dataclass(frozen=True)
class Hold:
    value: float = 0.0

    def evaluate(self, t, order=0):
        out = _zeros_like(t)
        return out + self.value if order == 0 else out


@dataclass(frozen=True)
class Sine:
    amplitude: float
    omega: float
    phase: float = 0.0
    offset: float = 0.0

    def evaluate(self, t, order=0):
        arg = self.omega * np.asarray(t, dtype=float) + self.phase
        if order == 0:
            return self.amplitude * np.sin(arg) + self.offset
        if order == 1:
            return self.amplitude * self.omega * np.cos(arg)
        return -self.amplitude * self.omega**2 * np.sin(arg)


@dataclass(frozen=True)
class T5Exp:
    gain: float
    rate: float

    def evaluate(self, t, order=0):
        t = np.asarray(t, dtype=float)
        a, b = self.gain, self.rate
        e = np.exp(-b * t)
        if order == 0:
            return a * t**5 * e
        if order == 1:
            return a * e * (5 * t**4 - b * t**5)
        return a * e * (20 * t**3 - 10 * b * t**4 + b**2 * t**5)


@dataclass(frozen=True)
class Piecewise:
    until: tuple[float, ...]
    segments: tuple[Trajectory, ...]

    def evaluate(self, t, order=0):
        t = np.asarray(t, dtype=float)
        # Segment index: the first whose `until` is >= t (t <= until belongs to it).
        index = np.searchsorted(np.asarray(self.until), t, side="left")
        out = np.zeros_like(t)
        for k, segment in enumerate(self.segments):
            mask = index == k
            if np.any(mask):
                out = np.where(mask, segment.evaluate(t, order), out)
        return out


@dataclass(frozen=True)
class MultiSine:
    """Σ_j a_j·sin(ω_j t + φ_j) + offset (amplitudes, rad/s, rad)."""

    amplitudes: tuple[float, ...]
    omegas: tuple[float, ...]
    phases: tuple[float, ...]
    offset: float = 0.0

    def evaluate(self, t, order=0):
        t = np.asarray(t, dtype=float)
        out = np.full_like(t, self.offset if order == 0 else 0.0)
        for a, w, p in zip(self.amplitudes, self.omegas, self.phases, strict=True):
            # d^n/dt^n sin(ωt + φ) = ω^n sin(ωt + φ + nπ/2)
            out = out + a * w**order * np.sin(w * t + p + order * math.pi / 2)
        return out


@dataclass(frozen=True)
class MinJerk:
    """The minimum-jerk move from ``start`` to ``stop`` over [at, at + duration] (s)."""

    start: float
    stop: float
    at: float
    duration: float

    def evaluate(self, t, order=0):
        tau = np.clip((np.asarray(t, dtype=float) - self.at) / self.duration, 0.0, 1.0)
        inside = (tau > 0.0) & (tau < 1.0)
        span = self.stop - self.start
        if order == 0:
            return self.start + span * tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
        if order == 1:
            rate = span / self.duration * 30.0 * tau**2 * (1.0 - tau) ** 2
        else:
            rate = span / self.duration**2 * 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
        return np.where(inside, rate, 0.0)


@dataclass(frozen=True)
class Samples:
    """A trajectory through data samples: the spline of ``degree`` (3 or 5) through
    (``times``, ``values``), with zero end derivatives when ``rest``; values scaled by
    ``scale`` and shifted by ``offset``; the end values held outside the samples.
    ``source`` names the file and column (messages, repr)."""

    source: str
    times: tuple[float, ...] = field(repr=False)
    values: tuple[float, ...] = field(repr=False)
    degree: int = 5
    rest: bool = True
    scale: float = 1.0
    offset: float = 0.0
    _spline: Any = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        from scipy.interpolate import make_interp_spline  # imported here: only data references need it

        rest = [(d, 0.0) for d in range(1, (self.degree + 1) // 2)]
        bc = (rest, rest) if self.rest else None
        spline = make_interp_spline(
            np.asarray(self.times), np.asarray(self.values), k=self.degree, bc_type=bc
        )
        object.__setattr__(self, "_spline", spline)

    def evaluate(self, t, order=0):
        t = np.asarray(t, dtype=float)
        first, last = self.times[0], self.times[-1]
        value = self._spline(np.clip(t, first, last), nu=order)
        if order == 0:
            return value * self.scale + self.offset
        return np.where((t >= first) & (t <= last), value * self.scale, 0.0)


@dataclass(frozen=True)
class FadeIn:
    """``offset + w(t)·signal(t)``, w the minimum-jerk ramp from 0 to 1 over [0, duration] (s)."""

    signal: Trajectory
    duration: float
    offset: float = 0.0

    def evaluate(self, t, order=0):
        ramp = MinJerk(0.0, 1.0, 0.0, self.duration)
        w, g = ramp.evaluate(t), self.signal.evaluate(t)
        if order == 0:
            return self.offset + w * g
        w1, g1 = ramp.evaluate(t, 1), self.signal.evaluate(t, 1)
        if order == 1:
            return w1 * g + w * g1
        return ramp.evaluate(t, 2) * g + 2.0 * w1 * g1 + w * self.signal.evaluate(t, 2)


def _faded(table: Mapping, where: str, build_zero_offset) -> Trajectory:
    """Returns the trajectory ``build_zero_offset(offset)`` makes, faded in over
    ``table['fade_in']`` s (offset kept outside the ramp) when the table has that key."""
    offset = _number(table, "offset", where, 0.0)
    if "fade_in" not in table:
        return build_zero_offset(offset)
    return FadeIn(build_zero_offset(0.0), _number(table, "fade_in", where, positive=True), offset)


def _number(
    table: Mapping, key: str, where: str, default: float | None = None, positive: bool = False
) -> float:
    if key not in table:
        if default is None:
            raise ConfigError(where, key, "is required")
        return default
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(where, key, f"must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ConfigError(where, key, f"must be > 0, got {value!r}")
    return float(value)


def _build_hold(table, where):
    check_keys(table, {"type", "value"}, where)
    return Hold(_number(table, "value", where, 0.0))


def _build_sine(table, where):
    check_keys(table, {"type", "amplitude", "frequency", "omega", "phase_deg", "offset", "fade_in"}, where)
    if ("frequency" in table) == ("omega" in table):
        raise ConfigError(where, "frequency", "give exactly one of 'frequency' (Hz) or 'omega' (rad/s)")
    if "frequency" in table:
        omega = 2.0 * math.pi * _number(table, "frequency", where, positive=True)
    else:
        omega = _number(table, "omega", where, positive=True)
    amplitude = _number(table, "amplitude", where)
    phase = math.radians(_number(table, "phase_deg", where, 0.0))
    return _faded(table, where, lambda offset: Sine(amplitude, omega, phase, offset))


def _build_t5exp(table, where):
    check_keys(table, {"type", "gain", "rate"}, where)
    return T5Exp(_number(table, "gain", where), _number(table, "rate", where, positive=True))


def _build_step(table, where):
    check_keys(table, {"type", "before", "after", "at"}, where)
    at = _number(table, "at", where, 0.0)
    return Piecewise(
        until=(at,),
        segments=(Hold(_number(table, "before", where, 0.0)), Hold(_number(table, "after", where))),
    )


def _build_piecewise(table, where):
    check_keys(table, {"type", "segments"}, where)
    segments = table.get("segments")
    if not isinstance(segments, list) or not segments:
        raise ConfigError(where, "segments", f"must be a non-empty list of tables, got {segments!r}")
    until: list[float] = []
    built: list[Trajectory] = []
    for k, seg in enumerate(segments):
        seg_where = f"{where}.segments[{k}]"
        if not isinstance(seg, Mapping):
            raise ConfigError(seg_where, "", f"must be a table, got {seg!r}")
        seg = dict(seg)
        last = k == len(segments) - 1
        if "until" in seg:
            if last:
                raise ConfigError(seg_where, "until", "the last segment has no 'until'")
            bound = _number(seg, "until", seg_where)
            if until and bound <= until[-1]:
                raise ConfigError(seg_where, "until", f"must increase, got {bound!r} after {until[-1]!r}")
            until.append(bound)
            del seg["until"]
        elif not last:
            raise ConfigError(seg_where, "until", "is required on every segment but the last")
        if seg.get("type") == "piecewise":
            raise ConfigError(seg_where, "type", "piecewise segments cannot nest")
        built.append(build(seg, seg_where))
    return Piecewise(until=tuple(until), segments=tuple(built))


def _numbers(table: Mapping, key: str, where: str, count: int | None = None, positive: bool = False):
    """Returns ``table[key]``, a non-empty list of finite numbers (``count`` of them if given)."""
    value = table.get(key)
    if not isinstance(value, list) or not value:
        raise ConfigError(where, key, f"must be a non-empty list of numbers, got {value!r}")
    if count is not None and len(value) != count:
        raise ConfigError(where, key, f"must have {count} entries, one per amplitude, got {len(value)}")
    return tuple(_number({key: v}, key, where, positive=positive) for v in value)


def _build_multisine(table, where):
    check_keys(
        table, {"type", "amplitudes", "frequencies", "omegas", "phases_deg", "offset", "fade_in"}, where
    )
    amplitudes = _numbers(table, "amplitudes", where)
    n = len(amplitudes)
    if ("frequencies" in table) == ("omegas" in table):
        raise ConfigError(where, "frequencies", "give exactly one of 'frequencies' (Hz) or 'omegas' (rad/s)")
    if "frequencies" in table:
        omegas = tuple(2.0 * math.pi * f for f in _numbers(table, "frequencies", where, n, positive=True))
    else:
        omegas = _numbers(table, "omegas", where, n, positive=True)
    phases = _numbers(table, "phases_deg", where, n) if "phases_deg" in table else (0.0,) * n
    radians = tuple(math.radians(p) for p in phases)
    return _faded(table, where, lambda offset: MultiSine(amplitudes, omegas, radians, offset))


def _build_minjerk(table, where):
    check_keys(table, {"type", "from", "to", "at", "duration"}, where)
    return MinJerk(
        start=_number(table, "from", where),
        stop=_number(table, "to", where),
        at=_number(table, "at", where, 0.0),
        duration=_number(table, "duration", where, positive=True),
    )


_DEGREES = {"cubic": 3, "quintic": 5}
_ENDS = ("rest", "free")


def _text(table: Mapping, key: str, where: str, default: str | None = None, choices=()) -> str:
    value = table.get(key, default)
    if value is None:
        raise ConfigError(where, key, "is required")
    if not isinstance(value, str) or not value:
        raise ConfigError(where, key, f"must be a non-empty string, got {value!r}")
    if choices and value not in choices:
        raise ConfigError(where, key, f"must be one of {', '.join(choices)}, got {value!r}")
    return value


def _read_csv(path: Path, where: str) -> dict[str, tuple[np.ndarray, list[str]]]:
    """Returns {column: (values, a label per sample)} of a CSV file with a header row."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            lines = [
                (n, line) for n, line in enumerate(f, 1) if line.strip() and not line.lstrip().startswith("#")
            ]
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(
            where, "file", f"cannot read {path}: {getattr(err, 'strerror', None) or err}"
        ) from None
    if not lines:
        raise ConfigError(where, "file", f"{path} has no header row")
    names = [name.strip() for name in next(csv.reader([lines[0][1]]))]
    if len(set(names)) != len(names) or not all(names):
        raise ConfigError(where, "file", f"{path}: the header must name every column once, got {names!r}")
    rows: list[list[float]] = []
    for n, line in lines[1:]:
        cells = next(csv.reader([line]))
        if len(cells) != len(names):
            raise ConfigError(
                where, "file", f"{path} line {n}: {len(cells)} values, the header names {len(names)}"
            )
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            raise ConfigError(where, "file", f"{path} line {n}: not a number in {line.strip()!r}") from None
    data = np.asarray(rows, dtype=float).reshape(len(rows), len(names))
    labels = [f"line {n}" for n, _ in lines[1:]]
    return {name: (data[:, j], labels) for j, name in enumerate(names)}


def _read_npz(path: Path, where: str) -> dict[str, tuple[np.ndarray, list[str]]]:
    """Returns {column: (values, a label per sample)} of an .npz file of 1-D arrays."""
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: np.asarray(archive[name]) for name in archive.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise ConfigError(
            where, "file", f"cannot read {path}: {getattr(err, 'strerror', None) or err}"
        ) from None
    out = {}
    for name, array in arrays.items():
        if array.ndim != 1 or not np.issubdtype(array.dtype, np.number):
            raise ConfigError(
                where,
                "file",
                f"{path}: array {name!r} must be 1-D and numeric, got {array.dtype} {array.shape}",
            )
        out[name] = (array.astype(float), [f"index {k}" for k in range(array.size)])
    return out


def _build_samples(table, where):
    check_keys(
        table, {"type", "file", "column", "time_column", "interpolation", "ends", "scale", "offset"}, where
    )
    path = Path(_text(table, "file", where))
    column = _text(table, "column", where)
    time_column = _text(table, "time_column", where, "t")
    degree = _DEGREES[_text(table, "interpolation", where, "quintic", tuple(_DEGREES))]
    ends = _text(table, "ends", where, "rest", _ENDS)
    readers = {".csv": _read_csv, ".npz": _read_npz}
    if path.suffix.lower() not in readers:
        raise ConfigError(where, "file", f"must be a .csv or .npz file, got {str(path)!r}")
    columns = readers[path.suffix.lower()](path, where)
    for key, name in (("time_column", time_column), ("column", column)):
        if name not in columns:
            known = ", ".join(columns) or "none"
            raise ConfigError(where, key, f"no column {name!r} in {path} (columns: {known})")
    (t, labels), (y, _) = columns[time_column], columns[column]
    if t.size != y.size:
        raise ConfigError(
            where, "column", f"{column!r} has {y.size} samples, {time_column!r} {t.size} in {path}"
        )
    if t.size < degree + 1:
        raise ConfigError(
            where,
            "file",
            f"{path}: a {degree}-degree spline needs {degree + 1} samples or more, got {t.size}",
        )
    for key, name, values in (("time_column", time_column, t), ("column", column, y)):
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            k = int(bad[0])
            raise ConfigError(
                where, key, f"{name!r} in {path} is not finite at {labels[k]}: {float(values[k])!r}"
            )
    step = np.flatnonzero(np.diff(t) <= 0)
    if step.size:
        k = int(step[0]) + 1
        raise ConfigError(
            where,
            "time_column",
            f"{time_column!r} in {path} must increase strictly: "
            f"{float(t[k])!r} at {labels[k]} after {float(t[k - 1])!r}",
        )
    return Samples(
        source=f"{path}:{column}",
        times=tuple(t.tolist()),
        values=tuple(y.tolist()),
        degree=degree,
        rest=ends == "rest",
        scale=_number(table, "scale", where, 1.0),
        offset=_number(table, "offset", where, 0.0),
    )


_BUILDERS: dict[str, Callable[[Mapping, str], Trajectory]] = {
    "hold": _build_hold,
    "sine": _build_sine,
    "t5exp": _build_t5exp,
    "step": _build_step,
    "piecewise": _build_piecewise,
    "multisine": _build_multisine,
    "minjerk": _build_minjerk,
    "samples": _build_samples,
}

TYPES = tuple(_BUILDERS)


def build(table: Any, where: str) -> Trajectory:
    """Builds a trajectory from its TOML table; ``where`` names it in error messages."""
    if isinstance(table, int | float) and not isinstance(table, bool):
        if not math.isfinite(table):  # the loader's words for a signal that is not finite
            raise ConfigError(where, "", f"its value is not finite at t = 0 s: {table!r}")
        return Hold(float(table))  # a bare number is a constant
    if not isinstance(table, Mapping):
        raise ConfigError(where, "", f"must be a trajectory table or a number, got {table!r}")
    kind = table.get("type")
    if not isinstance(kind, str) or kind not in _BUILDERS:  # a list or table is no type name
        raise ConfigError(where, "type", f"unknown trajectory type {kind!r} (known: {', '.join(TYPES)})")
    return _BUILDERS[kind](table, where)


def anchor_files(table: Any, base: Path) -> Any:
    """Returns a copy of a task table in which every ``samples`` trajectory's relative
    ``file`` is joined to ``base`` (the directory of the task file that names it), so that
    the file is found whatever the working directory."""
    if isinstance(table, Mapping):
        out = {k: anchor_files(v, base) for k, v in table.items()}
        name = out.get("file")
        if out.get("type") == "samples" and isinstance(name, str) and not Path(name).is_absolute():
            out["file"] = str(Path(base) / name)
        return out
    if isinstance(table, list):
        return [anchor_files(v, base) for v in table]
    return table
