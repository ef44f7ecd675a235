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
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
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
    check_keys(table, {"type", "amplitude", "frequency", "omega", "phase_deg", "offset"}, where)
    if ("frequency" in table) == ("omega" in table):
        raise ConfigError(where, "frequency", "give exactly one of 'frequency' (Hz) or 'omega' (rad/s)")
    if "frequency" in table:
        omega = 2.0 * math.pi * _number(table, "frequency", where, positive=True)
    else:
        omega = _number(table, "omega", where, positive=True)
    return Sine(
        amplitude=_number(table, "amplitude", where),
        omega=omega,
        phase=math.radians(_number(table, "phase_deg", where, 0.0)),
        offset=_number(table, "offset", where, 0.0),
    )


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


_BUILDERS: dict[str, Callable[[Mapping, str], Trajectory]] = {
    "hold": _build_hold,
    "sine": _build_sine,
    "t5exp": _build_t5exp,
    "step": _build_step,
    "piecewise": _build_piecewise,
}

TYPES = tuple(_BUILDERS)


def build(table: Any, where: str) -> Trajectory:
    """Builds a trajectory from its TOML table; ``where`` names it in error messages."""
    if isinstance(table, int | float) and not isinstance(table, bool):
        return Hold(float(table))  # a bare number is a constant
    if not isinstance(table, Mapping):
        raise ConfigError(where, "", f"must be a trajectory table or a number, got {table!r}")
    kind = table.get("type")
    if kind not in _BUILDERS:
        raise ConfigError(where, "type", f"unknown trajectory type {kind!r} (known: {', '.join(TYPES)})")
    return _BUILDERS[kind](table, where)
