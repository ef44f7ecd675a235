"""Adaptive ILC of the flexible SRV02 link with a smooth dead-zone inverse (thesis §3.2.3).

One controller, :class:`FlexibleAdaptivePolicy`, with the dead-zone inverse as a switch
(``inverse = "smooth" | "none" | "exact"``). The pure update functions below are the
thesis' equations, one each; the policy holds the state and calls them.

Sign convention. The thesis writes e_th = θ − θ_d; the suite's one convention is
e = θ_d − θ (observation ``error``), so e_th = −e. Everything here is converted once:

* eq. 3.74, read as θ̇_r = θ̇_d − λ·e_th = θ̇_d + λ·e, θ̈_r = θ̈_d + λ·ė (the reference
  velocity of Slotine–Li). The printed θ̇_r = λ·e_i drops θ̇_d (s would not vanish on the
  reference, where θ̇ = θ̇_d ≠ 0) and its sign makes s = 0 mean ė_th = +λe_th (unstable):
  a typo (docs/thesis_notes.md, "Eq. 3.74").
* eq. 3.76, s = θ̇ − θ̇_r = −(ė + λe): the thesis' s (positive when the hub runs ahead).
  The recorded signal ``s`` is this s.

Where the thesis is open (documented choices):

* Regressor. Θ = [Θ_θ | Θ_p] is split per row of eq. 3.60 and *reduced* to the terms a
  voltage-driven hub and a one-coordinate link keep:
  Y_θ = [θ̈_r, θ̇_r, p̈_r, 0, 0, 0]  (hub inertia, viscous + back-EMF damping, link
  coupling M_θp), Y_p = [0, 0, 0, p̈_r, ṗ_r, p]  (link inertia M_pp, damping η₁,
  stiffness g_p/p). Units: per-volt equivalents (V·s²/rad, V·s/rad, V·s²/m; the p row
  in the same "per unit input" scale). All six are physically positive, which is what
  the ε-branch of eq. 3.82 keeps them.
* ṗ_r. Eq. 3.75, Y_p(p̈_r, ṗ_r, p)·Θ̂ = α·tanh(ṗ − ṗ_r) + ŵ_p, is a first-order ODE for
  ṗ_r; it is integrated with the control step (explicit Euler), ṗ_r(0) = ṗ(0) as the
  thesis says, so r(0) = 0. p is the tip deflection (m) of ``ilc_mj.plants.srv02_flex``.
* Θ̂ (eq. 3.82) is a vector adapted within a trial (explicit Euler with the control step)
  and carried across trials (eq. 3.83, Θ̂₁(0) = δ); ŵ_θ, ŵ_p are time functions (N,)
  learned between trials (eqs. 3.80–3.81, gain ``phi``: the text's ξ, Table 3.1's φ).
* Dead-zone parameters ξ̂ = [m̂_r, m̂_r b̂_r, m̂_l, m̂_l b̂_l] (eq. 3.71) in the dead-zone
  convention of docs/conventions.md §3, b_l ≤ 0 ≤ b_r, so the true m_l b_l ≤ 0.
  Adapted by eq. 3.73, ξ̂̇ = −Γ ψ̄ s with ψ̄ of eq. 3.72, explicit Euler, projected onto a
  box with m̂ > 0, m̂_r b̂_r ≥ 0 ≥ m̂_l b̂_l, and carried across trials like Θ̂. Γ is not in Table 3.1
  (``gamma_dz``, default 0.1: the reasons are at :class:`FlexibleGains`).
* Q-filter. ``q_cutoff`` > 0 low-passes ŵ_θ, ŵ_p after every update (zero phase), the
  usual ILC robustness filter (default 1 Hz); 0 is the law as printed. Learning ŵ(t) from
  s(t) at the same sample slowly amplifies content above ~1 Hz from trial to trial on
  this plant.
* The action is clipped to the actuator range (±10 V) by :class:`ILCPolicy`; ξ̂ adapts
  with the command actually sent.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ilc_mj.control.laws.deadzone import deadzone_inverse
from ilc_mj.control.laws.flexible import (
    Vec,
    learn_disturbance,
    p_reference_accel,
    reference_velocity,
    regressors,
    sliding_s,
    smooth_inverse_scalar,
    theta_rate,
    theta_step,
    tracking_torque,
    xi_step,
)
from ilc_mj.control.policies.base import ILCPolicy
from ilc_mj.env.spec import LawContext
from ilc_mj.schema import bounds

INVERSES = ("smooth", "none", "exact")
N_THETA = 6  # [J, B, M_θp | M_pp, η₁, k_p], see the module docstring


# --- gains and policy ------------------------------------------------------------------


@dataclass(frozen=True)
class FlexibleGains:
    """Flexible-arm adaptive ILC (eqs. 3.63–3.83). Defaults: thesis Table 3.1, and ours
    for the two gains it leaves open, ``gamma_dz`` and ``q_cutoff`` (below).

    ``inverse``: ``"smooth"`` (eqs. 3.63–3.64 with ξ̂ adapted by 3.73, the thesis design),
    ``"none"`` (u_d sent as it is, Figs 3.22–3.23), ``"exact"`` (eq. 3.61 inverted with the
    true parameters ``oracle_*`` — a reference row only, it needs ``oracle = true``; the
    task loader then fills them from the task's ``[deadzone]``, :meth:`task_defaults`).
    ``gamma_dz``: Γ of eq. 3.73, which Table 3.1 does not list; 0.1, measured without the
    Q-filter: Γ = γ = 0.5 leaves ξ̂ biased after trial 1 (m̂_l b̂_l → −0.18 against the
    true −0.085, RMS e stalls at 0.068° by trial 10 against 0.078° without the inverse),
    Γ = 2 goes unstable in trial 4, Γ = 0.1–0.2 reach ≈ 0.026° at trial 10 (0.05: 0.058°);
    Γ = 0.1 ends at ξ̂ ≈ [0.92, 0.20, 0.96, −0.10] (true [1, 0.28, 0.85, −0.085]).
    ``xi0``: initial ξ̂ (Table 3.1 magnitudes; m̂_l b̂_l negative: docs/thesis_notes.md).
    ``m_min``/``m_max``/``mb_max``: the box ξ̂ is projected on; ``theta_bound``: Θ̂ ∈
    [0, bound]; ``w_bound``: |ŵ| ≤ bound (V); ``q_cutoff``: Q-filter (Hz, 0 = none, the
    law as printed), 1 Hz: without it the same-sample learning slowly amplifies 1–2 Hz
    content (max |p| 1.0 → 1.7 mm from trial 6 to 10, still growing); the reference
    (0.05 Hz) and the disturbance (0.24 Hz) are well below it. ``learning = false`` keeps
    the in-trial adaptation and drops ŵ's learning.
    """

    lam: float = field(default=5.0, metadata=bounds(lo=0.0, lo_open=True, doc="λ (1/s)"))
    alpha: float = field(default=0.1, metadata=bounds(lo=0.0, lo_open=True))
    eps: float = field(default=1e-3, metadata=bounds(lo=0.0, lo_open=True))
    eps1: float = field(default=1e-5, metadata=bounds(lo=0.0, lo_open=True))
    beta: float = field(default=2.0, metadata=bounds(lo=0.0, lo_open=True))
    gamma: float = field(default=0.5, metadata=bounds(lo=0.0))
    delta: float = field(default=0.1, metadata=bounds(lo=0.0, lo_open=True))
    phi: float = field(default=0.5, metadata=bounds(lo=0.0))
    mu: float = field(default=0.2, metadata=bounds(lo=0.0))
    eps0: float = field(default=0.01, metadata=bounds(lo=0.0, lo_open=True))
    inverse: str = "smooth"
    gamma_dz: float = field(default=0.1, metadata=bounds(lo=0.0))
    xi0: tuple[float, ...] = (1.0, 0.01, 1.0, -0.01)
    m_min: float = field(default=0.1, metadata=bounds(lo=0.0, lo_open=True))
    m_max: float = field(default=10.0, metadata=bounds(lo=0.0, lo_open=True))
    mb_max: float = field(default=2.0, metadata=bounds(lo=0.0))
    theta_bound: float = field(default=10.0, metadata=bounds(lo=0.0, lo_open=True))
    w_bound: float = field(default=10.0, metadata=bounds(lo=0.0, lo_open=True))
    q_cutoff: float = field(default=1.0, metadata=bounds(lo=0.0, doc="Q-filter cutoff (Hz)"))
    oracle: bool = False
    oracle_b_r: float | None = None
    oracle_b_l: float | None = None
    oracle_m_r: float | None = None
    oracle_m_l: float | None = None
    learning: bool = True

    def __post_init__(self):
        if self.inverse not in INVERSES:
            raise ValueError(f"inverse must be one of {', '.join(INVERSES)}, got {self.inverse!r}")
        if len(self.xi0) != 4:
            raise ValueError(f"xi0 must have 4 entries [m_r, m_r b_r, m_l, m_l b_l], got {self.xi0}")
        m_r, mrbr, m_l, mlbl = self.xi0
        if not (m_r > 0 and m_l > 0 and mrbr >= 0 >= mlbl):
            raise ValueError(f"xi0 needs m_r, m_l > 0 and m_r b_r >= 0 >= m_l b_l, got {self.xi0}")
        if not self.m_min < self.m_max:
            raise ValueError(f"m_min must be < m_max, got {self.m_min}, {self.m_max}")
        oracle = (self.oracle_b_r, self.oracle_b_l, self.oracle_m_r, self.oracle_m_l)
        if self.inverse == "exact":
            if not self.oracle or any(x is None for x in oracle):
                raise ValueError(
                    "inverse = 'exact' reads the true dead-zone: it needs oracle = "
                    "true and oracle_b_r, oracle_b_l, oracle_m_r, oracle_m_l"
                )
        elif self.oracle or any(x is not None for x in oracle):
            raise ValueError("oracle parameters are only for inverse = 'exact'")

    @classmethod
    def task_defaults(cls, given: Mapping[str, Any], task: LawContext) -> dict[str, tuple[Any, str]]:
        """Returns, with ``oracle = true`` only, the true dead-zone as ``oracle_*``, by gain,
        with where each was read: the task's ``[deadzone]``, or the identity (b = 0, m = 1)
        when the task has none. Without ``oracle = true`` the law never sees them."""
        if given.get("oracle") is not True:
            return {}
        dz = task.deadzone
        if dz is None:
            identity = {"b_r": 0.0, "b_l": 0.0, "m_r": 1.0, "m_l": 1.0}
            return {f"oracle_{k}": (v, "no [deadzone]: the identity") for k, v in identity.items()}
        return {
            f"oracle_{k}": (getattr(dz, k), f"deadzone.{k} ({task.sources.get(f'deadzone.{k}', 'default')})")
            for k in ("b_r", "b_l", "m_r", "m_l")
        }


class FlexibleAdaptivePolicy(ILCPolicy):
    """Adaptive ILC with smooth dead-zone inverse for the flexible link (thesis §3.2.3).

    Per control step: s, r (eqs. 3.74–3.77), u_d (eq. 3.79), v = DI(u_d) (eq. 3.63 with
    ξ̂, or none, or the exact oracle inverse), then Θ̂ (eq. 3.82), ṗ_r (eq. 3.75) and ξ̂
    (eq. 3.73) advance one step. Between trials ŵ_θ += φ s, ŵ_p += φ r (eqs. 3.80–3.81);
    Θ̂ and ξ̂ carry over (eq. 3.83). The action is v (V, before the plant's dead-zone).

    Records ``s`` (rad/s), ``r`` (m/s), ``u_d`` (V, the desired actuator output) and
    ``p`` (m, the measured tip deflection);
    ``history`` keeps Θ̂ and ξ̂ at the end of every trial. Needs observations error, error_rate, reference_rate,
    reference_accel, tip_deflection (p, m), tip_deflection_rate (ṗ, m/s).
    """

    observes = ("tip_deflection", "tip_deflection_rate")

    def __init__(self, gains: FlexibleGains, horizon: int, action_spec):
        super().__init__(horizon, action_spec)
        if self.n_actions != 1:
            raise ValueError(f"FlexibleAdaptivePolicy drives one actuator, got {self.n_actions}")
        self.gains = gains
        self.learning = gains.learning
        self.w_theta = np.zeros(self.horizon)
        self.w_p = np.zeros(self.horizon)
        self.theta: Vec = (gains.delta,) * N_THETA  # Θ̂₁(0) = δ (eq. 3.83)
        self.xi: Vec = tuple(float(x) for x in gains.xi0)
        self.history: list[dict[str, Vec]] = []  # Θ̂, ξ̂ at the end of each trial
        self._v_lo, self._v_hi = float(self.lower[0]), float(self.upper[0])
        self._p_dot_r = 0.0
        self._dt = 0.0
        self._t_prev = 0.0
        self._w_theta_rows: list[float] = []  # ŵ_θ, ŵ_p of this trial as floats
        self._w_p_rows: list[float] = []

    def signal_names(self):
        return ("s", "r", "u_d", "p")

    def _inverse(self, u_d: float) -> float:
        g = self.gains
        if g.inverse == "smooth":
            return smooth_inverse_scalar(u_d, self.xi, g.eps0)
        if g.inverse == "exact":
            return float(deadzone_inverse(u_d, g.oracle_b_r, g.oracle_b_l, g.oracle_m_r, g.oracle_m_l))
        return u_d

    def act_arrays(self, k, t, e, e_dot, ref_rate, ref_accel, extra):
        g = self.gains
        (p,), (p_dot,) = extra  # tip deflection p (m), ṗ (m/s)
        if k == 0:
            self._p_dot_r = p_dot  # r_i(0) = 0
            self._w_theta_rows, self._w_p_rows = self.w_theta.tolist(), self.w_p.tolist()
        if k == 1 and not self._dt:
            self._dt = t - self._t_prev  # Δ, the control step (s)
        self._t_prev = t
        e, e_dot = e[0], e_dot[0]
        th_dot_r, th_dd_r = reference_velocity(e, e_dot, ref_rate[0], ref_accel[0], g.lam)
        s = sliding_s(e, e_dot, g.lam)
        r = p_dot - self._p_dot_r
        theta = self.theta
        p_dd_r = p_reference_accel(self._p_dot_r, p, r, self._w_p_rows[k], theta, g.alpha, g.eps)
        y_theta, y_p = regressors(th_dd_r, th_dot_r, p_dd_r, self._p_dot_r, p)
        u_d = tracking_torque(s, y_theta, theta, self._w_theta_rows[k], g.mu, g.beta)
        v = self._inverse(u_d)
        dt = self._dt  # 0 on the very first step of trial 1: no adaptation there
        if dt:
            self.theta = theta_step(
                theta, theta_rate(theta, y_theta, y_p, s, r, g.gamma, g.eps, g.eps1), dt, g.theta_bound
            )
            self._p_dot_r += dt * p_dd_r
            if g.inverse == "smooth":
                v_sent = min(max(v, self._v_lo), self._v_hi)
                self.xi = xi_step(self.xi, u_d, v_sent, s, g.gamma_dz, g.eps0, dt, g.m_min, g.m_max, g.mb_max)
        return (v,), (s, r, u_d, p)

    def learn(self, record):
        g = self.gains
        self.w_theta = learn_disturbance(
            self.w_theta, record["s"][:, 0], g.phi, g.w_bound, g.q_cutoff, self._dt
        )
        self.w_p = learn_disturbance(self.w_p, record["r"][:, 0], g.phi, g.w_bound, g.q_cutoff, self._dt)

    def end_trial(self) -> None:
        if self._pending:
            self.history.append({"theta": self.theta, "xi": self.xi})
        super().end_trial()
