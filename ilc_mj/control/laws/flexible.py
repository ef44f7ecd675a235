"""The flexible-arm adaptive ILC of thesis §3.2.3 (eqs. 3.63–3.83) as pure functions, one
per equation; the policy in ``ilc_mj.control.policies.flexible`` holds the state and calls
them. Sign convention and the choices where the thesis is open: that module's docstring."""

from __future__ import annotations

import math
import operator

import numpy as np

from ilc_mj.control.laws import classic as laws

# --- pure laws -------------------------------------------------------------------------
# Scalar (float / tuple) functions: the policy calls them at every 2 ms control step, where
# numpy's per-call overhead on 1–6-element arrays would cost more than the physics. For the
# same reason no generator expressions and no builtin min/max calls: conditional
# expressions written as CPython's min/max decide (``max(x, lo)`` is ``lo if lo > x else
# x``, ``min(x, hi)`` is ``hi if hi < x else x``, NaN and signed zeros included), so the
# results are bitwise those of the plain formulas.


def _same_length(a: Vec, b: Vec) -> None:
    if len(a) != len(b):
        raise ValueError(f"vectors of different lengths: {len(a)} and {len(b)}")


Vec = tuple[float, ...]


def reference_velocity(e, e_dot, ref_rate, ref_accel, lam: float):
    """Returns (θ̇_r, θ̈_r) of eq. 3.74 in the suite's sign: θ̇_r = θ̇_d + λe, θ̈_r = θ̈_d + λė.

    e = θ_d − θ (rad), ė (rad/s), θ̇_d (rad/s), θ̈_d (rad/s²); scalars or arrays alike.
    """
    return ref_rate + lam * e, ref_accel + lam * e_dot


def sliding_s(e, e_dot, lam: float):
    """Returns s = θ̇ − θ̇_r = −(ė + λe) (eq. 3.76, thesis sign), rad/s; scalars or arrays."""
    return -(e_dot + lam * e)


def p_reference_accel(
    p_dot_r: float, p: float, r: float, w_p: float, theta: Vec, alpha: float, eps: float
) -> float:
    """Returns p̈_r from eq. 3.75 solved for it (our reduced Y_p = [p̈_r, ṗ_r, p]):

    Θ̂₄ p̈_r + Θ̂₅ ṗ_r + Θ̂₆ p = α·tanh(r) + ŵ_p,  r = ṗ − ṗ_r  (m/s², p in m).
    Θ̂₄ is kept ≥ ε by eq. 3.82; the division uses max(Θ̂₄, ε).
    """
    m_pp = theta[3]
    return (alpha * math.tanh(r) + w_p - theta[4] * p_dot_r - theta[5] * p) / (eps if eps > m_pp else m_pp)


def regressors(th_dd_r: float, th_dot_r: float, p_dd_r: float, p_dot_r: float, p: float) -> tuple[Vec, Vec]:
    """Returns (Y_θ, Y_p), each (6,): Y_θ = [θ̈_r, θ̇_r, p̈_r, 0, 0, 0],
    Y_p = [0, 0, 0, p̈_r, ṗ_r, p] (our reduced regressor of eq. 3.60/3.78)."""
    return (th_dd_r, th_dot_r, p_dd_r, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, p_dd_r, p_dot_r, p)


def tracking_torque(s: float, y_theta: Vec, theta: Vec, w_theta: float, mu: float, beta: float) -> float:
    """Returns the desired actuator output u_d = −μ tanh(βs) + Y_θ Θ̂ − ŵ_θ (eq. 3.79), V."""
    _same_length(y_theta, theta)
    # sum() from 0 over the products in order: the same additions as Σ_j Y_θ,j Θ̂_j
    return -mu * math.tanh(beta * s) + sum(map(operator.mul, y_theta, theta)) - w_theta


def theta_rate(
    theta: Vec, y_theta: Vec, y_p: Vec, s: float, r: float, gamma: float, eps: float, eps1: float
) -> Vec:
    """Returns Θ̂̇ of eq. 3.82: Θ_u = −(Y_θᵀ s + Y_pᵀ r), and per entry j
    γ·Θ_u,j if Θ̂_j ≥ ε, else γ·√(Θ_u,j² + ε₁) (which pushes Θ̂_j back above ε)."""
    sqrt = math.sqrt
    return tuple(
        [
            gamma * u if th >= eps else gamma * sqrt(u * u + eps1)
            for th, u in zip(
                theta, [-(a * s + b * r) for a, b in zip(y_theta, y_p, strict=True)], strict=True
            )
        ]
    )


def theta_step(theta: Vec, rate: Vec, dt: float, bound: float) -> Vec:
    """Returns Θ̂ + Δ·Θ̂̇ (explicit Euler over one control step Δ, s), clipped to [0, bound]."""
    moved = [th + dt * d for th, d in zip(theta, rate, strict=True)]
    floored = [0.0 if 0.0 > x else x for x in moved]  # max(x, 0)
    return tuple([bound if bound < x else x for x in floored])  # min(x, bound)


def smooth_inverse_scalar(u_d: float, xi: Vec, eps0: float) -> float:
    """Returns v = φ_r (u_d + m̂_r b̂_r)/m̂_r + φ_l (u_d + m̂_l b̂_l)/m̂_l (eqs. 3.63–3.64),
    the scalar twin of :func:`ilc_mj.control.laws.deadzone.smooth_inverse`; V."""
    phi_r = 0.5 * (1.0 + math.tanh(u_d / eps0))
    return phi_r * (u_d + xi[1]) / xi[0] + (1.0 - phi_r) * (u_d + xi[3]) / xi[2]


def psi_bar(u_d: float, v: float, eps0: float) -> Vec:
    """Returns ψ̄ = [−φ_r v, φ_r, −φ_l v, φ_l] of eq. 3.72 (φ of eq. 3.64 at u_d)."""
    phi_r = 0.5 * (1.0 + math.tanh(u_d / eps0))
    phi_l = 1.0 - phi_r
    return (-phi_r * v, phi_r, -phi_l * v, phi_l)


def xi_step(
    xi: Vec,
    u_d: float,
    v: float,
    s: float,
    gamma_dz: float,
    eps0: float,
    dt: float,
    m_min: float,
    m_max: float,
    mb_max: float,
) -> Vec:
    """Returns ξ̂ after one control step Δ of ξ̂̇ = −Γ ψ̄ s (eq. 3.73, explicit Euler),
    projected onto m̂ ∈ [m_min, m_max], 0 ≤ m̂_r b̂_r ≤ mb_max, −mb_max ≤ m̂_l b̂_l ≤ 0.

    ξ̂ = [m̂_r, m̂_r b̂_r, m̂_l, m̂_l b̂_l]; v is the command actually sent (V).
    """
    k = -gamma_dz * s * dt
    m_r, mrbr, m_l, mlbl = xi
    p0, p1, p2, p3 = psi_bar(u_d, v, eps0)
    a, b, c, d = m_r + k * p0, mrbr + k * p1, m_l + k * p2, mlbl + k * p3
    # min(max(x, lo), hi) per entry, as conditional expressions (see the top of the module)
    a = m_min if m_min > a else a
    b = 0.0 if 0.0 > b else b
    c = m_min if m_min > c else c
    lo = -mb_max
    d = lo if lo > d else d
    return (
        m_max if m_max < a else a,
        mb_max if mb_max < b else b,
        m_max if m_max < c else c,
        0.0 if 0.0 < d else d,
    )


def learn_disturbance(
    w: np.ndarray, sliding: np.ndarray, phi: float, bound: float, q_cutoff_hz: float = 0.0, dt: float = 0.0
) -> np.ndarray:
    """Returns ŵ_i = Q[ŵ_{i−1} + φ·s_i] (eq. 3.80; eq. 3.81 with r), clipped to ±bound; (N,).

    Q is the usual zero-phase ILC Q-filter (:func:`ilc_mj.control.laws.classic.zero_phase_lowpass`) with
    cutoff ``q_cutoff_hz`` for samples ``dt`` s apart; 0 is the thesis' law as printed (Q = 1).
    """
    w_next = laws.zero_phase_lowpass(w + phi * sliding, q_cutoff_hz if dt else 0.0, dt)
    return np.clip(w_next, -bound, bound)
