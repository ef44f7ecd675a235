"""The ILC variants of the literature on the plants that need feedback to stay up: the QDrone
and the gimbal, in the serial and parallel architectures (ilc_mj.control.closed_loop).

The stabilising loop is the thesis' hierarchical feedback with learning off
(:class:`~ilc_mj.control.policies.quadrotor.DroneILCPolicy` /
:class:`~ilc_mj.control.policies.quadrotor.GimbalILCPolicy`: the ``feedback`` controllers of
tasks/qdrone and tasks/gimbal) with the same gains: a variant's table takes the gains the
feedback uses (``alpha_xy``, ``l_z`` …, defaults and bounds those of DroneILCGains /
GimbalILCGains) beside its own. The ILC learns an input v (N, q) on top of it:

* ``architecture = "serial"``: v shifts the reference the feedback tracks, r' = r + v on
  the tracked channels (q = p; m on x, y, z, rad on angles);
* ``architecture = "parallel"``: v is added to the feedback's rotor thrusts (q = 4, N).

The model-based laws (norm-optimal, gradient, inversion) learn on the lifted model of the
CLOSED loop (feedback + physics), linearised by :class:`~ilc_mj.control.closed_loop.ClosedLoop`
on the controller's own copy of the nominal model ``models/<plant>.xml`` — no payload, no
wind, no weak rotor; ``model_error_mass`` / ``model_error_gain`` perturb it — once, after
trial 1, which gives the reference (r = e + y from the measured outputs): about hover /
rest (``model = "lti"``) or about the nominal closed-loop trajectory (``"ltv"``; the servo
variants' ``ltv`` re-linearises every update, which at seconds per linearisation of the
closed loop is not worth it here: the rotorcraft's closed loop barely changes along these
trajectories). The Q-filtered PD law (qpd) needs no model. The laws are those of
:mod:`ilc_mj.control.laws.variants`, unchanged.
"""

from __future__ import annotations

import dataclasses
import time
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import mujoco
import numpy as np
from dm_control.mujoco import wrapper

from ilc_mj.control import lifted
from ilc_mj.control.closed_loop import ARCHITECTURES, SERIAL, ClosedLoop, loop_input
from ilc_mj.control.laws import variants
from ilc_mj.control.policies.base import ILCPolicy
from ilc_mj.control.policies.quadrotor import (
    DroneILCGains,
    DroneILCPolicy,
    GimbalILCGains,
    GimbalILCPolicy,
)
from ilc_mj.control.policies.variants import (
    GradientStep,
    ModelChoice,
    NormOptimalWeights,
    min_error_step,
    power_norm,
    riccati_gains,
)
from ilc_mj.env.references import Hold
from ilc_mj.plants import plant_module
from ilc_mj.schema import bounds

# --- the plants ------------------------------------------------------------------------


@dataclass(frozen=True)
class PlantLoop:
    """What a closed-loop law needs of a plant: its name, its feedback (a policy class, run
    with learning off, and that class's gains, of which the feedback uses ``gains_used``),
    the plant entries it observes to measure the tracked outputs besides the feedback's
    own (``output_entries``) and ``outputs``, which returns y (p floats) from the entries
    (the feedback's, then ``output_entries``)."""

    plant: str
    feedback: type
    feedback_gains: type
    gains_used: tuple[str, ...]
    output_entries: tuple[str, ...]
    outputs: Callable[[tuple], list[float]]


def _drone_outputs(entries: tuple) -> list[float]:
    euler, _, position = entries  # ("euler", "euler_rates") of the feedback, ("position",)
    return [*position, euler[2]]


def _gimbal_outputs(entries: tuple) -> list[float]:
    return list(entries[0])  # ("angles",): roll, yaw


#: the gains the hierarchical feedback uses with learning off (the others — the learning's
#: bounds, Γ, lead, Q filter, ρ — act only when it learns; β only scales L when Γ = 0, so
#: it stays at its default and L alone sets the gain)
_ATTITUDE = ("mass", "ixx", "iyy", "izz", "alpha_att", "alpha_yaw", "l_att", "l_yaw")
_POSITION = ("alpha_xy", "alpha_z", "l_xy", "l_z", "tilt_limit")

GIMBAL = PlantLoop("gimbal", GimbalILCPolicy, GimbalILCGains, _ATTITUDE, ("angles",), _gimbal_outputs)
DRONE = PlantLoop(
    "qdrone", DroneILCPolicy, DroneILCGains, (*_ATTITUDE, *_POSITION), ("position",), _drone_outputs
)


def feedback_fields(name: str, loop: PlantLoop) -> type:
    """Returns a frozen dataclass ``name`` with the fields of ``loop.feedback_gains`` that
    the feedback uses (``loop.gains_used``) — their defaults, bounds and docs, declared
    once there — and its ``task_defaults`` (the nominal mass and inertia, read from the
    model)."""
    gains, keep = loop.feedback_gains, loop.gains_used
    hints = typing.get_type_hints(gains)
    declared = {f.name: f for f in dataclasses.fields(gains)}
    spec = [(n, hints[n], field(default=declared[n].default, metadata=declared[n].metadata)) for n in keep]

    def task_defaults(cls, given, task):
        return {k: v for k, v in gains.task_defaults(given, task).items() if k in keep}

    out = dataclasses.make_dataclass(
        name, spec, frozen=True, namespace={"task_defaults": classmethod(task_defaults)}
    )
    out.__module__ = __name__
    out.__doc__ = f"The {loop.plant} feedback's gains ({gains.__name__}'s {', '.join(keep)})."
    return out


GimbalFeedback = feedback_fields("GimbalFeedback", GIMBAL)
DroneFeedback = feedback_fields("DroneFeedback", DRONE)


def feedback_gains(gains) -> object:
    """Returns the feedback's own gains, learning off, from a variant's gains."""
    loop: PlantLoop = type(gains).loop
    return loop.feedback_gains(learning=False, **{n: getattr(gains, n) for n in loop.gains_used})


# --- the laws' gains ---------------------------------------------------------------------
# The field names and meanings are those of the servo variants (policies/variants.py); their
# dataclasses carry the servo's dead-zone inverse (inverse, eps0, dz_*), which has no
# meaning here, so these are declared apart.


@dataclass(frozen=True)
class ClosedLoopGains:
    """What every closed-loop law has: ``architecture``, ``serial`` | ``parallel`` (module
    docstring)."""

    architecture: str = SERIAL

    def __post_init__(self):
        if self.architecture not in ARCHITECTURES:
            raise ValueError(
                f"architecture must be one of {', '.join(ARCHITECTURES)}, got {self.architecture!r}"
            )


@dataclass(frozen=True)
class ModelFields(ModelChoice, ClosedLoopGains):
    """What the model-based laws share besides (:class:`ModelChoice`): ``model`` is the
    closed-loop model, ``lti`` about hover / rest or ``ltv`` about the nominal closed-loop
    trajectory (linearised once, after trial 1); ``model_error_gain`` scales the rotor
    gains of the controller's copy."""


@dataclass(frozen=True)
class NormOptimalFields(NormOptimalWeights, ModelFields):
    """Norm-optimal ILC (Amann, Owens & Rogers 1996): v⁺ = argmin ‖e⁺‖²_Q + ‖v⁺ − v‖²_R +
    ‖v⁺‖²_S on the closed-loop model, by the Riccati recursion (:class:`NormOptimalWeights`:
    ``q`` per output unit², 1/m² or 1/rad², ``r`` and ``s`` per unit² of v, 1/m² serial,
    1/N² parallel; r's default is the closed loop's own)."""

    r: float = field(default=1e-3, metadata=NormOptimalWeights.__dataclass_fields__["r"].metadata)


@dataclass(frozen=True)
class GradientFields(GradientStep, ModelFields):
    """Gradient ILC, v⁺ = v + β·Gᵀe, Gᵀe by the closed-loop model's adjoint (the step:
    :class:`GradientStep`, as the servo variant's)."""


@dataclass(frozen=True)
class InversionFields(ModelFields):
    """Model-inversion ILC, v⁺ = v + α·(GᵀG + εI)⁻¹Gᵀe on the closed-loop model (the
    norm-optimal step with Q = 1, R = ε). ``eps`` in (output / v unit)²."""

    alpha: float = field(default=1.0, metadata=bounds(lo=0.0, lo_open=True))
    eps: float = field(default=1e-3, metadata=bounds(lo=0.0, lo_open=True))


@dataclass(frozen=True)
class QPDFields(ClosedLoopGains):
    """Q-filtered PD ILC channel by channel, v⁺ = Q(v + k_p·e(k+l) + k_d·ė(k+l)), ė measured;
    no model. Serial only: it pairs each ILC input with one tracked output (the offset of
    that channel's reference), while in parallel four rotor thrusts face outputs none of
    them drives alone (x and y move only through the attitude). ``kp`` (m/m, rad/rad),
    ``kd`` (s), ``lead`` (samples), ``cutoff`` (Hz; 0: Q = I), ``order`` of the zero-phase
    Butterworth Q."""

    kp: float = field(default=1.0, metadata=bounds(lo=0.0))
    kd: float = field(default=0.0, metadata=bounds(lo=0.0, doc="s"))
    lead: int = field(default=0, metadata=bounds(lo=0, doc="samples"))
    cutoff: float = field(default=1.0, metadata=bounds(lo=0.0, doc="Hz"))
    order: int = field(default=2, metadata=bounds(lo=1, hi=8))

    def __post_init__(self):
        super().__post_init__()
        if self.architecture != SERIAL:
            raise ValueError(
                f"architecture {self.architecture!r}: qpd learns channel by channel (serial only)"
            )


# each law on each plant: the law's fields, the feedback's, and the plant


@dataclass(frozen=True)
class DroneNormOptimalGains(DroneFeedback, NormOptimalFields):
    """Norm-optimal ILC on the QDrone's hierarchical feedback (thesis §4.2, learning off)."""

    loop: ClassVar[PlantLoop] = DRONE


@dataclass(frozen=True)
class GimbalNormOptimalGains(GimbalFeedback, NormOptimalFields):
    """Norm-optimal ILC on the gimbal's attitude feedback (thesis §4.2.1, learning off)."""

    loop: ClassVar[PlantLoop] = GIMBAL


@dataclass(frozen=True)
class DroneGradientGains(DroneFeedback, GradientFields):
    """Gradient ILC on the QDrone's hierarchical feedback."""

    loop: ClassVar[PlantLoop] = DRONE


@dataclass(frozen=True)
class GimbalGradientGains(GimbalFeedback, GradientFields):
    """Gradient ILC on the gimbal's attitude feedback."""

    loop: ClassVar[PlantLoop] = GIMBAL


@dataclass(frozen=True)
class DroneInversionGains(DroneFeedback, InversionFields):
    """Model-inversion ILC on the QDrone's hierarchical feedback."""

    loop: ClassVar[PlantLoop] = DRONE


@dataclass(frozen=True)
class GimbalInversionGains(GimbalFeedback, InversionFields):
    """Model-inversion ILC on the gimbal's attitude feedback."""

    loop: ClassVar[PlantLoop] = GIMBAL


@dataclass(frozen=True)
class DroneQPDGains(DroneFeedback, QPDFields):
    """Q-filtered PD ILC on the reference of the QDrone's hierarchical feedback (serial)."""

    loop: ClassVar[PlantLoop] = DRONE


@dataclass(frozen=True)
class GimbalQPDGains(GimbalFeedback, QPDFields):
    """Q-filtered PD ILC on the reference of the gimbal's attitude feedback (serial)."""

    loop: ClassVar[PlantLoop] = GIMBAL


# --- the policies -------------------------------------------------------------------------


class _StartAt:
    """What a plant's ``initial_state(physics, spec)`` reads of a task: the reference's
    first sample, by channel (every trial starts there)."""

    def __init__(self, channels: tuple[str, ...], r0):
        self.reference = {ch: Hold(float(v)) for ch, v in zip(channels, r0, strict=True)}


class ClosedLoopILC(ILCPolicy):
    """An ILC input v (N, q) on the plant's stabilising feedback (module docstring);
    subclasses say how v is learned (:meth:`update`). Records ``v``.

    Trial 1 runs the feedback alone (v = 0) and measures the reference it tracked,
    r = e + y (N, 3, p with ẏ_d, ÿ_d: :attr:`reference`); a model-based law then builds the
    closed-loop model once (:meth:`closed_loop`, :attr:`system`) and keeps it.
    ``setup_seconds`` (the linearisation, the Riccati gains) and ``update_seconds`` time
    the learning; :meth:`theory` returns them with the first update's predicted error.
    """

    #: whether :meth:`update` needs the closed-loop model
    model_based = True

    def __init__(self, gains, horizon: int, action_spec):
        super().__init__(horizon, action_spec)
        self.gains = gains
        self.plant_loop: PlantLoop = type(gains).loop
        fb_gains = feedback_gains(gains)
        self.feedback = self.plant_loop.feedback(fb_gains, horizon, action_spec)
        # the closed-loop model's own feedback: the same law, none of the plant's state
        self._model_feedback = self.plant_loop.feedback(fb_gains, horizon, action_spec)
        self.observes = (*self.feedback.observes, *self.plant_loop.output_entries)
        self._n_fb = len(self.feedback.observes)
        self.architecture = gains.architecture
        self.module = plant_module(self.plant_loop.plant)
        n_out = len(self.module.OUTPUTS)
        self.v = np.zeros((self.horizon, n_out if self.architecture == SERIAL else self.n_actions))
        self._v_rows = self.v.tolist()
        self.system: lifted.LinearSystem | None = None
        self.reference: np.ndarray | None = None
        self._ref_rows: list | None = [None] * self.horizon  # trial 1 only
        self.setup_seconds: list[float] = []
        self.update_seconds: list[float] = []
        self._theory: dict[str, Any] = {}

    def act_arrays(self, k, t, e, e_dot, ref_rate, ref_accel, extra):
        if k == 0:
            self._v_rows = self.v.tolist()
        if self._ref_rows is not None:
            y = self.plant_loop.outputs(extra)
            self._ref_rows[k] = ([a + b for a, b in zip(e, y, strict=True)], list(ref_rate), list(ref_accel))
        v_k = self._v_rows[k]
        u = loop_input(
            self.feedback, self.architecture, k, t, e, e_dot, ref_rate, ref_accel, extra[: self._n_fb], v_k
        )
        return u, (v_k,)

    def signal_names(self):
        return ("v",)

    def learn(self, record):
        if self._ref_rows is not None:
            self.reference = np.array(self._ref_rows, dtype=float)  # (N, 3, p)
            self._ref_rows = None
        if self.model_based and self.system is None:
            start = time.perf_counter()
            loop = self.closed_loop()
            self.system = (
                loop.linearize_rest() if self.gains.model == "lti" else loop.linearize(loop.simulate())
            )
            self.setup_seconds.append(time.perf_counter() - start)
        start = time.perf_counter()
        e = np.asarray(record["error"], dtype=float)
        v_next = self.update(self.v, e, np.asarray(record["error_rate"], dtype=float))
        self.update_seconds.append(time.perf_counter() - start)
        if not self._theory and self.system is not None:
            predicted = lifted.predicted_error(self.system, e, v_next - self.v)
            norm = float(np.linalg.norm(e))
            self._theory = {
                "model": self.gains.model,
                "architecture": self.architecture,
                "predicted_error": predicted,
                "predicted_contraction": float(np.linalg.norm(predicted)) / norm if norm > 0 else None,
            }
        self.v = v_next

    def closed_loop(self) -> ClosedLoop:
        """Returns the closed loop on the controller's copy of the nominal model
        ``models/<plant>.xml`` (model errors applied), tracking the reference measured in
        trial 1 from the plant's initial state at its first sample."""
        g = self.gains
        model = self.module.build_model()
        mass, gain = (getattr(g, f"model_error_{x}", 0.0) for x in ("mass", "gain"))  # qpd: none
        if mass or gain:
            model = lifted.perturb_model(model, mass, gain)
        # dry friction (the gimbal's bearings) has no derivative at zero velocity, where the
        # differences see the soft constraint's stiffness: a stuck joint, an integrator from
        # v to the angle. The model leaves it out; viscous damping stays.
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
        physics = self.module.Physics.from_model(wrapper.MjModel(model))
        initial = self.module.initial_state(physics, _StartAt(self.module.OUTPUTS, self.reference[0, 0]))
        dt = self.feedback.dt  # the control period the feedback measured in trial 1
        substeps = round(dt / model.opt.timestep)
        return ClosedLoop(
            physics, self._model_feedback, self.architecture, substeps, dt, self.reference, initial
        )

    def update(self, v: np.ndarray, e: np.ndarray, e_dot: np.ndarray) -> np.ndarray:
        """Returns v⁺ (N, q) from this trial's v, e = y_d − y and ė (N, p)."""
        raise NotImplementedError

    def theory(self) -> dict[str, Any]:
        """Returns the first update's prediction on the model (``predicted_error`` (N, p),
        ``predicted_contraction`` ‖e⁺‖/‖e‖), and the seconds of the setup and of each
        update; empty before the first update of a model-based law."""
        if not self._theory:
            return {}
        out = dict(self._theory)
        out["setup_s"] = [round(x, 4) for x in self.setup_seconds]
        out["update_s"] = [round(x, 4) for x in self.update_seconds]
        return out


class NormOptimalClosedLoop(ClosedLoopILC):
    """Norm-optimal ILC on the closed loop (:func:`~ilc_mj.control.laws.variants.norm_optimal_update`,
    Riccati form: the gains computed once, with the model:
    :func:`~ilc_mj.control.policies.variants.riccati_gains`)."""

    _riccati: variants.RiccatiGains | None = None

    def update(self, v, e, e_dot):
        g = self.gains
        if self._riccati is None:
            start = time.perf_counter()
            self._riccati = riccati_gains(self.system, self.horizon, g.q, g.r, g.s)
            self.setup_seconds.append(time.perf_counter() - start)
        return variants.norm_optimal_update(v, e, self.system, g.q, g.r, g.s, gains=self._riccati)


class InversionClosedLoop(ClosedLoopILC):
    """Model-inversion ILC on the closed loop (:func:`~ilc_mj.control.laws.variants.inversion_update`,
    Riccati form with Q = 1, R = ε)."""

    _riccati: variants.RiccatiGains | None = None

    def update(self, v, e, e_dot):
        g = self.gains
        if self._riccati is None:
            start = time.perf_counter()
            self._riccati = riccati_gains(self.system, self.horizon, 1.0, g.eps, 0.0)
            self.setup_seconds.append(time.perf_counter() - start)
        return variants.inversion_update(v, e, self.system, g.alpha, g.eps, gains=self._riccati)


class GradientClosedLoop(ClosedLoopILC):
    """Gradient ILC on the closed loop (:func:`~ilc_mj.control.laws.variants.gradient_update`),
    β by the gains' ``step``."""

    _norm: float | None = None

    def update(self, v, e, e_dot):
        g = self.gains
        if g.step == "bound":
            if self._norm is None:
                self._norm = power_norm(self.system, self.horizon)
            return variants.gradient_update(v, e, self.system, g.beta * 2.0 / self._norm**2)
        gte = lifted.adjoint(self.system, e)
        base = variants.optimal_step(self.system, gte) if g.step == "optimal" else min_error_step(e, gte)
        return v + g.beta * base * gte


class QPDClosedLoop(ClosedLoopILC):
    """Q-filtered PD ILC on the feedback's reference (:func:`~ilc_mj.control.laws.variants.qpd_update`,
    ė measured); no model."""

    model_based = False

    def update(self, v, e, e_dot):
        g = self.gains
        return variants.qpd_update(v, e, g.kp, g.kd, g.lead, g.cutoff, self.feedback.dt, g.order, e_dot)
