"""The dead-zone inverses a controller puts in front of the actuator (thesis eqs. 3.62–3.64),
in the sign convention of :func:`ilc_mj.env.deadzone.deadzone`: b_l ≤ 0 ≤ b_r, slopes
m_l, m_r > 0. Pure, broadcasting over arrays; u and v in actuator units (V)."""

from __future__ import annotations

import numpy as np


def deadzone_inverse(u, b_r: float, b_l: float, m_r: float, m_l: float) -> np.ndarray:
    """Returns the exact right inverse v with DZ(v) = u (v = 0 for u = 0)."""
    u = np.asarray(u, dtype=float)
    return np.where(u > 0, u / m_r + b_r, np.where(u < 0, u / m_l + b_l, 0.0))


def smooth_weights(u, eps0: float) -> tuple[np.ndarray, np.ndarray]:
    """Returns (φ_r, φ_l) of eq. 3.64: φ_r = e^{u/ε₀}/(e^{u/ε₀} + e^{−u/ε₀}), φ_l = 1 − φ_r."""
    phi_r = 0.5 * (1.0 + np.tanh(np.asarray(u, dtype=float) / eps0))  # same value, no overflow
    return phi_r, 1.0 - phi_r


def smooth_inverse(u, xi_hat, eps0: float) -> np.ndarray:
    """Returns the smooth inverse v of eq. 3.63 for the desired actuator output u.

    ``xi_hat`` = [m̂_r, m̂_r·b̂_r, m̂_l, m̂_l·b̂_l] (eq. 3.71):
    v = φ_r (u + m̂_r b̂_r)/m̂_r + φ_l (u + m̂_l b̂_l)/m̂_l. As ε₀ → 0 with exact
    estimates it tends to :func:`deadzone_inverse`.
    """
    m_r, mrbr, m_l, mlbl = (float(x) for x in xi_hat)
    phi_r, phi_l = smooth_weights(u, eps0)
    u = np.asarray(u, dtype=float)
    return phi_r * (u + mrbr) / m_r + phi_l * (u + mlbl) / m_l
