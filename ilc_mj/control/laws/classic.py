"""Learning laws as small pure functions.

Arrays are (time, channel) for one trial: N samples t_0 … t_{N−1} (see
``ilc_mj.env.tracking`` for the timing convention), e = y_d − y. Inputs in actuator units
(V, N), errors in output units (rad, m). Nothing here keeps state; the policies in
``ilc_mj.control.policies`` hold the memory and call these between trials.
"""

from __future__ import annotations

import functools

import numpy as np


def shift_ahead(x: np.ndarray, lead: int) -> np.ndarray:
    """Returns x advanced by ``lead`` samples along time, the last sample held:
    out[k] = x[min(k + lead, N − 1)]."""
    if lead == 0:
        return x
    n = x.shape[0]
    return x[np.minimum(np.arange(n) + lead, n - 1)]


def p_type_update(u: np.ndarray, e: np.ndarray, p: float, lead: int = 0) -> np.ndarray:
    """P-type ILC (thesis eq. 2.4): u_{i+1}(k) = u_i(k) + p·e_i(k + lead).

    The thesis' plant is static (lead 0); a plant whose input reaches the output one
    sample later needs ``lead = 1`` for the learning matrix to have a non-zero diagonal.
    """
    return u + p * shift_ahead(e, lead)


def pd_type_update(u: np.ndarray, e: np.ndarray, e_dot: np.ndarray, gamma: float, r: float) -> np.ndarray:
    """PD-type (Arimoto) ILC (thesis eq. 3.29): u_{i+1} = u_i + Γ(ė_i − R·e_i).

    With e = y_d − y the thesis gains are Γ = 0.8 (V·s/rad), R = −0.12 (1/s).
    """
    return u + gamma * (e_dot - r * e)


def sliding_variable(e: np.ndarray, e_dot: np.ndarray, alpha: float) -> np.ndarray:
    """Returns s = ė + α·e (thesis eq. 3.47)."""
    return e_dot + alpha * e


def project(x: np.ndarray, bound) -> np.ndarray:
    """Projection of eqs. 2.33 / 2.44: each entry clipped to [−bound, bound] (bound > 0,
    a scalar or broadcastable per entry; ``inf`` leaves it free)."""
    return np.clip(x, -np.asarray(bound), np.asarray(bound))


def adaptive_update(
    h: np.ndarray,
    theta: np.ndarray,
    s: np.ndarray,
    regressor: np.ndarray,
    beta: float,
    gain_l: float,
    h_bound,
    theta_bound,
) -> tuple[np.ndarray, np.ndarray]:
    """Adaptive-type ILC memory update (thesis eqs. 3.48–3.49 with 2.33/2.44).

    H_{i+1} = Proj(H_i + β·L·s_i) and Θ̂_{i+1} = Proj(Θ̂_i + β·Yᵀ s_i), pointwise in time.

    Args:
      h: learned input H_i, (N, n_channels), actuator units.
      theta: parameter estimates Θ̂_i, (N, n_params).
      s: sliding variable s_i, (N, n_channels).
      regressor: Y, (N, n_channels, n_params).
      beta, gain_l: β and L (L scalar: L·I).
      h_bound, theta_bound: projection bounds T^b and Θ^b.
    """
    h_next = project(h + beta * gain_l * s, h_bound)
    theta_next = project(theta + beta * np.einsum("tcp,tc->tp", regressor, s), theta_bound)
    return h_next, theta_next


def adaptive_control(
    s: np.ndarray, h: np.ndarray, theta: np.ndarray, regressor: np.ndarray, beta: float, gain_l: float
) -> np.ndarray:
    """Adaptive-type ILC input (thesis eqs. 3.45–3.46): τ = β·L·s + H + Y·Θ̂ with Θ̂ the
    current trial's estimate Θ̂_i + β·Yᵀ·s_i (eq. 3.49), i.e. τ = β·(L + Y·Yᵀ)·s + H + Y·Θ̂_i.

    ``theta`` is the stored Θ̂_i. The proof's eq. 3.54 (−β²∫sᵀ(L + βYYᵀ)s) holds only with
    the updated estimate in the input: with Θ̂_i alone that term becomes −β²∫sᵀ(L − YYᵀ)s,
    positive once |Y|² > L, and the law diverges from trial 2 on the rigid arm at twice the
    thesis' speed (docs/thesis_notes.md, "Eq. 3.45").

    Works on one sample ((n_channels,), (n_channels,), (n_params,), (n_channels, n_params))
    or on a whole trial with a leading time axis.
    """
    y_s = np.einsum("...cp,...c->...p", regressor, s)  # Yᵀ·s
    return beta * gain_l * s + h + np.einsum("...cp,...p->...c", regressor, theta + beta * y_s)


def zero_phase_lowpass(x: np.ndarray, cutoff_hz: float, dt: float, order: int = 2) -> np.ndarray:
    """Returns x ((N,) or (N, ch)) low-pass filtered along time without phase lag: a Butterworth
    of ``order`` (default 2) run forward and backward (the ILC "Q filter"; magnitude |H|², the
    −6 dB point at ``cutoff_hz``). ``cutoff_hz <= 0``: x.

    The ends are padded by scipy's default odd reflection (a few samples): constants pass
    unchanged everywhere, ramps away from the ends. (A long odd padding, which would keep
    ramps exact up to the ends, lets the learned input at t = 0 — where the drone, at
    rest, cannot follow a reference that starts moving — grow from trial to trial.)
    """
    if cutoff_hz <= 0.0:
        return x
    from scipy import signal  # imported here: scipy.signal costs ~1.7 s at start-up

    if order < 1:
        raise ValueError(f"zero_phase_lowpass: order {order!r} must be >= 1")
    wn = min(cutoff_hz * 2.0 * dt, 0.99)
    padlen = min(3 * (order + 1), x.shape[0] - 1)  # = 3·max(len(a), len(b)), scipy's rule
    if order <= 2:
        b, a = butterworth(order, wn)
        return signal.filtfilt(b, a, x, axis=0, padtype="odd", padlen=padlen)
    # Above 2nd order the (b, a) polynomial form loses digits at low normalised cutoffs
    # (order 4 at 1 Hz / 500 Hz: 5e-8 relative, order 6: 2e-4): second-order sections.
    # (a copy: scipy's sosfilt takes only a writable array, though it does not write it)
    sos = np.array(butterworth(order, wn, sos=True))
    return signal.sosfiltfilt(sos, x, axis=0, padtype="odd", padlen=padlen)


@functools.lru_cache(maxsize=64)
def butterworth(order: int, wn: float, sos: bool = False):
    """Returns scipy's digital Butterworth low-pass of ``order`` at ``wn`` (the cut-off over
    the Nyquist frequency): (b, a), or its second-order sections (``sos``), as read-only
    arrays. Designed once per (order, wn, form) in a process: the same arrays each call,
    where designing them again took half of a filter's time on a 2000-sample trial."""
    from scipy import signal

    if sos:
        coefficients = (signal.butter(order, wn, output="sos"),)
    else:
        coefficients = signal.butter(order, wn)
    for c in coefficients:
        c.setflags(write=False)
    return coefficients[0] if sos else coefficients
