"""Trial-varying conditions: what makes one trial differ from the next (measurement noise,
non-repetitive disturbances, initial-state error, plant variation), declared in a task's
``[conditions]`` table, and the per-trial draw of each.

The default (no ``[conditions]``, or every effect zero) is the identically reset,
noise-free trial: :func:`parse_conditions` then returns None and nothing here runs.

Seeding. A trial's draw is a pure function of the task, the seed and the trial's number:
every effect has its own random stream, ``SeedSequence(seed, spawn_key=(trial, probe,
effect id))`` with the effect id a CRC-32 of its name (``noise:servo_angle``,
``random_force:qdrone`` …). So trial k draws the same whatever ran before it (a resumed or
re-run bench agrees), a probe trial (an extra experiment between iterations, ``probe`` ≥ 1)
draws its own without shifting the iterations', and adding one effect leaves the draws of
the others as they were. Iterations are numbered from 1 (``probe`` 0).

Keys (all optional; units those of the output, actuator, body or joint named):

* ``seed`` (int ≥ 0).
* ``noise.<output>``: a number (the std, white) or a table ``std`` (Gaussian, per sample),
  ``rate_std`` (on ẏ, units/s), ``bandwidth_hz`` (0: white; > 0: a 4th-order Butterworth
  low-pass of white noise at this cut-off, scaled so its std is ``std``), ``rate``
  (``"sensor"``, the default: ẏ is a sensor of its own, noisy by ``rate_std`` alone;
  ``"difference"``: ẏ is computed from the noisy samples of y, as a velocity estimated from
  an encoder is, so it carries the backward difference (n_k − n_{k−1})/Δ of y's noise, and
  ``rate_std`` must be 0).
* ``disturbances.amplitude`` a ∈ [0, 1]: each of the task's time-varying disturbances
  (``input``, ``force``) scaled by U[1 − a, 1 + a] per trial; ``disturbances.delay`` d (s):
  its time axis shifted by U[−d, d] (the phase of a periodic one).
* ``random_input.<actuator>`` / ``random_force.<body>``: a number (std, white) or a table
  ``std``, ``bandwidth_hz``: a random signal added to the actuator's command (after the
  dead-zone, as an ``input`` disturbance) or a world-frame force (N) on the body, each
  axis x, y, z its own.
* ``initial_state.<joint>`` (its qpos units; a free joint: its position x, y, z, m) the
  std of a Gaussian offset, or with ``initial_state.distribution = "uniform"`` the
  half-width of a uniform one.
* ``plant.mass.<body>`` x ∈ [0, 1): the body's mass and inertia × U[1 − x, 1 + x];
  ``plant.gain.<actuator>``: the actuator's output (gain and bias) × U[1 − x, 1 + x].
"""

from __future__ import annotations

import dataclasses
import functools
import math
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from ilc_mj.errors import ConfigError
from ilc_mj.plants import plant_module
from ilc_mj.schema import bounds, check_keys, from_table

if TYPE_CHECKING:
    from ilc_mj.env.spec import TaskSpec

#: the order of the band-limiting Butterworth low-pass (−80 dB/decade beyond the cut-off)
FILTER_ORDER = 4
#: cut-off periods of white noise run through the filter before the samples kept, so the
#: kept part is stationary (the filter's start-up transient has died out)
WARMUP_PERIODS = 10
#: the joint types an initial-state error applies to, and how many qpos entries it moves
_JOINT_WIDTH = {int(mujoco.mjtJoint.mjJNT_HINGE): 1, int(mujoco.mjtJoint.mjJNT_SLIDE): 1}
_FREE = int(mujoco.mjtJoint.mjJNT_FREE)
DISTRIBUTIONS = ("normal", "uniform")
#: where a noisy output's rate ẏ comes from (``noise.<output>.rate``): its own sensor, or the
#: backward difference of the noisy samples of y (a velocity estimated from an encoder)
RATE_SOURCES = ("sensor", "difference")
_TOP = {"seed", "noise", "disturbances", "random_input", "random_force", "initial_state", "plant"}


@dataclass(frozen=True)
class NoiseSpec:
    """Measurement noise on one tracked output (output units)."""

    std: float = field(default=0.0, metadata=bounds(lo=0.0, doc="Gaussian std per sample"))
    rate_std: float = field(default=0.0, metadata=bounds(lo=0.0, doc="on its rate ẏ (units/s)"))
    bandwidth_hz: float = field(default=0.0, metadata=bounds(lo=0.0, doc="0: white"))
    rate: str = "sensor"  # RATE_SOURCES: ẏ from a sensor of its own, or differenced from y

    @property
    def differenced(self) -> bool:
        """Returns whether ẏ's noise is the backward difference of y's (``rate = "difference"``)."""
        return self.rate == "difference" and self.std > 0


@dataclass(frozen=True)
class RandomSignalSpec:
    """A random signal with a spectrum: Gaussian, white or band-limited (actuator units, N)."""

    std: float = field(default=0.0, metadata=bounds(lo=0.0))
    bandwidth_hz: float = field(default=0.0, metadata=bounds(lo=0.0, doc="0: white"))


@dataclass(frozen=True)
class DisturbanceVariation:
    """The task's time-varying disturbances made non-repetitive: a per-trial amplitude factor
    U[1 − amplitude, 1 + amplitude] and a time shift U[−delay, delay] (s)."""

    amplitude: float = field(default=0.0, metadata=bounds(lo=0.0, hi=1.0))
    delay: float = field(default=0.0, metadata=bounds(lo=0.0, doc="s"))


@dataclass(frozen=True)
class InitialStateSpec:
    """Initial-state error: per joint the std (``normal``) or half-width (``uniform``) of an
    offset added to the plant's initial qpos; ``widths`` how many qpos entries it moves
    (1 for a hinge or slide, 3 for a free joint's position)."""

    offsets: Mapping[str, float] = field(default_factory=dict)
    widths: Mapping[str, int] = field(default_factory=dict)
    distribution: str = "normal"


@dataclass(frozen=True)
class PlantVariationSpec:
    """Relative plant variation drawn per trial, uniform ±: body masses (with their
    inertia), actuator gains."""

    mass: Mapping[str, float] = field(default_factory=dict)
    gain: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class ConditionsSpec:
    """A task's trial-varying conditions (module docstring); only effects that are on."""

    seed: int = 0
    noise: Mapping[str, NoiseSpec] = field(default_factory=dict)
    disturbances: DisturbanceVariation = DisturbanceVariation()
    random_input: Mapping[str, RandomSignalSpec] = field(default_factory=dict)
    random_force: Mapping[str, RandomSignalSpec] = field(default_factory=dict)
    initial_state: InitialStateSpec = InitialStateSpec()
    plant: PlantVariationSpec = PlantVariationSpec()

    @property
    def active(self) -> bool:
        """Returns whether any effect is on (else the trials are identically reset)."""
        d = self.disturbances
        return bool(
            self.noise
            or d.amplitude
            or d.delay
            or self.random_input
            or self.random_force
            or self.initial_state.offsets
            or self.plant.mass
            or self.plant.gain
        )

    @property
    def has_noise(self) -> bool:
        """Returns whether some output has measurement noise (on y)."""
        return any(n.std > 0 for n in self.noise.values())

    @property
    def has_rate_noise(self) -> bool:
        """Returns whether some output has noise on its rate ẏ."""
        return any(n.rate_std > 0 or n.differenced for n in self.noise.values())


def describe(spec: ConditionsSpec | None) -> dict[str, Any]:
    """Returns the conditions as JSON-ready data (what a saved run records); {} for none."""
    if spec is None:
        return {}

    def plain(value):
        if dataclasses.is_dataclass(value):
            return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        if isinstance(value, Mapping):
            return {k: plain(v) for k, v in value.items()}
        return value

    out = plain(spec)
    d, init, plant = spec.disturbances, spec.initial_state, spec.plant
    off = {
        "noise": not spec.noise,
        "disturbances": not (d.amplitude or d.delay),
        "random_input": not spec.random_input,
        "random_force": not spec.random_force,
        "initial_state": not init.offsets,
        "plant": not (plant.mass or plant.gain),
    }
    return {k: v for k, v in out.items() if not off.get(k, False)}


# --- parsing ---------------------------------------------------------------------------


def _number(
    value: Any, where: str, key: str, lo: float = 0.0, hi: float | None = None, open_hi=False
) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(where, key, f"must be a finite number, got {value!r}")
    if value < lo or (hi is not None and (value > hi or (open_hi and value == hi))):
        top = "" if hi is None else f" and {'<' if open_hi else '<='} {hi}"
        raise ConfigError(where, key, f"must be >= {lo}{top}, got {value!r}")
    return float(value)


def _names(table: Any, where: str, key: str, known: tuple[str, ...], what: str) -> Mapping[str, Any]:
    if not isinstance(table, Mapping):
        raise ConfigError(where, key, f"must be a table of {what} names, got {table!r}")
    for name in table:
        if name not in known:
            raise ConfigError(where, f"{key}.{name}", f"unknown {what} {name!r} (known: {', '.join(known)})")
    return table


def _band(value: Any, cls, where: str, key: str, nyquist: float):
    """A number (the std, white) or a table of ``cls``; the bandwidth below Nyquist."""
    if isinstance(value, Mapping):
        spec = from_table(cls, value, where, key)
    else:
        spec = cls(std=_number(value, where, key))
    if spec.bandwidth_hz >= nyquist:
        raise ConfigError(
            where,
            f"{key}.bandwidth_hz",
            f"must be below the Nyquist frequency 1/(2Δ) = {nyquist:g} Hz, got {spec.bandwidth_hz!r}",
        )
    return spec


def _joint_widths(plant: str, options) -> dict[str, int]:
    """Returns the joints an initial-state error may name, with the qpos entries each moves."""
    model = plant_module(plant).build_model(options)
    out = {}
    for j in range(model.njnt):
        kind = int(model.jnt_type[j])
        if kind in _JOINT_WIDTH or kind == _FREE:
            out[model.joint(j).name] = 3 if kind == _FREE else _JOINT_WIDTH[kind]
    return out


def parse_conditions(
    table: Any, where: str, plant: str, options, control_timestep: float
) -> ConditionsSpec | None:
    """Validates a task's ``[conditions]`` table; returns its :class:`ConditionsSpec`, or None
    when no effect is on (the default, identically reset trials). ``options`` is the plant's
    ``ModelOptions`` (its joints are read from the model built with them)."""
    if table is None:
        return None
    if not isinstance(table, Mapping):
        raise ConfigError(where, "conditions", f"must be a table, got {table!r}")
    check_keys(table, _TOP, where, "conditions")
    module = plant_module(plant)
    nyquist = 0.5 / control_timestep
    seed = table.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(where, "conditions.seed", f"must be an integer >= 0, got {seed!r}")

    noise = {}
    for name, value in _names(
        table.get("noise", {}), where, "conditions.noise", module.OUTPUTS, "output"
    ).items():
        spec = _band(value, NoiseSpec, where, f"conditions.noise.{name}", nyquist)
        key = f"conditions.noise.{name}.rate"
        if spec.rate not in RATE_SOURCES:
            raise ConfigError(where, key, f"must be one of {', '.join(RATE_SOURCES)}, got {spec.rate!r}")
        if spec.rate == "difference" and spec.rate_std > 0:
            raise ConfigError(where, key, "a differenced rate carries y's noise: give rate_std = 0")
        if spec.std > 0 or spec.rate_std > 0:
            noise[name] = spec

    variation = from_table(DisturbanceVariation, table.get("disturbances"), where, "conditions.disturbances")

    def signals(key: str, known: tuple[str, ...], what: str) -> dict[str, RandomSignalSpec]:
        out = {}
        for name, value in _names(table.get(key, {}), where, f"conditions.{key}", known, what).items():
            spec = _band(value, RandomSignalSpec, where, f"conditions.{key}.{name}", nyquist)
            if spec.std > 0:
                out[name] = spec
        return out

    random_input = signals("random_input", module.ACTUATORS, "actuator")
    random_force = signals("random_force", module.BODIES, "body")

    init = table.get("initial_state", {})
    if not isinstance(init, Mapping):
        raise ConfigError(where, "conditions.initial_state", f"must be a table, got {init!r}")
    distribution = init.get("distribution", "normal")
    if distribution not in DISTRIBUTIONS:
        raise ConfigError(
            where,
            "conditions.initial_state.distribution",
            f"must be one of {', '.join(DISTRIBUTIONS)}, got {distribution!r}",
        )
    offsets = {k: v for k, v in init.items() if k != "distribution"}
    widths: dict[str, int] = {}
    if offsets:
        joints = _joint_widths(plant, options)
        _names(offsets, where, "conditions.initial_state", tuple(joints), "joint")
        offsets = {k: _number(v, where, f"conditions.initial_state.{k}") for k, v in offsets.items()}
        offsets = {k: v for k, v in offsets.items() if v > 0}
        widths = {k: joints[k] for k in offsets}

    plant_table = table.get("plant", {})
    if not isinstance(plant_table, Mapping):
        raise ConfigError(where, "conditions.plant", f"must be a table, got {plant_table!r}")
    check_keys(plant_table, {"mass", "gain"}, where, "conditions.plant")
    varied = {}
    for key, known, what in (("mass", module.BODIES, "body"), ("gain", module.ACTUATORS, "actuator")):
        entries = _names(plant_table.get(key, {}), where, f"conditions.plant.{key}", known, what)
        values = {
            n: _number(v, where, f"conditions.plant.{key}.{n}", hi=1.0, open_hi=True)
            for n, v in entries.items()
        }
        varied[key] = MappingProxyType({n: v for n, v in values.items() if v > 0})

    spec = ConditionsSpec(
        seed=seed,
        noise=MappingProxyType(noise),
        disturbances=variation,
        random_input=MappingProxyType(random_input),
        random_force=MappingProxyType(random_force),
        initial_state=InitialStateSpec(MappingProxyType(offsets), MappingProxyType(widths), distribution),
        plant=PlantVariationSpec(**varied),
    )
    return spec if spec.active else None


# --- the draw --------------------------------------------------------------------------


@dataclass(frozen=True)
class TrialDraw:
    """What one trial draws, on the task's sample grid t_k = k·Δ, k = 0 … N (arrays
    (N + 1, …)); an effect that is off is None or empty.

    ``noise``, ``noise_rate`` (N + 1, n_outputs): added to y and ẏ where the law sees them.
    ``inputs`` (N + 1,) per ``input`` disturbance and ``forces`` (N + 1, 3) per ``force``
    disturbance, in task order: the task's tables scaled by ``scale`` and shifted by
    ``delay`` (one of each per disturbance of the task, 1.0 and 0.0 for the others), or
    None when they do not vary. ``random_input`` (actuator, (N + 1,)), ``random_force``
    (body, (N + 1, 3)); ``initial_state`` (joint, qpos offsets); ``mass`` (body, factor),
    ``gain`` (actuator, factor).
    """

    trial: int
    probe: int
    noise: np.ndarray | None = None
    noise_rate: np.ndarray | None = None
    scale: tuple[float, ...] = ()
    delay: tuple[float, ...] = ()
    inputs: tuple[np.ndarray, ...] | None = None
    forces: tuple[np.ndarray, ...] | None = None
    random_input: tuple[tuple[str, np.ndarray], ...] = ()
    random_force: tuple[tuple[str, np.ndarray], ...] = ()
    initial_state: tuple[tuple[str, np.ndarray], ...] = ()
    mass: tuple[tuple[str, float], ...] = ()
    gain: tuple[tuple[str, float], ...] = ()


def effect_rng(seed: int, trial: int, probe: int, effect: str) -> np.random.Generator:
    """Returns the random stream of one effect in one trial (module docstring)."""
    key = (int(trial), int(probe), zlib.crc32(effect.encode()))
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=key))


@functools.lru_cache(maxsize=32)
def _lowpass(bandwidth_hz: float, dt: float) -> tuple[np.ndarray, int, float]:
    """Returns (the Butterworth low-pass in second-order sections, the warm-up in samples,
    the std of its output for unit white noise: √Σh² of its impulse response)."""
    # imported here: scipy.signal costs ~0.9 s at start-up, in every process that imports
    # the environment, and only band-limited noise needs it
    from scipy import signal

    sos = signal.butter(FILTER_ORDER, bandwidth_hz, btype="low", fs=1.0 / dt, output="sos")
    warm = math.ceil(WARMUP_PERIODS / (bandwidth_hz * dt))
    impulse = np.zeros(4 * warm)
    impulse[0] = 1.0
    h = signal.sosfilt(sos, impulse)
    return sos, warm, float(np.sqrt(np.sum(h * h)))


def band_limited(
    rng: np.random.Generator, n: int, std: float, bandwidth_hz: float, dt: float, width: int | None = None
) -> np.ndarray:
    """Returns n samples (n,) or (n, width) of zero-mean Gaussian noise of std ``std``, white
    (``bandwidth_hz`` 0) or band-limited: white noise through a Butterworth low-pass at
    ``bandwidth_hz`` (Hz, below 1/(2·dt)), started :data:`WARMUP_PERIODS` cut-off periods
    early, and scaled by the filter's theoretical output std."""
    shape = (n,) if width is None else (n, width)
    if bandwidth_hz <= 0:
        return std * rng.standard_normal(shape)
    sos, warm, unit = _lowpass(float(bandwidth_hz), float(dt))
    white = rng.standard_normal((warm + n, *shape[1:]))
    from scipy import signal  # imported here: see _lowpass

    return signal.sosfilt(sos, white, axis=0)[warm:] * (std / unit)


def _uniform_factor(rng: np.random.Generator, x: float) -> float:
    return float(rng.uniform(1.0 - x, 1.0 + x))


def disturbance_tables(task: TaskSpec, scale, delay) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """Returns the task's ``input`` tables (N + 1,) and ``force`` tables (N + 1, 3) in task
    order, each disturbance j scaled by ``scale[j]`` and evaluated at t_k − ``delay[j]``."""
    grid = np.arange(task.horizon_steps + 1) * task.control_timestep
    inputs, forces = [], []
    for j, d in enumerate(task.disturbances):
        t = grid - delay[j] if delay[j] else grid
        if d.type == "input":
            inputs.append(scale[j] * d.signals["signal"].evaluate(t))
        elif d.type == "force":
            axes = [d.signals[a].evaluate(t) if a in d.signals else np.zeros_like(t) for a in "xyz"]
            forces.append(scale[j] * np.stack(axes, axis=1))
    return tuple(inputs), tuple(forces)


def trial_draw(task: TaskSpec, trial: int, probe: int = 0) -> TrialDraw:
    """Returns trial ``trial``'s draw (iterations from 1; ``probe`` ≥ 1 for the probe-th
    extra experiment after it) of the task's conditions: a pure function of the task, the
    seed, ``trial`` and ``probe``. A task without conditions draws nothing."""
    spec = task.conditions
    if spec is None:
        return TrialDraw(trial, probe)
    n, dt, seed = task.horizon_steps + 1, task.control_timestep, spec.seed

    def rng(effect: str) -> np.random.Generator:
        return effect_rng(seed, trial, probe, effect)

    noise = rate = None
    if spec.has_noise or spec.has_rate_noise:
        columns = {"noise": [], "noise_rate": []}
        for name in task.outputs:
            ns = spec.noise.get(name, NoiseSpec())
            if ns.differenced:
                # one sample before t_0 too, so ẏ's noise at t_0 is a difference like the rest
                n_y = band_limited(rng(f"noise:{name}"), n + 1, ns.std, ns.bandwidth_hz, dt)
                columns["noise"].append(n_y[1:])
                columns["noise_rate"].append(np.diff(n_y) / dt)
                continue
            for kind, std in (("noise", ns.std), ("noise_rate", ns.rate_std)):
                columns[kind].append(
                    band_limited(rng(f"{kind}:{name}"), n, std, ns.bandwidth_hz, dt)
                    if std > 0
                    else np.zeros(n)
                )
        noise = np.stack(columns["noise"], axis=1) if spec.has_noise else None
        rate = np.stack(columns["noise_rate"], axis=1) if spec.has_rate_noise else None

    var = spec.disturbances
    scale, delay, inputs, forces = (), (), None, None
    varying = [d.type in ("input", "force") for d in task.disturbances]
    if (var.amplitude or var.delay) and any(varying):
        scale = tuple(
            _uniform_factor(rng(f"disturbance_amplitude:{j}"), var.amplitude) if v and var.amplitude else 1.0
            for j, v in enumerate(varying)
        )
        delay = tuple(
            float(rng(f"disturbance_delay:{j}").uniform(-var.delay, var.delay)) if v and var.delay else 0.0
            for j, v in enumerate(varying)
        )
        inputs, forces = disturbance_tables(task, scale, delay)

    random_input = tuple(
        (a, band_limited(rng(f"random_input:{a}"), n, s.std, s.bandwidth_hz, dt))
        for a, s in spec.random_input.items()
    )
    random_force = tuple(
        (b, band_limited(rng(f"random_force:{b}"), n, s.std, s.bandwidth_hz, dt, width=3))
        for b, s in spec.random_force.items()
    )
    init = spec.initial_state
    offsets = []
    for joint, value in init.offsets.items():
        r, w = rng(f"initial_state:{joint}"), init.widths[joint]
        offsets.append(
            (
                joint,
                value * r.standard_normal(w)
                if init.distribution == "normal"
                else r.uniform(-value, value, w),
            )
        )
    return TrialDraw(
        trial=trial,
        probe=probe,
        noise=noise,
        noise_rate=rate,
        scale=scale,
        delay=delay,
        inputs=inputs,
        forces=forces,
        random_input=random_input,
        random_force=random_force,
        initial_state=tuple(offsets),
        mass=tuple((b, _uniform_factor(rng(f"mass:{b}"), x)) for b, x in spec.plant.mass.items()),
        gain=tuple((a, _uniform_factor(rng(f"gain:{a}"), x)) for a, x in spec.plant.gain.items()),
    )


# --- plant variation on a model --------------------------------------------------------


def vary_model(model: mujoco.MjModel, draw: TrialDraw) -> list[tuple[np.ndarray, Any, np.ndarray]]:
    """Scales the drawn bodies' mass and inertia and the drawn actuators' output (gain and
    bias, as an ``actuator_gain`` disturbance does) in ``model``, in place; returns what
    :func:`restore_model` needs to put the nominal values back bitwise."""
    saved: list[tuple[np.ndarray, Any, np.ndarray]] = []

    def scale(array: np.ndarray, index, factor: float) -> None:
        saved.append((array, index, np.array(array[index], copy=True)))
        array[index] = array[index] * factor

    for body, factor in draw.mass:
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        scale(model.body_mass, b, factor)
        scale(model.body_inertia, b, factor)
    for act, factor in draw.gain:
        a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, act)
        scale(model.actuator_gainprm, (a, 0), factor)
        scale(model.actuator_biasprm, a, factor)
    return saved


def restore_model(saved: list[tuple[np.ndarray, Any, np.ndarray]]) -> None:
    """Writes back the nominal values :func:`vary_model` saved (latest first)."""
    for array, index, value in reversed(saved):
        array[index] = value


def format_conditions(spec: ConditionsSpec | None) -> list[str]:
    """Returns what ``ilc-mj show`` prints of a task's conditions, one effect a line."""
    if spec is None:
        return ["none: every trial identically reset, noise-free"]

    def band(bw: float) -> str:
        return "white" if bw == 0 else f"band-limited to {bw:g} Hz"

    lines = [f"seed {spec.seed}: each trial's draw from the seed and its number"]
    for name, n in spec.noise.items():
        parts = [f"std {n.std:g}"] + ([f"rate std {n.rate_std:g}/s"] if n.rate_std else [])
        parts += ["rate differenced from y"] if n.differenced else []
        lines.append(f"noise.{name}: {', '.join(parts)}, {band(n.bandwidth_hz)}")
    d = spec.disturbances
    if d.amplitude or d.delay:
        lines.append(
            f"disturbances: amplitude × U[{1 - d.amplitude:g}, {1 + d.amplitude:g}], "
            f"delay U[−{d.delay:g}, {d.delay:g}] s per trial (input and force disturbances)"
        )
    for key, what in (("random_input", ""), ("random_force", " per axis (N)")):
        for name, r in getattr(spec, key).items():
            lines.append(f"{key}.{name}: std {r.std:g}{what}, {band(r.bandwidth_hz)}")
    init = spec.initial_state
    for joint, value in init.offsets.items():
        how = f"N(0, {value:g}²)" if init.distribution == "normal" else f"U[−{value:g}, {value:g}]"
        lines.append(f"initial_state.{joint}: + {how} per qpos entry ({init.widths[joint]})")
    for key, what in (("mass", "mass and inertia"), ("gain", "output")):
        for name, x in getattr(spec.plant, key).items():
            lines.append(f"plant.{key}.{name}: {what} × U[{1 - x:g}, {1 + x:g}]")
    return lines
