"""The hierarchical (sliding-surface) ILC of the QDrone and the gimbal (thesis §4.2), as
pure functions: the memory update between trials and the control law inside one.
Arrays are (time, channel), e = y_d − y."""

from __future__ import annotations

import numpy as np

from ilc_mj.control.laws import classic as laws


def sliding_ilc_update(
    h: np.ndarray,
    theta: np.ndarray,
    s: np.ndarray,
    regressor: np.ndarray,
    beta: float,
    gain_l,
    gamma,
    h_bound,
    theta_bound,
    lead: int = 0,
    q_cutoff_hz: float = 0.0,
    dt: float = 0.01,
    rho: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Memory update of the hierarchical ILC, pointwise in time, one parameter per channel.

    H_{i+1} = Proj(Q[H_i + ρ·β·L·s_i(· + lead)]) (eqs. 4.13–4.14) and
    Θ̂_{i+1} = Proj(Q[Θ̂_i + ρ·β·Γ·Y·s_i(· + lead)]) (eqs. 4.26–4.27, the first case
    of 4.27 read with "≥" as in eq. 2.44: docs/thesis_notes.md; Γ = 0: no parameter
    learning). ``lead`` (samples), the zero-phase low-pass Q
    (:func:`ilc_mj.control.laws.classic.zero_phase_lowpass`) and the learning-rate ratio ρ are our
    additions, where the thesis leaves the filter open: its continuous-time proof has H
    act at once, but here H reaches the position through the attitude loop and the 40 ms
    rotor lag, and the plain law (lead 0, Q off, ρ = 1) grows the error from iteration 3
    on the free-flight tasks, at the frequencies where that lag passes 90°.

    Args:
      h, theta: H_i and Θ̂_i, (N, ch), input units and parameter units.
      s: sliding variables s_i = ė + α·e, (N, ch).
      regressor: Y per sample and channel, (N, ch).
      beta: β (scalar); gain_l, gamma: L and Γ per channel, (ch,) or scalars.
      h_bound, theta_bound: projection bounds U^b, Θ^b, (ch,) or scalars.
      lead: samples s_i is advanced by (the last sample held); q_cutoff_hz, dt: Q's
        cut-off (Hz, ≤ 0: off) and the sample time (s); rho: ρ (1: the thesis' rate).
    """
    s_lead = rho * laws.shift_ahead(s, lead)
    y_lead = laws.shift_ahead(regressor, lead)
    h_next = laws.zero_phase_lowpass(h + beta * np.asarray(gain_l) * s_lead, q_cutoff_hz, dt)
    theta_next = laws.zero_phase_lowpass(theta + beta * np.asarray(gamma) * y_lead * s_lead, q_cutoff_hz, dt)
    return laws.project(h_next, h_bound), laws.project(theta_next, theta_bound)


def sliding_ilc_control(
    s: np.ndarray, h: np.ndarray, theta: np.ndarray, regressor: np.ndarray, beta: float, gain_l, gamma
) -> np.ndarray:
    """Returns u = Θ̂·Y + β·(L + Γ·Y²)·s + H (eqs. 4.21 + 4.28), per channel, any shape."""
    return theta * regressor + beta * (gain_l + gamma * regressor * regressor) * s + h
