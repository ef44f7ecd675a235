"""The literature's ILC variants as feed-forward policies on the servo plants.

One policy per law of :mod:`ilc_mj.control.laws.variants` (``qpd``, ``gradient``,
``norm_optimal``, ``constrained``, ``inversion``, ``model_free``), each with a frozen gains
dataclass. All are pure feed-forward, as PD-type ILC: trial i plays u_i (u₁ = 0) and the
law computes u_{i+1} from the finished trial's e_i = y_d − y_i.

The input u the laws learn is the actuator's output (V). On a task with an actuator
dead-zone (``[deadzone]``, the flexible arm) the policy sends v = DI(u), the smooth inverse
of eq. 3.63 (:func:`~ilc_mj.control.laws.deadzone.smooth_inverse`) with fixed *nominal*
parameters — the benchmark's measured SRV02 breakpoints, the :class:`DeadZoneSpec`
defaults, never the task's own values — so that DZ(DI(u)) ≈ u and the plant the linear
model describes is close to linear (``inverse = "none"`` sends u as it is). u is kept
inside the range the actuator can deliver: the actuator range, through the nominal
dead-zone when the inverse is on.

Model-based laws (:class:`ModelBasedPolicy`) get a :class:`PlantModel` from
:func:`~ilc_mj.control.registry.make_policy`: a copy of the environment's MjModel (never
the plant's own), the initial state, the physics steps per control step, the output
sensor rows and the actuator range. ``model = "lti"`` linearises it once about the
initial equilibrium (u = 0); ``model = "ltv"`` about the last trial's input replayed on the
copy (trial 1: u = 0), once per update (``every_substep=False`` of
:func:`~ilc_mj.control.lifted.linearize_trajectory`: one linearisation per control step).
``model_error_mass`` / ``model_error_gain`` perturb the copy only
(:func:`~ilc_mj.control.lifted.perturb_model`). Dry friction is left out of the copy
(:func:`without_dry_friction`: a linear model cannot hold it). The linear model is always an argument
of the law, got from :meth:`ModelBasedPolicy.linear_model` — the one method an
architecture wrapper overrides to hand the laws another model (a closed loop's).

Theory beside practice: a model-based policy's :meth:`~VariantPolicy.theory` returns the
convergence factor its model predicts and the error it predicts after the first update
(the runner stores it in the run, :attr:`ilc_mj.run.results.Run.theory`). For one input,
one output and Q = q (scalar weights) every law here has the iteration e_{i+1} =
(I − G L) e_i with L a function of GᵀG, so ‖I − GL‖₂ = ρ(I − GL) = max over the singular
values σ of G of |f(σ²)| (gradient 1 − βσ², norm-optimal r/(qσ² + r + s), inversion
1 − ασ²/(σ² + ε)), and |f| is largest at σ_min or σ_max. The first output sample and the
last input are left out (y₀ does not depend on u: D = 0): σ ranges over G without them.
σ_max is found by power iteration (:func:`~ilc_mj.control.lifted.lifted_norm`, gradient law
only); σ_min as min over ω ∈ [1/T, 1/(2Δ)] of |G(e^{jωΔ})| of the LTI model (the
N → ∞ limit for a minimum-phase G; at N = 1000 it gave 2.80992e-05 on the rigid arm and
1.46171e-05 on the flexible one, the SVD of the lifted G 2.80993e-05 and 1.46173e-05).
With a model error, ``factor_on_plant`` is the same factor with the plant's own response
in the loop (:meth:`VariantPolicy.plant_factor`). The Q-filtered PD law uses no model; its
theory is the frequency factor |Q(1 − LG)| on the LTI model.

``model_free`` runs one probe trial per update (:meth:`~VariantPolicy.next_trial_kind`
says ``"probe"``; the runner runs it and records it apart from the iterations).
"""

from __future__ import annotations

import copy
import dataclasses
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
from dm_control.rl import control

from ilc_mj.control import lifted
from ilc_mj.control.laws import variants as laws
from ilc_mj.control.laws.deadzone import smooth_inverse
from ilc_mj.control.lifted import LinearSystem, Model
from ilc_mj.control.policies.base import ILCPolicy, clip_like_step
from ilc_mj.env.deadzone import deadzone
from ilc_mj.env.spec import DeadZoneSpec, LawContext
from ilc_mj.errors import IlcError
from ilc_mj.schema import bounds

MODELS = ("lti", "ltv")
INVERSES = ("smooth", "none")
GRADIENT_STEPS = ("optimal", "min_error", "bound")
MODEL_FREE_STEPS = ("min_error", "fixed")
_DZ_KEYS = ("b_r", "b_l", "m_r", "m_l")
#: frequencies of the σ_min estimate (module docstring), from 1/T to 1/(2Δ)
_FREQUENCIES = 4000


# --- the plant model a model-based controller gets -------------------------------------


@dataclass(frozen=True)
class PlantModel:
    """What a model-based controller knows of its plant, built from the environment by
    :func:`plant_model` (a controller never builds an environment).

    ``model``: a copy of the environment's MjModel (edits never reach the plant);
    ``qpos``, ``qvel``, ``act``: the initial state (after a reset); ``substeps``: physics
    steps per control step; ``rows``: the sensordata rows of the tracked outputs;
    ``lower``, ``upper``: the actuator range (nu,), actuator units; ``dt``: the control
    period Δ (s).
    """

    model: mujoco.MjModel
    qpos: np.ndarray
    qvel: np.ndarray
    act: np.ndarray
    substeps: int
    rows: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    dt: float


def _base_environment(env) -> control.Environment:
    """Returns the dm_control environment inside wrappers (``unwrapped`` / ``wrapped``)."""
    seen = 0
    while not isinstance(env, control.Environment):
        inner = getattr(env, "wrapped", None) or getattr(env, "unwrapped", None)
        if inner is None or inner is env or seen > 16:
            raise IlcError(f"cannot find the MuJoCo environment inside {type(env).__name__}")
        env, seen = inner, seen + 1
    return env


def _frozen(x) -> np.ndarray:
    out = np.array(x, dtype=float)
    out.setflags(write=False)
    return out


def without_dry_friction(model: mujoco.MjModel) -> mujoco.MjModel:
    """Returns ``model``, or a copy of it without dry friction (every dof's and tendon's
    ``frictionloss`` 0) where it has any: a linear model cannot hold Coulomb friction, and
    about rest its finite-difference linearisation is the stuck arm (srv02_rigid/
    sine_realistic, 0.025 N·m: B = [1.6e-5, 0.010] against [1.6e-4, 0.107] without it), on
    which the model-based laws ask for ±10 V at once (norm-optimal: 2470° at trial 2)."""
    if not (np.any(model.dof_frictionloss) or np.any(model.tendon_frictionloss)):
        return model
    out = copy.copy(model)
    out.dof_frictionloss[:] = 0.0
    out.tendon_frictionloss[:] = 0.0
    return out


def plant_model(env) -> PlantModel:
    """Returns the :class:`PlantModel` of ``env`` (a tracking environment, wrapped or not).

    The innermost dm_control environment is reset to read the initial state (wrappers that
    count trials do not see it); the model is copied (``copy.copy`` of an MjModel is an
    independent model)."""
    base = _base_environment(env)
    base.reset()
    physics = base.physics
    model = physics.model.ptr
    names = tuple(getattr(type(physics), "OUTPUT_SENSORS", ()))
    if not names:
        raise IlcError(f"{type(physics).__name__}: names no output sensors; a model-based law needs them")
    dt = float(base.control_timestep())
    spec = base.action_spec()
    data = physics.data
    return PlantModel(
        model=copy.copy(model),
        qpos=_frozen(data.qpos),
        qvel=_frozen(data.qvel),
        act=_frozen(data.act),
        substeps=round(dt / model.opt.timestep),
        rows=lifted.sensor_rows(model, names),
        lower=_frozen(np.broadcast_to(spec.minimum, spec.shape)),
        upper=_frozen(np.broadcast_to(spec.maximum, spec.shape)),
        dt=dt,
    )


# --- gains -----------------------------------------------------------------------------


@dataclass(frozen=True)
class ServoGains:
    """What every variant shares: the fixed smooth dead-zone inverse in front of the
    actuator (module docstring).

    ``inverse``: ``"smooth"`` (on where the task has a dead-zone: the loader then fills
    ``dz_*`` with the nominal breakpoints, :meth:`task_defaults`) or ``"none"``; ``eps0``
    (V): the smoothing of eq. 3.64, 1e-3 V (the flexible law's 0.01 V leaves DZ(DI(u))
    off u where u crosses 0: norm-optimal on srv02_flex/sine, max |e| at iteration 2,
    measured 0.48° with 0.01 V, 0.012° with 1e-3 V); ``dz_b_r``, ``dz_b_l`` (V),
    ``dz_m_r``, ``dz_m_l``: the inverse's parameters, all four or none (none: no inverse).
    """

    inverse: str = "smooth"
    eps0: float = field(default=1e-3, metadata=bounds(lo=0.0, lo_open=True, doc="ε₀ (V)"))
    dz_b_r: float | None = field(default=None, metadata=bounds(lo=0.0))
    dz_b_l: float | None = field(default=None, metadata=bounds(hi=0.0))
    dz_m_r: float | None = field(default=None, metadata=bounds(lo=0.0, lo_open=True))
    dz_m_l: float | None = field(default=None, metadata=bounds(lo=0.0, lo_open=True))

    def __post_init__(self):
        if self.inverse not in INVERSES:
            raise ValueError(f"inverse must be one of {', '.join(INVERSES)}, got {self.inverse!r}")
        given = [getattr(self, f"dz_{k}") is not None for k in _DZ_KEYS]
        if any(given) and not all(given):
            raise ValueError("dz_b_r, dz_b_l, dz_m_r, dz_m_l: give all four or none")
        if self.inverse == "none" and any(given):
            raise ValueError("dz_* parameters are for inverse = 'smooth'")

    @classmethod
    def task_defaults(cls, given: Mapping[str, Any], task: LawContext) -> dict[str, tuple[Any, str]]:
        """Returns the nominal dead-zone (the :class:`DeadZoneSpec` field defaults) as
        ``dz_*`` where the task has a dead-zone and the inverse is on; else nothing."""
        if task.deadzone is None or given.get("inverse", "smooth") != "smooth":
            return {}
        defaults = {f.name: f.default for f in dataclasses.fields(DeadZoneSpec)}
        return {f"dz_{k}": (defaults[k], "nominal: DeadZoneSpec default") for k in _DZ_KEYS}

    @property
    def deadzone_parameters(self) -> tuple[float, float, float, float] | None:
        """Returns (b_r, b_l, m_r, m_l) of the inverse, or None without one."""
        if self.dz_b_r is None:
            return None
        return (self.dz_b_r, self.dz_b_l, self.dz_m_r, self.dz_m_l)


@dataclass(frozen=True)
class ModelChoice:
    """The model fields every model-based law has, on the servos and on the rotorcraft's
    closed loop (put it first among the bases: its check runs after theirs): ``model``
    (``"lti"`` or ``"ltv"``), ``model_error_mass`` (every mass, inertia and armature of the
    controller's model copy scaled by 1 + x) and ``model_error_gain`` (its actuator gains by
    1 + x); both > −1, the plant is untouched."""

    model: str = "lti"
    model_error_mass: float = field(default=0.0, metadata=bounds(lo=-1.0, lo_open=True))
    model_error_gain: float = field(default=0.0, metadata=bounds(lo=-1.0, lo_open=True))

    def __post_init__(self):
        parent = getattr(super(), "__post_init__", None)
        if parent is not None:
            parent()
        if self.model not in MODELS:
            raise ValueError(f"model must be one of {', '.join(MODELS)}, got {self.model!r}")


@dataclass(frozen=True)
class ModelGains(ModelChoice, ServoGains):
    """What the model-based variants share besides (:class:`ModelChoice`): ``model`` is
    ``"lti"`` about the initial equilibrium or ``"ltv"`` about the last trial (module
    docstring)."""


@dataclass(frozen=True)
class QPDGains(ServoGains):
    """Q-filtered PD-type ILC, u⁺ = Q(u + k_p e(k+l) + k_d ė(k+l)) (ė measured).
    ``kp`` (V/rad), ``kd`` (V·s/rad), ``lead`` (samples), ``cutoff`` (Hz: the zero-phase
    Butterworth Q of order ``order``; 0: Q = I). Defaults (ours, D-type with lead): k_d =
    0.65 V·s/rad, k_p = 0 — at low frequency the servo is an integrator, so 1 − LG →
    1 − k_d·(velocity gain) there and k_p > 0 adds a term that grows like 1/ω (the P-type
    limitation of tests/test_convergence.py). Measured, 8 iterations: srv02_rigid/sine
    0.024° (converged at 3), srv02_flex/sine_fast4 0.17° (at 4); Table 3.2's PD gains
    (k_d = Γ = 0.8, k_p = −ΓR = 0.096) with the same lead and Q: 2.7° at 8 on the rigid
    sine; k_p = 0.3: 377° at trial 3."""

    kp: float = field(default=0.0, metadata=bounds(lo=0.0))
    kd: float = field(default=0.65, metadata=bounds(lo=0.0))
    lead: int = field(default=1, metadata=bounds(lo=0))
    cutoff: float = field(default=20.0, metadata=bounds(lo=0.0, doc="Hz"))
    order: int = field(default=2, metadata=bounds(lo=1, hi=8))


@dataclass(frozen=True)
class GradientStep:
    """The gradient step's fields, on the servos and on the rotorcraft's closed loop (put it
    first among the bases: its check runs after theirs): ``step``, ``"optimal"`` β = beta·β*,
    β* = ‖Gᵀe‖²/‖GGᵀe‖² (steepest descent in ‖e‖), ``"min_error"`` β = beta·‖e‖²/‖Gᵀe‖²
    (the step that minimises ‖u⁺ − u_∞‖, monotone for 0 < beta < 2) or ``"bound"`` β =
    beta·2/‖G‖² (monotone for beta < 1); ``beta`` > 0."""

    step: str = "optimal"
    beta: float = field(default=1.0, metadata=bounds(lo=0.0, lo_open=True))

    def __post_init__(self):
        parent = getattr(super(), "__post_init__", None)
        if parent is not None:
            parent()
        if self.step not in GRADIENT_STEPS:
            raise ValueError(f"step must be one of {', '.join(GRADIENT_STEPS)}, got {self.step!r}")


@dataclass(frozen=True)
class NormOptimalWeights:
    """The norm-optimal weights, on the servos and on the rotorcraft's closed loop (put it
    first among the bases: its check runs after theirs): ``q`` > 0 per output unit², ``r``
    and ``s`` ≥ 0 per input unit², scalar per-sample weights with r + s > 0. ``r``'s default
    is the servos' (the rotorcraft's fields declare their own)."""

    q: float = field(default=1.0, metadata=bounds(lo=0.0, lo_open=True))
    r: float = field(default=1e-4, metadata=bounds(lo=0.0))
    s: float = field(default=0.0, metadata=bounds(lo=0.0))

    def __post_init__(self):
        parent = getattr(super(), "__post_init__", None)
        if parent is not None:
            parent()
        if not self.r + self.s > 0.0:
            raise ValueError("r + s must be > 0")


@dataclass(frozen=True)
class GradientGains(GradientStep, ModelGains):
    """Gradient ILC, u⁺ = u + β Gᵀe (the step: :class:`GradientStep`)."""


@dataclass(frozen=True)
class NormOptimalGains(NormOptimalWeights, ModelGains):
    """Norm-optimal ILC (Amann, Owens & Rogers 1996): u⁺ minimises ‖e⁺‖²_Q + ‖u⁺ − u‖²_R +
    ‖u⁺‖²_S; Riccati form on the linearisation (:class:`NormOptimalWeights`: ``q`` in
    1/rad², ``r``, ``s`` in 1/V²). r sets how far an update trusts the model: the factor
    r/(qσ² + r) per singular value σ (rad/V)."""


@dataclass(frozen=True)
class ConstrainedGains(NormOptimalGains):
    """Norm-optimal ILC under the actuator range (OSQP, state-space QP): the weights of
    :class:`NormOptimalGains`, the bounds from the actuator range (through the nominal
    dead-zone with the inverse on), ``rate``: |u⁺(k+1) − u⁺(k)| ≤ rate (V per sample),
    none by default. Where the norm-optimal update meets every bound it is the answer (one
    Riccati pass, :class:`~ilc_mj.control.laws.variants.ConstrainedQP`); otherwise OSQP's time
    and memory grow like N·n_x²: ~1 s per update for the rigid arm (N = 4000), minutes for
    the flexible arm's 20000 samples — run it there with a shorter horizon."""

    rate: float | None = field(default=None, metadata=bounds(lo=0.0, lo_open=True))


@dataclass(frozen=True)
class InversionGains(ModelGains):
    """Model-inversion ILC, u⁺ = u + α (GᵀG + εI)⁻¹Gᵀe (Riccati form). ``alpha`` ∈ (0, 2)
    for monotone convergence on the model; ``eps`` (rad²/V²) > 0 regularises where |G| is
    small (high frequencies)."""

    alpha: float = field(default=1.0, metadata=bounds(lo=0.0, lo_open=True))
    eps: float = field(default=1e-8, metadata=bounds(lo=0.0, lo_open=True))


@dataclass(frozen=True)
class ModelFreeGains(ServoGains):
    """Model-free gradient ILC: Gᵀe measured by one probe trial per update, u_i + γ T e_i
    against the trial's own y_i (exact for an LTI single-input plant: Gᵀ = T G T).
    ``step``: ``"min_error"`` β = beta·‖e‖²/‖Gᵀe‖² (from the measurements alone; monotone
    in ‖u − u_∞‖ for 0 < beta < 2) or ``"fixed"`` β = beta (V²/rad²; monotone below
    2/‖G‖², which depends on the task's horizon). ``probe_amplitude`` (V): the peak of
    γ T e_i, reduced where the probe would leave the actuator range."""

    step: str = "min_error"
    beta: float = field(default=0.5, metadata=bounds(lo=0.0, lo_open=True))
    probe_amplitude: float = field(default=1.0, metadata=bounds(lo=0.0, lo_open=True))

    def __post_init__(self):
        super().__post_init__()
        if self.step not in MODEL_FREE_STEPS:
            raise ValueError(f"step must be one of {', '.join(MODEL_FREE_STEPS)}, got {self.step!r}")


# --- policies --------------------------------------------------------------------------


class VariantPolicy(ILCPolicy):
    """A feed-forward variant: trial i sends DI(u_i) (u₁ = 0, DI the dead-zone inverse or
    the identity); :meth:`update` computes u_{i+1} from (u_i, e_i, the record), and it is
    kept in the actuator's deliverable range (``u_lower``, ``u_upper``).

    ``u_ff`` (N, m) is the learned actuator output; the record's ``u`` is what was sent.
    """

    #: whether :func:`~ilc_mj.control.registry.make_policy` passes ``plant=PlantModel``
    uses_plant_model = False

    def __init__(self, gains: ServoGains, horizon: int, action_spec, plant: PlantModel | None = None):
        super().__init__(horizon, action_spec)
        self.gains = gains
        if self.uses_plant_model and plant is None:
            raise IlcError(f"{type(self).__name__}: needs the plant model (make_policy passes plant=)")
        self.plant = plant
        #: the policy's own MjModel: a copy without dry friction (:func:`without_dry_friction`),
        #: perturbed by a model error
        self.model = None if plant is None else without_dry_friction(plant.model)
        self._lti: LinearSystem | None = None
        self._dz = gains.deadzone_parameters
        if self._dz is None:
            self.u_lower, self.u_upper = self.lower.copy(), self.upper.copy()
        else:
            b_r, b_l, m_r, m_l = self._dz
            self._xi = (m_r, m_r * b_r, m_l, m_l * b_l)  # eq. 3.71's ξ̂ of the nominal dead-zone
            self.u_lower = np.array([deadzone(float(x), b_r, b_l, m_r, m_l) for x in self.lower])
            self.u_upper = np.array([deadzone(float(x), b_r, b_l, m_r, m_l) for x in self.upper])
        self.u_ff = np.zeros((self.horizon, self.n_actions))
        #: seconds per update (the first includes the one-off setup) and per setup (a
        #: linearisation, Riccati gains, a QP's factorisation)
        self.update_seconds: list[float] = []
        self.setup_seconds: list[float] = []
        #: max |u_{i+1}| per update as the law gave it, before :meth:`project`
        self.wanted_peaks: list[float] = []
        self._theory: dict[str, Any] = {}
        self._u_rows: list = []  # this trial's commands as float rows (the per-step path)

    # what a trial sends ----------------------------------------------------------------
    def trial_input(self) -> np.ndarray:
        """Returns this trial's u (N, m): ``u_ff`` (a probe policy overrides it)."""
        return self.u_ff

    def next_trial_kind(self) -> str:
        """Returns the kind of the next trial: ``"learn"`` (an iteration), or ``"probe"``
        (an extra experiment the law needs before its next update)."""
        return "learn"

    def command(self, u: np.ndarray) -> np.ndarray:
        """Returns the command for the actuator output u: DI(u), or u without an inverse."""
        if self._dz is None:
            return np.asarray(u, dtype=float)
        return smooth_inverse(u, self._xi, self.gains.eps0)

    def project(self, u: np.ndarray) -> np.ndarray:
        """Returns u clipped to the range the actuator delivers (u_lower, u_upper)."""
        return np.clip(u, self.u_lower, self.u_upper)

    def act_arrays(self, k, t, e, e_dot, ref_rate, ref_accel, extra):
        if k == 0:
            self._u_rows = self.command(self.trial_input()).tolist()
        return self._u_rows[k], ()

    def planned_input(self) -> np.ndarray:
        return clip_like_step(self.command(self.trial_input()), self.lower, self.upper)

    # learning --------------------------------------------------------------------------
    def learn(self, record):
        start = time.perf_counter()
        u, e = self.u_ff, np.asarray(record["error"], dtype=float)
        wanted = self.update(u, e, record)
        u_next = self.project(wanted)
        self.update_seconds.append(time.perf_counter() - start)
        self.wanted_peaks.append(float(np.max(np.abs(wanted))))
        if not self._theory and self.plant is not None:  # not timed: the theory is extra work
            self._record_theory(u, e, u_next, self.theory_model())
        self.u_ff = u_next

    def theory_model(self) -> Model:
        """Returns the model the theory of the first update is computed on: the LTI
        model (a model-based law: the model its update used)."""
        return self.lti_system()

    def update(self, u: np.ndarray, e: np.ndarray, record: Mapping[str, np.ndarray]) -> np.ndarray:
        """Returns u_{i+1} (N, m) from u_i (N, m), e_i (N, p) and the trial's record."""
        raise NotImplementedError

    def theory(self) -> dict[str, Any]:
        """Returns what the model predicted (module docstring): scalars, and
        ``predicted_error`` (N, p), the error the model expects at iteration 2; empty
        for a law without a model or before the first update."""
        out = dict(self._theory)
        out["update_s"] = [round(x, 4) for x in self.update_seconds]
        out["max_abs_u_unclipped"] = [round(x, 6) for x in self.wanted_peaks]
        if self.setup_seconds:
            out["setup_s"] = [round(x, 4) for x in self.setup_seconds]
        return out if self._theory else {}

    # the model, where the policy has one ---------------------------------------------------
    def lti_system(self, model: mujoco.MjModel | None = None) -> LinearSystem:
        """Returns the LTI model about the initial equilibrium (u = 0) of the policy's model
        copy (computed once), or of ``model``."""
        if model is None and self._lti is not None:
            return self._lti
        p = self.plant
        target = self.model if model is None else model
        system = lifted.linearize_state(
            target, p.substeps, p.rows, p.qpos, p.qvel, p.act, np.zeros(target.nu)
        )
        if model is None:
            self._lti = system
        return system

    def band(self) -> np.ndarray:
        """Returns the frequencies (Hz) of the theory: 1/T … 1/(2Δ)."""
        dt = self.plant.dt
        return np.linspace(1.0 / (self.horizon * dt), 0.5 / dt, _FREQUENCIES)

    def sigma_min(self) -> float:
        """Returns σ_min of G over the trial (module docstring: min |G(e^{jωΔ})| of the LTI
        model over :meth:`band`), SISO."""
        response = laws.frequency_response(self.lti_system(), self.band(), self.plant.dt)
        return float(np.min(np.abs(response[:, 0, 0])))

    def _record_theory(self, u, e, u_next, system: Model) -> None:
        """Stores what the model predicts of the first update (u → u_next from e)."""
        predicted = lifted.predicted_error(system, e, u_next - u)
        norm = float(np.linalg.norm(e))
        out: dict[str, Any] = {
            "model": getattr(self.gains, "model", "lti"),
            "predicted_error": predicted,
            "predicted_contraction": float(np.linalg.norm(predicted)) / norm if norm > 0 else None,
        }
        for key in ("model_error_mass", "model_error_gain"):
            if hasattr(self.gains, key):
                out[key] = getattr(self.gains, key)
        if e.shape[1] == 1 and u.shape[1] == 1:
            out.update(self.predicted_factor(system))
            if getattr(self.gains, "model_error_mass", 0.0) or getattr(self.gains, "model_error_gain", 0.0):
                out.update(self.plant_factor())
        self._theory = out

    def plant_factor(self) -> dict[str, Any]:
        """Returns, for a model with an error, ``factor_on_plant``: max over :meth:`band` of
        |1 − G_plant(ω) L(ω)| with L the law's on the model (:meth:`frequency_factor`) and
        G_plant the unperturbed copy's (for the report: the law never sees it) — the
        N → ∞ condition for monotone convergence on the plant; both LTI. SISO."""
        freqs, dt = self.band(), self.plant.dt
        g_model = laws.frequency_response(self.lti_system(), freqs, dt)[:, 0, 0]
        plant = without_dry_friction(self.plant.model)
        g_plant = laws.frequency_response(self.lti_system(plant), freqs, dt)[:, 0, 0]
        factor = self.frequency_factor(g_model, g_plant)
        if factor is None:
            return {}
        worst = int(np.argmax(factor))
        return {"factor_on_plant": float(factor[worst]), "factor_on_plant_at_hz": float(freqs[worst])}

    def frequency_factor(self, g_model: np.ndarray, g_plant: np.ndarray) -> np.ndarray | None:
        """Returns |1 − G_plant L| per frequency, L the law's learning filter on the model
        G_model (complex responses, SISO); None for a law without one."""
        return None

    def predicted_factor(self, system) -> dict[str, Any]:
        """Returns ``factor`` (the model's ‖I − GL‖₂, module docstring) and what it was
        computed from; SISO only."""
        return {}


class QPDPolicy(VariantPolicy):
    """Q-filtered PD-type ILC (:func:`~ilc_mj.control.laws.variants.qpd_update`), ė measured.
    It takes the plant model for Δ and for its theory only (the frequency factor
    |Q(1 − LG)| of :func:`~ilc_mj.control.laws.variants.qpd_frequency_factor`, maximised
    over [1/T, 1/(2Δ)], on the LTI model); the law uses no model."""

    uses_plant_model = True

    def update(self, u, e, record):
        g = self.gains
        dt = self.plant.dt
        return laws.qpd_update(u, e, g.kp, g.kd, g.lead, g.cutoff, dt, g.order, e_dot=record["error_rate"])

    def predicted_factor(self, system):
        g, dt = self.gains, self.plant.dt
        freqs = self.band()
        factor = laws.qpd_frequency_factor(
            self.lti_system(), freqs, dt, g.kp, g.kd, g.lead, g.cutoff, g.order
        )
        worst = int(np.argmax(factor))
        return {
            "factor": float(factor[worst]),
            "factor_at_hz": float(freqs[worst]),
            "factor_method": "max over [1/T, 1/(2Δ)] of |Q(1 − LG)| (LTI model)",
        }


class ModelBasedPolicy(VariantPolicy):
    """A variant whose law uses the lifted model: :meth:`linear_model` gives it (LTI or
    LTV, module docstring) and :meth:`step` applies the law with it."""

    uses_plant_model = True

    def __init__(self, gains: ModelGains, horizon: int, action_spec, plant: PlantModel | None = None):
        super().__init__(gains, horizon, action_spec, plant)
        if gains.model_error_mass or gains.model_error_gain:
            self.model = lifted.perturb_model(self.model, gains.model_error_mass, gains.model_error_gain)
        self._last: LinearSystem | None = None  # the model of the last update

    def linear_model(self, u: np.ndarray) -> LinearSystem:
        """Returns the model the next update uses: the LTI model, or the LTV model about
        the trajectory u (N, m) produces on the policy's model copy."""
        if self.gains.model == "lti":
            return self.lti_system()
        p = self.plant
        return lifted.linearize_along(
            self.model, u, p.substeps, p.rows, p.qpos, p.qvel, p.act, every_substep=False
        )

    def update(self, u, e, record):
        if self.gains.model == "ltv" or self._last is None:
            start = time.perf_counter()
            self._last = self.linear_model(u)
            self.setup_seconds.append(time.perf_counter() - start)
        return self.step(u, e, self._last)

    def theory_model(self) -> LinearSystem:
        return self._last

    def step(self, u: np.ndarray, e: np.ndarray, system: LinearSystem) -> np.ndarray:
        """Returns the law's u_{i+1} (N, m) on the model ``system``."""
        raise NotImplementedError


def min_error_step(e: np.ndarray, gte: np.ndarray) -> float:
    """Returns β = ‖e‖²/‖Gᵀe‖², the step along Gᵀe that minimises ‖u⁺ − u_∞‖ when
    e = G(u_∞ − u) (the minimal-error method): ‖u⁺ − u_∞‖² falls by
    β‖e‖²·(2 − c)c for the step c·β, 0 < c < 2. e (N, p), Gᵀe (N, m)."""
    den = float(np.sum(gte * gte))
    return float(np.sum(e * e)) / den if den > 0.0 else 0.0


def power_norm(system: LinearSystem, horizon: int) -> float:
    """Returns ‖G‖₂ of ``system`` over ``horizon`` samples by power iteration
    (:func:`~ilc_mj.control.lifted.lifted_norm`, 60 iterations at most, rtol 1e-8); for an
    LTI system kept per process on its contents (:func:`~ilc_mj.control.lifted.per_process`:
    the bench's tasks of one plant and horizon share it)."""

    def compute() -> float:
        return lifted.lifted_norm(system, horizon, iterations=60, rtol=1e-8, seed=0)

    if system.time_varying:
        return compute()
    return lifted.per_process("lifted_norm", (system, horizon, 60, 1e-8, 0), compute)


def riccati_gains(system: LinearSystem, horizon: int, q, r, s) -> laws.RiccatiGains:
    """Returns :func:`~ilc_mj.control.laws.variants.riccati_gains` of ``system`` over
    ``horizon`` samples; for an LTI system kept per process on its contents and the weights
    (:func:`~ilc_mj.control.lifted.per_process`), its arrays read-only."""
    if system.time_varying:
        return laws.riccati_gains(system, horizon, q, r, s)

    def compute() -> laws.RiccatiGains:
        gains = laws.riccati_gains(system, horizon, q, r, s)
        weights = {k: np.array(getattr(gains, k)) for k in "qrs"}  # copies: never a caller's array
        gains = dataclasses.replace(gains, **weights)
        for x in (gains.q, gains.r, gains.s, gains.k, gains.huu_inv, gains.acl_t):
            x.setflags(write=False)
        return gains

    n_x, m, _ = system.shape
    size = 8 * horizon * (m * n_x + m * m + n_x * n_x)  # k, huu_inv, acl_t
    return lifted.per_process("riccati_gains", (system, horizon, q, r, s), compute, nbytes=size)


class GradientPolicy(ModelBasedPolicy):
    """Gradient ILC (:func:`~ilc_mj.control.laws.variants.gradient_update`), β by
    :class:`GradientGains` ``step``; ``betas`` keeps every β used."""

    def __init__(self, gains: GradientGains, horizon: int, action_spec, plant: PlantModel | None = None):
        super().__init__(gains, horizon, action_spec, plant)
        self.betas: list[float] = []
        self._norm: tuple[LinearSystem, float] | None = None

    def lifted_norm(self, system: LinearSystem) -> float:
        """Returns ‖G‖₂ of ``system`` over the trial (power iteration), kept per model."""
        if self._norm is None or self._norm[0] is not system:
            self._norm = (system, power_norm(system, self.horizon))
        return self._norm[1]

    def step(self, u, e, system):
        g = self.gains
        if g.step == "bound":
            beta = g.beta * 2.0 / self.lifted_norm(system) ** 2
        else:
            gte = lifted.adjoint(system, e)
            base = laws.optimal_step(system, gte) if g.step == "optimal" else min_error_step(e, gte)
            beta = g.beta * base
        self.betas.append(beta)
        return laws.gradient_update(u, e, system, beta)

    def frequency_factor(self, g_model, g_plant):
        return np.abs(1.0 - self.betas[0] * np.conj(g_model) * g_plant)

    def predicted_factor(self, system):
        beta = self.betas[0]
        s_min, s_max = self.sigma_min(), self.lifted_norm(system)
        return {
            "factor": max(abs(1.0 - beta * s_max**2), abs(1.0 - beta * s_min**2)),
            "factor_method": "max |1 − βσ²| at σ_min (frequency response) and σ_max (power iteration)",
            "beta": beta,
            "step_bound": 2.0 / s_max**2,
            "sigma_min": s_min,
            "sigma_max": s_max,
        }


class NormOptimalPolicy(ModelBasedPolicy):
    """Norm-optimal ILC (:func:`~ilc_mj.control.laws.variants.norm_optimal_update`), Riccati
    form; the gains are computed once for the LTI model, per update for the LTV one."""

    def __init__(self, gains: NormOptimalGains, horizon: int, action_spec, plant: PlantModel | None = None):
        super().__init__(gains, horizon, action_spec, plant)
        self._riccati: tuple[LinearSystem, laws.RiccatiGains] | None = None

    def riccati(self, system: LinearSystem, q: float, r: float, s: float) -> laws.RiccatiGains:
        """Returns the Riccati gains of ``system`` over the trial, kept per model
        (:func:`riccati_gains`)."""
        if self._riccati is None or self._riccati[0] is not system:
            start = time.perf_counter()
            self._riccati = (system, riccati_gains(system, self.horizon, q, r, s))
            self.setup_seconds.append(time.perf_counter() - start)
        return self._riccati[1]

    def step(self, u, e, system):
        g = self.gains
        return laws.norm_optimal_update(
            u, e, system, g.q, g.r, g.s, gains=self.riccati(system, g.q, g.r, g.s)
        )

    def frequency_factor(self, g_model, g_plant):
        g = self.gains
        return np.abs(
            1.0 - (g.q * np.conj(g_model) * g_plant + g.s) / (g.q * np.abs(g_model) ** 2 + g.r + g.s)
        )

    def predicted_factor(self, system):
        g = self.gains
        s_min = self.sigma_min()
        return {
            "factor": g.r / (g.q * s_min**2 + g.r + g.s),
            "factor_method": "r/(qσ_min² + r + s), σ_min from the frequency response",
            "sigma_min": s_min,
        }


class ConstrainedPolicy(NormOptimalPolicy):
    """Constrained norm-optimal ILC (:class:`~ilc_mj.control.laws.variants.ConstrainedQP`,
    the state-space QP), bounded by the deliverable range; the QP (its Riccati gains, and
    OSQP's factorisation where a bound is reached) is set up once for the LTI model, per
    update for the LTV one. ``solver_info`` keeps OSQP's iterations, status and solve time
    per update (``iter`` 0, status ``free optimum feasible`` where the unconstrained
    optimum met the bounds: then the update is the norm-optimal law's, bitwise). The
    theory's factor is the unconstrained law's."""

    def __init__(self, gains: ConstrainedGains, horizon: int, action_spec, plant: PlantModel | None = None):
        super().__init__(gains, horizon, action_spec, plant)
        self._qp: tuple[LinearSystem, laws.ConstrainedQP] | None = None
        self.solver_info: list[dict[str, Any]] = []

    def step(self, u, e, system):
        g = self.gains
        if self._qp is None or self._qp[0] is not system:
            free = self.riccati(system, g.q, g.r, g.s)  # a setup of its own (setup_seconds)
            start = time.perf_counter()
            qp = laws.ConstrainedQP(
                system, self.horizon, g.q, g.r, g.s, self.u_lower, self.u_upper, g.rate, gains=free
            )
            self._qp = (system, qp)
            self.setup_seconds.append(time.perf_counter() - start)
        qp = self._qp[1]
        u_next = qp.solve(u, e, self.iteration)
        info = qp.info
        self.solver_info.append(
            {"iter": int(info.iter), "status": str(info.status), "solve_s": round(float(info.solve_time), 4)}
        )
        return u_next

    def theory(self):
        out = super().theory()
        if out:
            out["osqp"] = list(self.solver_info)
        return out


class InversionPolicy(NormOptimalPolicy):
    """Model-inversion ILC (:func:`~ilc_mj.control.laws.variants.inversion_update`), Riccati
    form with Q = 1, R = ε."""

    def step(self, u, e, system):
        g = self.gains
        return laws.inversion_update(
            u, e, system, g.alpha, g.eps, gains=self.riccati(system, 1.0, g.eps, 0.0)
        )

    def frequency_factor(self, g_model, g_plant):
        g = self.gains
        return np.abs(1.0 - g.alpha * np.conj(g_model) * g_plant / (np.abs(g_model) ** 2 + g.eps))

    def predicted_factor(self, system):
        g = self.gains
        s_min = self.sigma_min()
        low = s_min**2 / (s_min**2 + g.eps)
        # at σ_max, σ²/(σ² + ε) is within ε/σ_max² of 1: |1 − α| bounds that end
        return {
            "factor": max(abs(1.0 - g.alpha * low), abs(1.0 - g.alpha)),
            "factor_method": "max |1 − ασ²/(σ² + ε)| at σ_min (frequency response) and σ → ∞",
            "sigma_min": s_min,
        }


def probe_scale(u: np.ndarray, e: np.ndarray, amplitude: float, lower, upper) -> float:
    """Returns γ for the probe u + γ T e (N, m): |γ|·max|e| = ``amplitude`` where the range
    [lower, upper] leaves room, else the largest |γ| that keeps the probe inside it, of
    the sign with more room (the estimate T(y_probe − y)/γ holds for either sign).
    Raises IlcError when neither sign leaves room; returns ``amplitude`` for e = 0."""
    te = laws.time_reverse(e)
    peak = float(np.max(np.abs(te)))
    if peak == 0.0:
        return amplitude
    lower = np.broadcast_to(lower, u.shape)
    upper = np.broadcast_to(upper, u.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(te > 0, (upper - u) / te, np.where(te < 0, (lower - u) / te, np.inf))
        down = np.where(te > 0, (u - lower) / te, np.where(te < 0, (u - upper) / te, np.inf))
    wanted = amplitude / peak
    room_up, room_down = float(np.min(up)), float(np.min(down))
    gamma = min(wanted, room_up) if room_up >= room_down else -min(wanted, room_down)
    if abs(gamma) < 1e-6 * wanted:
        raise IlcError(
            f"model_free: no room for a probe inside the actuator range [{np.min(lower)}, {np.max(upper)}]"
        )
    return gamma


class ModelFreePolicy(VariantPolicy):
    """Model-free gradient ILC: after learning trial i the runner runs one probe trial
    u_i + γ T e_i (:func:`~ilc_mj.control.laws.variants.probe_input`), and
    Gᵀe_i = T(e_i − e_probe)/γ (= T(y_probe − y_i)/γ,
    :func:`~ilc_mj.control.laws.variants.adjoint_estimate`) gives
    u_{i+1} = u_i + β Gᵀe_i. Probe trials are not iterations: :attr:`iteration` counts
    learning trials, ``extra_trials`` the probes; ``betas`` and ``gammas`` keep β and γ."""

    def __init__(self, gains: ModelFreeGains, horizon: int, action_spec, plant: PlantModel | None = None):
        super().__init__(gains, horizon, action_spec, plant)
        self._probe: np.ndarray | None = None
        self._e_base: np.ndarray | None = None
        self._gamma = 0.0
        self.extra_trials = 0
        self.betas: list[float] = []
        self.gammas: list[float] = []

    def next_trial_kind(self) -> str:
        return "probe" if self._probe is not None else "learn"

    def trial_input(self) -> np.ndarray:
        return self.u_ff if self._probe is None else self._probe

    def learn(self, record):
        start = time.perf_counter()
        e = np.asarray(record["error"], dtype=float)
        g = self.gains
        if self._probe is None:  # learning trial i done: probe u_i + γ T e_i next
            self._gamma = probe_scale(self.u_ff, e, g.probe_amplitude, self.u_lower, self.u_upper)
            self._probe = laws.probe_input(self.u_ff, e, self._gamma)
            self._e_base = e.copy()
            self.gammas.append(self._gamma)
            return
        gte = laws.adjoint_estimate(self._e_base, e, self._gamma)  # e_i − e_probe = y_probe − y_i
        beta = g.beta * (min_error_step(self._e_base, gte) if g.step == "min_error" else 1.0)
        self.betas.append(beta)
        self.u_ff = self.project(laws.model_free_update(self.u_ff, gte, beta))
        self._probe = None
        self.extra_trials += 1
        self.update_seconds.append(time.perf_counter() - start)

    def end_trial(self) -> None:
        probing = self._pending and self._probe is not None
        super().end_trial()
        if probing:  # a probe is an extra experiment, not an iteration
            self.iteration -= 1
