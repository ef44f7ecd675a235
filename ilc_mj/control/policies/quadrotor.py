"""Hierarchical adaptive ILC for the QDrone and the gimbal (thesis §4.2).

Structure (thesis §4.2). Every loop is the thesis' sliding-surface ILC, channel by channel:

    s = ė + α·e,   u = Θ̂·Y + β·(L + Γ·Y²)·s + H          (eqs. 4.5, 4.21, 4.28 / 4.35, 4.57, 4.64)
    H_{i+1} = Proj(H_i + β·L·s_i)                            (eqs. 4.13–4.14 / 4.49–4.50)
    Θ̂_{i+1} = Proj(Θ̂_i + β·Γ·Y·s_i)                         (eqs. 4.26–4.27 / 4.62–4.63)

pointwise in time (H, Θ̂ are (N, channels) tables), with e = y_d − y (the thesis writes
e = q − q_d, so its −βLS is our +βLs) and α per channel (the thesis' surfaces, eq. 4.6,
have α = 1). Where the thesis leaves the filter open, the updates add a time lead, a
zero-phase Q filter and a rate ratio ρ (:func:`sliding_ilc_update`: why, and how to switch
them off). Without parameter learning (§4.2.1.1 / §4.2.2.1)
Θ̂ stays at its nominal value Θ̂₁ and Γ = 0: the term Θ̂₁·Y is then the nominal model
compensation C = D̂·(q̈_d + α·ė) plus gravity. ``learning = false`` freezes H and Θ̂ too:
the same controller as a plain feedback baseline.

* **Position loop** (§4.2.2), channels x, y, z: the plant is the point mass of eq. 4.4,
  m·q̈ = F − m·g·e_z + U_a, so D = m·I, Y = q̈_d + α·ė (+ g on z) and Θ = m (one parameter
  per channel, Θ̂₁ = the nominal mass; the thesis' sim_z uses Θ̂_z1 = 1.1). Its output, the
  desired force F (N, world frame), is turned into the thrust U₁ = F·b₃ (b₃ the measured
  body z axis) and roll/pitch commands by inverting the thrust direction of eq. 4.1
  exactly: with F' = R_z(−ψ)·F, θ_c = atan2(F'_x, F'_z), φ_c = atan2(−F'_y, √(F'_x² + F'_z²)),
  each clipped to ±``tilt_limit``. (Eq. 4.3 is the small-angle form: ẍ = g·θ, ÿ = −g·φ.)
* **Attitude loop** (§4.2.1), channels roll, pitch, yaw: D = diag(I_x, I_y, I_z) (nominal
  Quanser values, models/README.md), Y = q̈_c + α·ė, Θ = the inertia. It tracks the position loop's φ_c, θ_c
  and the reference's ψ_d; the rates of φ_c, θ_c are taken as 0 (they are not available
  analytically, and differencing them would feed the position loop's noise-free but sharp
  changes straight into the torques) — the learning removes the repetitive lag this leaves.
* **Mixer**: U = A·f from the model's rotor sites and reaction-torque gears
  (:func:`allocation_matrix`), f = A⁻¹·U, each rotor clipped to its ``ctrlrange``
  (:func:`mix`). At saturation the yaw torque is given up first (scaled down until every
  rotor fits), then each rotor is clipped: thrust and roll/pitch keep priority.

The controller never reads the true mass, payload or rotor scale: it uses its own nominal
``mass``/``ixx``/``iyy``/``izz`` (the gains', by default the nominal model's airframe,
:func:`nominal_airframe`), and the nominal model's geometry and gravity.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ilc_mj.control.laws.hierarchical import sliding_ilc_update
from ilc_mj.control.policies.base import ILCPolicy, stack_rows
from ilc_mj.env.spec import LawContext
from ilc_mj.plants import plant_module
from ilc_mj.plants.qdrone import allocation_matrix, mix_list
from ilc_mj.schema import bounds

AIRFRAME = "qdrone"  # the drone's body in models/qdrone.xml and gimbal.xml


@dataclass(frozen=True)
class Airframe:
    """The nominal rotorcraft as ``models/<plant>.xml`` defines it, no payload, no
    disturbance: what the controller may know of the plant."""

    mass: float  # kg, the airframe body with everything it carries
    inertia: tuple[float, float, float]  # kg·m², principal, about the body axes
    gravity: float  # m/s², |g| of the model's <option gravity> (along −z)
    allocation: tuple[tuple[float, ...], ...]  # A of U = A·f (:func:`allocation_matrix`)


@functools.cache
def nominal_airframe(plant: str) -> Airframe:
    """Returns the airframe of the nominal model ``models/<plant>.xml`` (read once)."""
    model = plant_module(plant).build_model()
    body = model.body(AIRFRAME)
    a = allocation_matrix(model)
    return Airframe(
        mass=float(body.subtreemass[0]),
        inertia=tuple(float(v) for v in body.inertia),
        gravity=float(-model.opt.gravity[2]),
        allocation=tuple(tuple(float(v) for v in row) for row in a),
    )


def nominal_mixer(plant: str) -> tuple[np.ndarray, np.ndarray]:
    """Returns (A, A⁻¹) of the nominal model ``models/<plant>.xml`` (no disturbances)."""
    a = np.array(nominal_airframe(plant).allocation)
    return a, np.linalg.inv(a)


# gains --------------------------------------------------------------------------------


@dataclass(frozen=True)
class GimbalILCGains:
    """Attitude-loop ILC (thesis §4.2.1). Units: α in 1/s, L in N·m·s/rad, bounds in N·m.

    The defaults are the gains every gimbal task runs. ``lead_att`` (s), ``q_cutoff`` (Hz)
    and ``rho`` are the learning's lead, Q filter and rate ratio (:func:`sliding_ilc_update`);
    lead 0, cut-off 0 and ρ = 1 give the thesis' law.

    Nominal model (the controller's own estimates): ``mass`` (kg) sets the collective thrust
    m̂·g the gimbal tasks hold; ``ixx``, ``iyy``, ``izz`` (kg·m²) are Θ̂₁. Left out (None),
    they are the nominal model's airframe, without payload (:func:`nominal_airframe`; the
    task loader fills them in, :meth:`task_defaults`); a task may give its own estimate.
    ``gamma_att`` is Γ of the parameter law (used only with ``parameter_learning``),
    ``theta_bound_att`` its projection bound (kg·m²).
    """

    learning: bool = True
    parameter_learning: bool = False
    beta: float = field(default=1.0, metadata=bounds(lo=0.0, lo_open=True))
    mass: float | None = field(default=None, metadata=bounds(lo=0.0, lo_open=True, doc="kg, m̂"))
    ixx: float | None = field(default=None, metadata=bounds(lo=0.0, lo_open=True, doc="kg·m²"))
    iyy: float | None = field(default=None, metadata=bounds(lo=0.0, lo_open=True, doc="kg·m²"))
    izz: float | None = field(default=None, metadata=bounds(lo=0.0, lo_open=True, doc="kg·m²"))
    alpha_att: float = field(
        default=6.0, metadata=bounds(lo=0.0, lo_open=True, doc="1/s, roll/pitch surfaces")
    )
    alpha_yaw: float = field(default=3.0, metadata=bounds(lo=0.0, lo_open=True))
    l_att: float = field(default=0.06, metadata=bounds(lo=0.0, doc="N·m·s/rad"))
    l_yaw: float = field(default=0.06, metadata=bounds(lo=0.0))
    h_bound_att: float = field(default=0.3, metadata=bounds(lo=0.0, lo_open=True, doc="N·m, eq. 4.14"))
    h_bound_yaw: float = field(default=0.1, metadata=bounds(lo=0.0, lo_open=True))
    gamma_att: float = field(default=1.0e-3, metadata=bounds(lo=0.0))
    theta_bound_att: float = field(default=0.1, metadata=bounds(lo=0.0, lo_open=True, doc="kg·m², eq. 4.27"))
    lead_att: float = field(default=0.05, metadata=bounds(lo=0.0, doc="learning lead (s), ours"))
    # ours: 2 Hz on the gimbal (the drone's position loop filters at 0.8 Hz, DroneILCGains)
    q_cutoff: float = field(default=2.0, metadata=bounds(lo=0.0, doc="Q filter (Hz), 0: off"))
    rho: float = field(
        default=0.5, metadata=bounds(lo=0.0, lo_open=True, doc="learning rate ratio (ours; thesis 1)")
    )

    @classmethod
    def task_defaults(cls, given: Mapping[str, Any], task: LawContext) -> dict[str, tuple[Any, str]]:
        """Returns the nominal mass and inertia of the task's model, by gain, with where
        each was read (the loader uses them where no task layer gives the gain)."""
        frame = nominal_airframe(task.plant)
        where = f"models/{task.plant}.xml"
        ixx, iyy, izz = frame.inertia
        return {"mass": (frame.mass, where), "ixx": (ixx, where), "iyy": (iyy, where), "izz": (izz, where)}


@dataclass(frozen=True)
class DroneILCGains(GimbalILCGains):
    """Position loop (§4.2.2) over the attitude loop (§4.2.1). Position units: α in 1/s,
    L in N·s/m, H bounds in N, Γ in kg²/(N·s) (Θ = mass), Θ bound in kg; ``tilt_limit``
    (rad) bounds the roll/pitch commands; ``lead_pos`` (s) is the position learning's lead.
    ``learn_attitude = false`` keeps the attitude loop pure feedback (the position loop
    still learns). The defaults are the gains every QDrone task runs."""

    alpha_xy: float = field(default=1.0, metadata=bounds(lo=0.0, lo_open=True, doc="1/s (thesis: 1)"))
    alpha_z: float = field(
        default=2.0, metadata=bounds(lo=0.0, lo_open=True, doc="1/s (ours: a stiffer altitude loop)")
    )
    l_xy: float = field(default=2.2, metadata=bounds(lo=0.0, doc="N·s/m, feedback β·L·s and learning rate"))
    l_z: float = field(default=4.5, metadata=bounds(lo=0.0))
    h_bound_xy: float = field(default=3.0, metadata=bounds(lo=0.0, lo_open=True, doc="N, U^b of eq. 4.50"))
    h_bound_z: float = field(default=5.0, metadata=bounds(lo=0.0, lo_open=True))
    gamma_pos: float = field(default=0.02, metadata=bounds(lo=0.0, doc="Γ of Θ = mass"))
    theta_bound_pos: float = field(
        default=3.0, metadata=bounds(lo=0.0, lo_open=True, doc="kg, Θ^b of eq. 4.63")
    )
    tilt_limit: float = field(default=0.35, metadata=bounds(lo=0.0, lo_open=True, hi=1.2))
    lead_pos: float = field(
        default=0.3, metadata=bounds(lo=0.0, doc="learning lead (s), ours: the thesis' law has none")
    )
    learn_attitude: bool = True
    # the drone filters its learning at 0.8 Hz (the gimbal's attitude loop alone: 2 Hz)
    q_cutoff: float = field(default=0.8, metadata=bounds(lo=0.0, doc="Q filter (Hz), 0: off"))


# policies -----------------------------------------------------------------------------


class _SlidingILC:
    """The memory of one loop: H, Θ̂ and this trial's s and Y, each (N, ch)."""

    def __init__(
        self,
        horizon: int,
        theta0: np.ndarray,
        beta: float,
        gain_l: np.ndarray,
        gamma: np.ndarray,
        h_bound: np.ndarray,
        theta_bound: np.ndarray,
        lead_s: float = 0.0,
        q_cutoff_hz: float = 0.0,
        dt: float = 0.01,
        rho: float = 1.0,
    ):
        n = len(theta0)
        self.lead_s, self.q_cutoff_hz, self.dt, self.rho = lead_s, q_cutoff_hz, dt, rho
        self.beta, self.gain_l, self.gamma = beta, gain_l, gamma
        self.h_bound, self.theta_bound = h_bound, theta_bound
        self.h = np.zeros((horizon, n))
        self.theta = np.tile(np.asarray(theta0, dtype=float), (horizon, 1))
        self.s = np.zeros((horizon, n))
        self.y = np.zeros((horizon, n))
        # per-step gains β·L and β·Γ as plain floats (Γ·Y² is added where Γ ≠ 0); the
        # tables as row lists, so that a step costs a few float operations
        self._bl = (beta * np.asarray(gain_l, dtype=float)).tolist()
        self._bg = (beta * np.asarray(gamma, dtype=float)).tolist()
        self._param = bool(np.any(gamma))
        self._rows()

    def _rows(self) -> None:
        # H and Θ̂ read a sample at a time as floats from flat views of the arrays (the same
        # doubles as tolist's, without building N lists every trial)
        self.h, self.theta = np.ascontiguousarray(self.h), np.ascontiguousarray(self.theta)
        self._h_flat = memoryview(self.h).cast("B").cast("d")
        self._theta_flat = memoryview(self.theta).cast("B").cast("d")
        # s and Y are written at every sample of the trial: rows of zeros shared until then
        n, width = self.s.shape
        zero = [0.0] * width
        self._width = width
        self._s_rows = [zero] * n
        self._y_rows = [zero] * n

    def control(self, k: int, s: list[float], y: list[float]) -> list[float]:
        """Returns u = Θ̂(k)·Y + β·(L + Γ·Y²)·s + H(k) per channel; records s and Y."""
        self._s_rows[k] = s
        self._y_rows[k] = y
        i = self._width * k
        h, th = self._h_flat[i : i + self._width], self._theta_flat[i : i + self._width]
        if self._width == 3:  # both loops' three channels, unrolled: the same operations, in order
            (h0, h1, h2), (t0, t1, t2), (y0, y1, y2), (s0, s1, s2) = h, th, y, s
            l0, l1, l2 = self._bl
            if self._param:
                g0, g1, g2 = self._bg
                return [
                    t0 * y0 + (l0 + g0 * y0 * y0) * s0 + h0,
                    t1 * y1 + (l1 + g1 * y1 * y1) * s1 + h1,
                    t2 * y2 + (l2 + g2 * y2 * y2) * s2 + h2,
                ]
            return [t0 * y0 + l0 * s0 + h0, t1 * y1 + l1 * s1 + h1, t2 * y2 + l2 * s2 + h2]
        if self._param:
            return [
                t * y_c + (bl + bg * y_c * y_c) * s_c + h_c
                for t, y_c, bl, bg, s_c, h_c in zip(th, y, self._bl, self._bg, s, h, strict=False)
            ]
        return [t * y_c + bl * s_c + h_c for t, y_c, bl, s_c, h_c in zip(th, y, self._bl, s, h, strict=False)]

    def learn(self) -> None:
        n = len(self._s_rows)
        self.s = stack_rows(self._s_rows, n)
        self.y = stack_rows(self._y_rows, n)
        self.h, self.theta = sliding_ilc_update(
            self.h,
            self.theta,
            self.s,
            self.y,
            self.beta,
            self.gain_l,
            self.gamma,
            self.h_bound,
            self.theta_bound,
            round(self.lead_s / self.dt),
            self.q_cutoff_hz,
            self.dt,
            self.rho,
        )
        self._rows()


class _RotorPolicy(ILCPolicy):
    """Shared by both plants: the nominal mixer and its rotor range."""

    plant = "qdrone"

    def __init__(self, gains, horizon: int, action_spec):
        super().__init__(horizon, action_spec)
        self.gains = gains
        self.learning = gains.learning
        self.airframe = nominal_airframe(self.plant)
        self.allocation, self.allocation_inv = nominal_mixer(self.plant)
        self._lo = [float(v) for v in self.lower]
        self._hi = [float(v) for v in self.upper]
        self._a_inv = self.allocation_inv.tolist()
        self._t0 = 0.0
        self.dt = 0.01  # s; replaced by the observed control period in the first trial

    def _clock(self, k: int, t: float) -> None:
        """Learns the control period from the first two samples' time t (s)."""
        if k < 2:
            if k == 1 and t > self._t0:
                self.dt = t - self._t0
                for loop in self._loops():
                    loop.dt = self.dt
            self._t0 = t

    def _loops(self) -> tuple[_SlidingILC, ...]:
        return ()

    def _mass(self, g) -> float:
        """Returns m̂ (kg): the gains' estimate, else the nominal model's."""
        return self.airframe.mass if g.mass is None else g.mass

    def _inertia(self, g) -> tuple[float, float, float]:
        """Returns Θ̂₁ = (I_x, I_y, I_z) (kg·m²): the gains' estimates, else the model's."""
        given = (g.ixx, g.iyy, g.izz)
        return tuple(m if v is None else v for v, m in zip(given, self.airframe.inertia, strict=True))

    def _attitude_loop(self, g) -> _SlidingILC:
        param = g.parameter_learning
        zero = np.zeros(3)
        return _SlidingILC(
            self.horizon,
            np.array(self._inertia(g)),
            g.beta,
            np.array([g.l_att, g.l_att, g.l_yaw]),
            np.full(3, g.gamma_att) if param else zero,
            np.array([g.h_bound_att, g.h_bound_att, g.h_bound_yaw]),
            np.full(3, g.theta_bound_att),
            g.lead_att,
            g.q_cutoff,
            self.dt,
            g.rho,
        )

    def signal_names(self):
        return ("s",)


class GimbalILCPolicy(_RotorPolicy):
    """Attitude loop alone on the gimbal: roll and yaw tracked, pitch torque 0 (the gimbal
    has no pitch joint), collective thrust held at the nominal m̂·g. Records ``s``
    (roll, yaw)."""

    plant = "gimbal"

    def __init__(self, gains: GimbalILCGains, horizon: int, action_spec):
        super().__init__(gains, horizon, action_spec)
        self.attitude = self._attitude_loop(gains)
        self._alpha = (gains.alpha_att, gains.alpha_yaw)
        self._thrust = float(self._mass(gains) * self.airframe.gravity)

    def act_arrays(self, k, t, e, e_dot, ref_rate, ref_accel, extra):
        self._clock(k, t)
        e_r, e_y = e  # roll, yaw
        ed_r, ed_y = e_dot
        acc_r, acc_y = ref_accel
        a_r, a_y = self._alpha
        s = [ed_r + a_r * e_r, 0.0, ed_y + a_y * e_y]
        y = [acc_r + a_r * ed_r, 0.0, acc_y + a_y * ed_y]
        tau = self.attitude.control(k, s, y)
        u = [self._thrust, tau[0], 0.0, tau[2]]
        return mix_list(u, self._a_inv, self._lo, self._hi), ((s[0], s[2]),)

    def learn(self, record):
        self.attitude.learn()

    def _loops(self):
        return (self.attitude,)


class DroneILCPolicy(_RotorPolicy):
    """Position loop → (U₁, φ_c, θ_c), attitude loop → (τ_x, τ_y, τ_z), mixer → rotors.
    Records ``s`` on the output channels (x, y, z, yaw)."""

    plant = "qdrone"
    observes = ("euler", "euler_rates")

    def __init__(self, gains: DroneILCGains, horizon: int, action_spec):
        super().__init__(gains, horizon, action_spec)
        g = gains
        zero = np.zeros(3)
        self.position = _SlidingILC(
            self.horizon,
            np.full(3, self._mass(g)),
            g.beta,
            np.array([g.l_xy, g.l_xy, g.l_z]),
            np.full(3, g.gamma_pos) if g.parameter_learning else zero,
            np.array([g.h_bound_xy, g.h_bound_xy, g.h_bound_z]),
            np.full(3, g.theta_bound_pos),
            g.lead_pos,
            g.q_cutoff,
            self.dt,
            g.rho,
        )
        self.attitude = self._attitude_loop(g)
        self._alpha_p = (g.alpha_xy, g.alpha_xy, g.alpha_z)
        self._alpha_a = (g.alpha_att, g.alpha_att, g.alpha_yaw)
        self._fz_min = 0.1 * self._mass(g) * self.airframe.gravity
        self._gravity = self.airframe.gravity

    def act_arrays(self, k, t, e, e_dot, ref_rate, ref_accel, extra):
        self._clock(k, t)
        ex, ey, ez, epsi = e  # x, y, z, yaw
        edx, edy, edz, edpsi = e_dot
        ax, ay, az, apsi = ref_accel
        (roll, pitch, yaw), (roll_rate, pitch_rate, _) = extra

        # position loop: desired world force F (N), s = ė + α·e, Y = q̈_d + α·ė (+ g on z)
        px, py, pz = self._alpha_p
        s_p = [edx + px * ex, edy + py * ey, edz + pz * ez]
        y_p = [ax + px * edx, ay + py * edy, az + pz * edz + self._gravity]
        fx, fy, fz = self.position.control(k, s_p, y_p)
        fz = max(fz, self._fz_min)
        cy, sy = math.cos(yaw), math.sin(yaw)
        fxb = cy * fx + sy * fy  # F in the yaw frame, R_z(−ψ)·F
        fyb = -sy * fx + cy * fy
        lim = self.gains.tilt_limit
        pitch_c = min(max(math.atan2(fxb, fz), -lim), lim)
        roll_c = min(max(math.atan2(-fyb, math.hypot(fxb, fz)), -lim), lim)
        cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
        # U₁ = F·b₃ with b₃ the measured body z axis (the thrust direction of eq. 4.1)
        thrust = max(fx * (cy * sp * cr + sy * sr) + fy * (sy * sp * cr - cy * sr) + fz * cp * cr, 0.0)

        # attitude loop: torques (N·m); the commands' own rates are taken as 0
        qr, qp, qy = self._alpha_a
        ed_a = (-roll_rate, -pitch_rate, edpsi)
        s_a = [ed_a[0] + qr * (roll_c - roll), ed_a[1] + qp * (pitch_c - pitch), edpsi + qy * epsi]
        y_a = [qr * ed_a[0], qp * ed_a[1], apsi + qy * edpsi]
        tau = self.attitude.control(k, s_a, y_a)

        f = mix_list([thrust, tau[0], tau[1], tau[2]], self._a_inv, self._lo, self._hi)
        return f, ((s_p[0], s_p[1], s_p[2], s_a[2]),)

    def learn(self, record):
        self.position.learn()
        if self.gains.learn_attitude:
            self.attitude.learn()

    def _loops(self):
        return (self.position, self.attitude)
