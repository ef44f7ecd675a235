"""The validated task: frozen dataclasses that ``ilc_mj.config.load_task`` builds from a task
file and the environment reads. Times in s, angles in rad, lengths in m."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ilc_mj.env import references
from ilc_mj.schema import bounds


@dataclass(frozen=True)
class DeadZoneSpec:
    """The actuator dead-zone DZ(v) of eq. 3.61 on the named actuators (b_l ≤ 0 ≤ b_r, slopes
    > 0); the field defaults are the benchmark's measured SRV02 breakpoints
    (docs/conventions.md §3, §8)."""

    actuators: tuple[str, ...]
    b_r: float = field(default=0.28, metadata=bounds(lo=0.0, doc="right breakpoint (V)"))
    b_l: float = field(default=-0.10, metadata=bounds(hi=0.0, doc="left breakpoint (V)"))
    m_r: float = field(default=1.0, metadata=bounds(lo=0.0, lo_open=True, doc="right slope"))
    m_l: float = field(default=0.85, metadata=bounds(lo=0.0, lo_open=True, doc="left slope"))
    enabled: bool = True


@dataclass(frozen=True)
class SensingSpec:
    """Measurement effects applied to the observed output."""

    encoder_counts: int | None = field(default=None, metadata=bounds(lo=2))


@dataclass(frozen=True)
class DisturbanceSpec:
    """One repetitive disturbance, identical in every trial.

    * ``input``: ``signal`` (a trajectory, actuator units) added to ``actuator``'s command
      after the policy and after the dead-zone (the plant input, as the thesis' w_θ).
    * ``force``: world-frame force (N) on ``body``, one trajectory per axis ``x``/``y``/``z``.
    * ``payload``: ``mass`` (kg) added at ``body``'s centre of mass, unknown to controllers.
    * ``actuator_gain``: ``actuator``'s output scaled by ``scale`` (a weaker rotor).
    """

    type: str
    target: str
    signals: Mapping[str, references.Trajectory] = field(default_factory=dict)
    value: float = 0.0
    note: str = ""


@dataclass(frozen=True)
class Expectation:
    """What a controller must reach on this task (pinned by the regression tests)."""

    converged_within: int = field(metadata=bounds(lo=1))
    tolerance: float = field(metadata=bounds(lo=0.0, lo_open=True))
    monotone_iterations: int = field(default=0, metadata=bounds(lo=0))


@dataclass(frozen=True)
class ControllerSpec:
    """A controller configured for a task: its law, validated gains and run length.

    ``sources`` says where each value came from, by key (every gain, ``law``,
    ``iterations``, ``tolerance``, ``table``, ``baseline``, ``expect``, ``thesis``): ``law
    default``, the model (``models/qdrone.xml``), ``tasks/<plant>/defaults.toml``, the task
    file, or ``--set``. Provenance only: it takes no part in comparing specs.
    """

    name: str
    law: str
    gains: Any  # the law's frozen gains dataclass
    iterations: int
    tolerance: float
    expect: Expectation | None
    table: str = ""
    thesis: Mapping[str, Any] = field(default_factory=dict)
    baseline: bool = False
    sources: Mapping[str, str] = field(default_factory=dict, compare=False)


@dataclass(frozen=True)
class LawContext:
    """What a law's gains may read from its task when a task leaves a gain out
    (``task_defaults`` on a gains dataclass): the plant, whose nominal model ships as
    ``models/<plant>.xml``, the task's dead-zone (None without one) and where each task
    value came from, by dotted key (``deadzone.b_r``)."""

    plant: str
    deadzone: DeadZoneSpec | None = None
    sources: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class TaskSpec:
    """A validated benchmark case. Times in s, angles in rad, lengths in m."""

    name: str
    source: str
    plant: str
    title: str
    thesis: str
    description: str
    control_timestep: float
    horizon_steps: int
    tolerance: float
    model: Any  # the plant's ModelOptions
    sensing: SensingSpec
    reference: Mapping[str, references.Trajectory]
    open_loop: Mapping[str, references.Trajectory]
    deadzone: DeadZoneSpec | None
    disturbances: tuple[DisturbanceSpec, ...]
    controllers: Mapping[str, ControllerSpec]
    outputs: tuple[str, ...]
    angular: tuple[bool, ...]
    #: trial-varying conditions (``[conditions]``): an :mod:`ilc_mj.env.conditions`
    #: ConditionsSpec, or None: every trial identically reset and noise-free. Typed Any, as
    #: ``model`` is: that module reads TaskSpec, so this one does not import it
    conditions: Any = None
    #: the files the task was read from, lowest first (``tasks/<plant>/defaults.toml``, the
    #: task file); provenance only
    layers: tuple[str, ...] = field(default=(), compare=False)

    @property
    def duration(self) -> float:
        """Returns the trial length T = N·Δ (s)."""
        return self.horizon_steps * self.control_timestep
