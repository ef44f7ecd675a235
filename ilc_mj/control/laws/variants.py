"""The ILC update laws of the literature, as pure functions on one trial.

Arrays are (time, channel): u (N, m) in actuator units (V, N), e = y_d − y (N, p) in output
units (rad, m). The lifted model is y = G u + d with G lower block-triangular (the Markov
parameters of the linearisation, of the closed loop for a plant with feedback); a ``model``
argument is either a :class:`~ilc_mj.control.lifted.LinearSystem` (applied by simulation
and its adjoint, never as a dense matrix) or the dense G ((N·p) × (N·m), flattened rows
k·p + i). Weights are per sample and time-invariant: ``q`` (p×p), ``r``, ``s`` (m×m), or
scalars for multiples of I; ‖e‖²_Q = Σ_k e_kᵀ Q e_k.

Families (i the iteration):

* ``qpd``: u⁺ = Q(u + L e), L e = k_p e(k+l) + k_d ė(k+l), Q a zero-phase Butterworth;
  monotone where |Q(1 − L G)| < 1 (:func:`qpd_frequency_factor`, :func:`qpd_iteration_matrix`).
* ``gradient``: u⁺ = u + β Gᵀ e; monotone for 0 < β < 2/‖G‖²; β* = ‖Gᵀe‖²/‖G Gᵀe‖².
* ``norm_optimal`` (Amann, Owens & Rogers 1996): u⁺ = argmin ‖e⁺‖²_Q + ‖u⁺ − u‖²_R + ‖u⁺‖²_S,
  u⁺ = u + (GᵀQG + R + S)⁻¹(GᵀQ e − S u): lifted (Cholesky) or by a time-varying Riccati
  recursion (LQ tracking of the error system, backward then forward, O(N n³) for the gains
  and O(N n²) per update).
* ``constrained``: the norm-optimal cost with u_min ≤ u⁺ ≤ u_max and |u⁺(k+1) − u⁺(k)| ≤ rate,
  a sparse QP per iteration solved by OSQP.
* ``inversion``: u⁺ = u + α (GᵀG + εI)⁻¹ Gᵀ e: the norm-optimal step with Q = I, R = εI.
* ``model_free``: the gradient law with Gᵀe measured: for an LTI SISO plant Gᵀ = T G T
  (T the time reversal), so Gᵀe = T(y(u + γ T e) − y(u))/γ from one extra trial.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import scipy.linalg
from scipy import sparse

from ilc_mj.control.laws.classic import shift_ahead, zero_phase_lowpass
from ilc_mj.control.lifted import (
    LinearSystem,
    Model,
    adjoint,
    forward,
    lifted_norm,
    operator_matrix,
)
from ilc_mj.errors import IlcError

# --- weights ---------------------------------------------------------------------------------


def weight_matrix(w, dim: int, name: str = "weight") -> np.ndarray:
    """Returns a per-sample weight as a (dim, dim) symmetric matrix: a scalar w gives w·I."""
    w = np.asarray(w, dtype=float)
    if w.ndim == 0:
        return float(w) * np.eye(dim)
    if w.shape != (dim, dim):
        raise ValueError(f"{name}: expected a scalar or a ({dim}, {dim}) matrix, got shape {w.shape}")
    if not np.allclose(w, w.T):
        raise ValueError(f"{name}: the weight matrix must be symmetric")
    return w


def _weights(q, r, s, p: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns (Q, R, S) as matrices; Q, S ⪰ 0 and R + S ≻ 0 (the update is then unique)."""
    qm, rm, sm = weight_matrix(q, p, "q"), weight_matrix(r, m, "r"), weight_matrix(s, m, "s")
    for name, w in (("q", qm), ("s", sm), ("r", rm)):
        if np.min(np.linalg.eigvalsh(w)) < 0.0:
            raise ValueError(f"{name}: the weight must be positive semi-definite")
    if np.min(np.linalg.eigvalsh(rm + sm)) <= 0.0:
        raise ValueError("r + s: must be positive definite (r > 0 for the norm-optimal update)")
    return qm, rm, sm


def _add_block_diagonal(h: np.ndarray, w: np.ndarray, n: int) -> None:
    """Adds I_n ⊗ W to the dense (n·m)² matrix h in place (no n² temporary)."""
    m = w.shape[0]
    diag = np.diag_indices(n)
    for i in range(m):
        for j in range(m):
            h[i::m, j::m][diag] += w[i, j]  # basic slices are views: writes reach h


def _block_diag(w: np.ndarray, n: int) -> sparse.csc_matrix:
    """Returns I_n ⊗ W (sparse): a per-sample weight over the lifted vector."""
    return sparse.kron(sparse.identity(n, format="csc"), sparse.csc_matrix(w), format="csc")


def norm_optimal_cost(u_next: np.ndarray, u: np.ndarray, e: np.ndarray, model: Model, q, r, s=0.0) -> float:
    """Returns J = ‖e⁺‖²_Q + ‖u⁺ − u‖²_R + ‖u⁺‖²_S with e⁺ = e − G(u⁺ − u) on the model."""
    du = np.asarray(u_next, dtype=float) - u
    e_next = np.asarray(e, dtype=float) - forward(model, du)
    qm, rm, sm = weight_matrix(q, e.shape[1]), weight_matrix(r, u.shape[1]), weight_matrix(s, u.shape[1])
    return float(
        np.einsum("ki,ij,kj->", e_next, qm, e_next)
        + np.einsum("ki,ij,kj->", du, rm, du)
        + np.einsum("ki,ij,kj->", u_next, sm, u_next)
    )


# --- qpd: the Q-filtered P/PD heuristic --------------------------------------------------------


def qpd_learning(e: np.ndarray, e_dot: np.ndarray, kp: float, kd: float, lead: int) -> np.ndarray:
    """Returns L e = k_p e(k+l) + k_d ė(k+l), (N, ch), the last sample held past the end.

    Units: k_p in input per output unit (V/rad), k_d in V·s/rad.
    """
    return kp * shift_ahead(e, lead) + kd * shift_ahead(e_dot, lead)


def qpd_update(
    u: np.ndarray,
    e: np.ndarray,
    kp: float,
    kd: float,
    lead: int,
    cutoff_hz: float,
    dt: float,
    order: int = 2,
    e_dot: np.ndarray | None = None,
) -> np.ndarray:
    """Q-filtered PD-type ILC: u⁺ = Q(u + L e), (N, ch).

    Args:
      u, e: (N, ch), actuator and output units (one input per output channel).
      kp, kd, lead: the learning filter L (:func:`qpd_learning`), lead l in samples.
      cutoff_hz, order: the zero-phase Butterworth Q (``cutoff_hz <= 0``: Q = I).
      dt: the sample period Δ (s).
      e_dot: ė (N, ch); default the central difference of e (``np.gradient``), the form that
        :func:`qpd_learning_matrix` describes.
    """
    if e_dot is None:
        e_dot = np.gradient(e, dt, axis=0)
    return zero_phase_lowpass(u + qpd_learning(e, e_dot, kp, kd, lead), cutoff_hz, dt, order)


def qpd_learning_matrix(n: int, kp: float, kd: float, lead: int, dt: float) -> np.ndarray:
    """Returns the n×n matrix of L (SISO, ė by central differences), for predictions."""
    return operator_matrix(lambda x: qpd_learning(x, np.gradient(x, dt), kp, kd, lead), n)


def lowpass_matrix(n: int, cutoff_hz: float, dt: float, order: int = 2) -> np.ndarray:
    """Returns the n×n matrix of the zero-phase Q filter (SISO; it is linear, padding too)."""
    return operator_matrix(lambda x: zero_phase_lowpass(x, cutoff_hz, dt, order), n)


def qpd_iteration_matrix(
    g: np.ndarray, kp: float, kd: float, lead: int, cutoff_hz: float, dt: float, order: int = 2
) -> np.ndarray:
    """Returns M = Q(I − L G) (SISO, dense G n×n): u_{i+1} = M u_i + const, so the law converges
    iff ρ(M) < 1 and monotonically in ‖u − u_∞‖₂ when ‖M‖₂ < 1 (lifted.induced_norm)."""
    n = g.shape[0]
    lm = qpd_learning_matrix(n, kp, kd, lead, dt)
    return lowpass_matrix(n, cutoff_hz, dt, order) @ (np.eye(n) - lm @ g)


def frequency_response(system: LinearSystem, freqs_hz: np.ndarray, dt: float) -> np.ndarray:
    """Returns G(e^{jωΔ}) = C (zI − A)⁻¹ B + D of an LTI system, (len(freqs), p, m).

    Every frequency in one stacked ``np.linalg.solve`` and one stacked product: LAPACK's
    solve and BLAS's product per frequency, as one call per frequency makes them (bitwise
    the same), 30× faster for the rigid arm's 4000 frequencies."""
    if system.time_varying:
        raise ValueError("frequency_response: needs an LTI LinearSystem")
    n = system.shape[0]
    z = np.exp(1j * 2.0 * np.pi * np.asarray(freqs_hz, dtype=float) * dt)
    resolvent = z[:, None, None] * np.eye(n) - system.a  # (F, n, n): zI − A per frequency
    x = np.linalg.solve(resolvent, np.broadcast_to(system.b, (z.size, *system.b.shape)))
    return system.c @ x + system.d


def qpd_frequency_factor(
    system: LinearSystem,
    freqs_hz: np.ndarray,
    dt: float,
    kp: float,
    kd: float,
    lead: int,
    cutoff_hz: float,
    order: int = 2,
) -> np.ndarray:
    """Returns |Q(e^{jω})|·|1 − L(e^{jω}) G(e^{jω})| (SISO LTI) at each frequency: the law is
    monotone in the band where it is < 1 (away from the trial's ends).

    L(z) = z^l (k_p + k_d (z − z⁻¹)/(2Δ)) (central difference); |Q| = |H_Butterworth|² (run
    forward and backward).
    """
    from scipy import signal  # imported here: scipy.signal costs ~1.7 s at start-up

    freqs_hz = np.asarray(freqs_hz, dtype=float)
    g = frequency_response(system, freqs_hz, dt)[:, 0, 0]
    z = np.exp(1j * 2.0 * np.pi * freqs_hz * dt)
    learn = z**lead * (kp + kd * (z - 1.0 / z) / (2.0 * dt))
    if cutoff_hz > 0.0:
        sos = signal.butter(order, min(cutoff_hz * 2.0 * dt, 0.99), output="sos")
        q = np.abs(signal.sosfreqz(sos, worN=2.0 * np.pi * freqs_hz * dt)[1]) ** 2
    else:
        q = np.ones_like(freqs_hz)
    return q * np.abs(1.0 - learn * g)


# --- gradient -----------------------------------------------------------------------------------


def gradient_step_bound(model: Model, n: int) -> float:
    """Returns 2/‖G‖²: the gradient law is monotone for 0 < β below it (‖G‖ by SVD for a dense
    G, by power iteration for a LinearSystem: then keep a margin)."""
    return 2.0 / lifted_norm(model, n) ** 2


def optimal_step(model: Model, gte: np.ndarray) -> float:
    """Returns β* = ‖Gᵀe‖²/‖G Gᵀe‖² (steepest descent: minimises ‖e − β G Gᵀe‖ on the model)."""
    ggte = forward(model, gte)
    den = float(np.sum(ggte * ggte))
    return float(np.sum(gte * gte)) / den if den > 0.0 else 0.0


def gradient_update(u: np.ndarray, e: np.ndarray, model: Model, beta: float | None = None) -> np.ndarray:
    """Gradient (steepest-descent) ILC: u⁺ = u + β Gᵀ e, (N, m); Gᵀe by the adjoint pass.

    ``beta`` None: the optimal step β* (:func:`optimal_step`), monotone on the model.
    """
    gte = adjoint(model, e)
    step = optimal_step(model, gte) if beta is None else beta
    return u + step * gte


# --- norm-optimal ---------------------------------------------------------------------------


def norm_optimal_step_lifted(u: np.ndarray, e: np.ndarray, g: np.ndarray, q, r, s=0.0) -> np.ndarray:
    """Returns Δu = (GᵀQG + R + S)⁻¹ (GᵀQ e − S u), (N, m), by a Cholesky factorisation of the
    dense lifted Hessian (N·m)²: N = 4000 SISO is a 128 MB matrix, ~10 s to factor here."""
    n, p = e.shape
    m = u.shape[1]
    qm, rm, sm = _weights(q, r, s, p, m)
    qg = np.einsum("ij,kjc->kic", qm, g.reshape(n, p, n * m)).reshape(n * p, n * m)
    h = g.T @ qg
    _add_block_diagonal(h, rm + sm, n)
    rhs = qg.T @ e.reshape(-1) - (u @ sm.T).reshape(-1)
    return scipy.linalg.cho_solve(scipy.linalg.cho_factor(h), rhs).reshape(n, m)


@dataclass(frozen=True)
class RiccatiGains:
    """The e- and u-independent part of the Riccati norm-optimal update over N samples.

    Stage k of the error system z_{k+1} = A_k z_k + B_k Δ_k, ŷ_k = C_k z_k + D_k Δ_k (z_0 = 0)
    with cost (e_k − ŷ_k)ᵀQ(e_k − ŷ_k) + Δ_kᵀRΔ_k + (u_k + Δ_k)ᵀS(u_k + Δ_k). With
    H_uu = DᵀQD + R + S + BᵀP_{k+1}B, H_ux = DᵀQC + BᵀP_{k+1}A: ``k`` = −H_uu⁻¹H_ux (N, m, n),
    ``huu_inv`` = H_uu⁻¹ (N, m, m), ``acl_t`` = (A_k + B_k K_k)ᵀ (N, n, n);
    P_k = CᵀQC + AᵀP_{k+1}A + H_uxᵀK_k, P_N = 0.
    """

    system: LinearSystem  # LTV arrays of length N (broadcast views for an LTI model)
    q: np.ndarray
    r: np.ndarray
    s: np.ndarray
    k: np.ndarray
    huu_inv: np.ndarray
    acl_t: np.ndarray


def riccati_gains(model: LinearSystem, n: int, q, r, s=0.0) -> RiccatiGains:
    """Returns the Riccati gains of the norm-optimal update over ``n`` samples, O(n·n_x³).

    Reuse them for every iteration with the same model and weights (:func:`riccati_step`).
    """
    system = model.over(n)
    n_x, m, p = system.shape
    qm, rm, sm = _weights(q, r, s, p, m)
    # H_k = stage_k + M_kᵀ P_{k+1} M_k with M_k = [A_k B_k] and the stage Hessian
    # [[CᵀQC, CᵀQD], [DᵀQC, DᵀQD + R + S]]: one product per sample gives H_xx, H_ux, H_uu.
    extra = np.zeros((n_x + m, n_x + m))
    extra[n_x:, n_x:] = rm + sm
    if model.time_varying:
        cd = np.concatenate([system.c, system.d], axis=2)  # (N, p, n + m)
        stage = np.swapaxes(cd, 1, 2) @ qm @ cd + extra
        mk = np.concatenate([system.a, system.b], axis=2)  # (N, n, n + m)
    else:  # the same at every sample: computed once
        cd = np.concatenate([model.c, model.d], axis=1)
        stage = np.broadcast_to(cd.T @ qm @ cd + extra, (n, n_x + m, n_x + m))
        mk = np.broadcast_to(np.concatenate([model.a, model.b], axis=1), (n, n_x, n_x + m))
    mkt = np.swapaxes(mk, 1, 2)
    gain = np.empty((n, m, n_x))
    huu_inv = np.empty((n, m, m))
    pk = np.zeros((n_x, n_x))
    for k in range(n - 1, -1, -1):
        h = stage[k] + mkt[k] @ (pk @ mk[k])
        hux = h[n_x:, :n_x]
        huu_inv[k] = hi = 1.0 / h[n_x:, n_x:] if m == 1 else np.linalg.inv(h[n_x:, n_x:])
        gain[k] = gk = -(hi @ hux)
        pk = h[:n_x, :n_x] + hux.T @ gk
        pk += pk.T  # keeps P symmetric against round-off over long horizons
        pk *= 0.5
    at, bt = np.swapaxes(system.a, 1, 2), np.swapaxes(system.b, 1, 2)
    acl_t = at + np.swapaxes(gain, 1, 2) @ bt
    return RiccatiGains(system, qm, rm, sm, gain, huu_inv, acl_t)


def riccati_step(gains: RiccatiGains, u: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Returns the norm-optimal Δu (N, m) from precomputed gains, O(N n_x²): the affine part
    of the value function backward, then the optimal error system forward.

    q_x = −CᵀQe_k, q_u = −DᵀQe_k + S u_k; backward p_N = 0,
    p_k = q_x + K_kᵀq_u + (A_k + B_kK_k)ᵀp_{k+1}, f_k = −H_uu⁻¹(q_u + B_kᵀp_{k+1});
    forward z_0 = 0, Δ_k = K_k z_k + f_k, z_{k+1} = (A_k + B_kK_k) z_k + B_k f_k.
    """
    system = gains.system
    n = system.a.shape[0]
    if e.shape[0] != n or u.shape[0] != n:
        raise ValueError(f"riccati_step: the gains are for {n} samples, got u {u.shape}, e {e.shape}")
    qe = (e @ gains.q.T)[:, None, :]  # (N, 1, p)
    qx = -(qe @ system.c)[:, 0, :]
    qu = -(qe @ system.d)[:, 0, :] + u @ gains.s.T
    n_x = system.shape[0]
    drive = qx + (qu[:, None, :] @ gains.k)[:, 0, :]  # q_x + K_kᵀ q_u
    acl_t = gains.acl_t
    pv = np.zeros((n + 1, n_x))
    for k in range(n - 1, -1, -1):
        pv[k] = drive[k] + acl_t[k] @ pv[k + 1]
    btp = (pv[1:, None, :] @ system.b)[:, 0, :]  # (B_kᵀ p_{k+1})ᵀ
    ff = -((qu + btp)[:, None, :] @ np.swapaxes(gains.huu_inv, 1, 2))[:, 0, :]
    push = (system.b @ ff[:, :, None])[:, :, 0]  # B_k f_k
    acl = np.swapaxes(acl_t, 1, 2)
    z = np.zeros((n, n_x))
    for k in range(n - 1):
        z[k + 1] = acl[k] @ z[k] + push[k]
    return (gains.k @ z[:, :, None])[:, :, 0] + ff


def norm_optimal_update(
    u: np.ndarray,
    e: np.ndarray,
    model: Model,
    q=1.0,
    r=1e-3,
    s=0.0,
    gains: RiccatiGains | None = None,
) -> np.ndarray:
    """Norm-optimal ILC: u⁺ = u + (GᵀQG + R + S)⁻¹(GᵀQ e − S u), (N, m).

    A dense G is solved lifted (:func:`norm_optimal_step_lifted`); a LinearSystem by the
    Riccati recursion (:func:`riccati_gains` — pass ``gains`` to reuse them — and
    :func:`riccati_step`). Both give the same Δu to round-off.
    """
    if isinstance(model, np.ndarray):
        return u + norm_optimal_step_lifted(u, e, model, q, r, s)
    if gains is None:
        gains = riccati_gains(model, e.shape[0], q, r, s)
    return u + riccati_step(gains, u, e)


# --- inversion ---------------------------------------------------------------------------------


def inversion_update(
    u: np.ndarray,
    e: np.ndarray,
    model: Model,
    alpha: float = 1.0,
    eps: float = 1e-8,
    gains: RiccatiGains | None = None,
) -> np.ndarray:
    """Model-inversion ILC: u⁺ = u + α (GᵀG + εI)⁻¹ Gᵀ e, (N, m).

    (GᵀG + εI)⁻¹Gᵀe is the norm-optimal step with Q = I, R = εI, S = 0, so a LinearSystem is
    solved by the Riccati recursion (ε > 0 needed: with D = 0 the last input reaches no
    output). A dense G with ε = 0 uses the least-squares (pseudo-inverse) solution. α = 1,
    ε → 0 converges in one step on the exact model wherever G has full rank (a strictly
    proper plant: every sample but the first). ε in (output/input units)².
    """
    if eps < 0.0:
        raise ValueError(f"inversion_update: eps {eps!r} must be >= 0")
    if isinstance(model, np.ndarray):
        if eps == 0.0:
            du = np.linalg.lstsq(model, e.reshape(-1), rcond=None)[0].reshape(u.shape)
        else:
            du = norm_optimal_step_lifted(u, e, model, 1.0, eps, 0.0)
        return u + alpha * du
    if gains is None:
        gains = riccati_gains(model, e.shape[0], 1.0, eps, 0.0)
    return u + alpha * riccati_step(gains, u, e)


# --- constrained (OSQP) ---------------------------------------------------------------------

_OSQP_INFINITY = 1e30  # OSQP's own bound for "no bound"

OSQP_SETTINGS = {
    "eps_abs": 1e-6,
    "eps_rel": 1e-6,
    "max_iter": 20_000,
    "polishing": True,
    "verbose": False,
}
"""Default OSQP settings: tolerances 1000× OSQP's own, then polishing (the active-set
refinement that makes the result exact to round-off when it succeeds; ``info.status_polish``
1). Measured on the flexible arm (N = 300): 1e-9 costs 3× the ADMM iterations for the same
polished result."""

FREE_INFO = {"iter": 0, "status": "free optimum feasible", "status_val": None, "status_polish": None}
"""What :attr:`ConstrainedQP.info` holds (with ``solve_time``) when the unconstrained optimum
met every bound and OSQP was not called: no ADMM iterations."""


def _stacked_coo(blocks: np.ndarray, row0: np.ndarray, col0: np.ndarray):
    """Returns (rows, cols, vals) of blocks (K, r, c) placed at (row0[k], col0[k])."""
    k, r, c = blocks.shape
    ii, jj = np.meshgrid(np.arange(r), np.arange(c), indexing="ij")
    rows = (row0[:, None, None] + ii[None]).reshape(-1)
    cols = (col0[:, None, None] + jj[None]).reshape(-1)
    return rows, cols, blocks.reshape(-1)


class ConstrainedQP:
    """Norm-optimal ILC under input bounds: u⁺ = argmin ‖e⁺‖²_Q + ‖u⁺ − u‖²_R + ‖u⁺‖²_S subject
    to u_min ≤ u⁺ ≤ u_max and |u⁺(k+1) − u⁺(k)| ≤ rate (per sample, per channel).

    Each :meth:`solve` first takes the unconstrained optimum (the norm-optimal Δu: a
    Cholesky factor of the dense Hessian, or the Riccati recursion of
    :func:`riccati_gains` on a LinearSystem, both computed once) and returns it where it
    meets every bound: the QP is strictly convex in Δu (R + S ≻ 0), so a feasible
    unconstrained optimum is its solution (every inequality multiplier 0). Only otherwise is
    OSQP called: the QP is set up at the first such solve (OSQP factors its KKT matrix) and
    each later solve only updates the linear term and the bounds. On the catalogue's tasks the
    ±10 V range is never reached, and this costs one Riccati pass against OSQP's 25–1850
    ADMM iterations (rigid arm, N = 4000: 0.3–1.3 s per update). The result is then the
    norm-optimal update exact to round-off, where OSQP's was ADMM's to its tolerances (no
    active set: nothing to polish; on the catalogue's runs within 6e-10 relative of it).
    ``free_first=False`` always calls OSQP. Two sparse formulations (scipy.sparse):

    * dense G, condensed: variables Δu (N·m), P = GᵀQG + R + S dense. Memory: P is (N·m)²
      doubles, OSQP's upper triangle and its LDLᵀ factor as much again (N = 4000: ~1 GB peak;
      N = 20000: 3.2 GB for P alone, and a dense factorisation out of reach). Time grows like
      N³ to set up and N² per ADMM iteration; measured here (2 shared cores, load 3–6): the
      flexible arm N = 1000 in 0.4–0.7 s setup + 0.5–1.4 s solve, the rigid arm N = 4000 in
      17–55 s setup + 3–6 min solve. Use it for N ≲ 1000.
    * LinearSystem, state-space: variables Δu, the error-system states z_1 … z_{N−1} and the
      outputs ŷ, the dynamics as equality rows: O(N (n² + n m + p n)) non-zeros and a banded
      factor, so time and memory grow like N. Measured: the rigid arm (n = 2), N = 4000, in
      1 s (20 MB); the flexible arm (n = 22), N = 1000, in 3.5–14 s (its dense 22×22 A_k
      fill the factor), so its full 20000-sample trial takes minutes per update.

    With long horizons polishing may fail (``info.status_polish`` −1): the result is then
    ADMM's, to the tolerances (rigid arm, N = 4000: bounds exceeded by 6.5e-8 V, cost within
    2e-6 relative of the polished optimum).

    Args:
      model: dense G ((N·p) × (N·m)) or a LinearSystem.
      n: samples N.
      q, r, s: weights (module docstring); r + s > 0.
      u_min, u_max: bounds on u⁺, scalars or broadcastable to (N, m), actuator units.
      rate: bound on |u⁺(k+1) − u⁺(k)| (actuator units per sample), scalar or (m,); None: off.
      settings: OSQP settings over :data:`OSQP_SETTINGS`.
      free_first: try the unconstrained optimum before OSQP (above).
      gains: the Riccati gains of ``model`` (a LinearSystem) over N samples with these
        weights, for the unconstrained optimum (:func:`riccati_gains`; default: computed at
        the first solve).

    After :meth:`solve`, ``info`` is OSQP's record of it (``iter``, ``status``,
    ``status_polish``, ``solve_time``, …), or, where the unconstrained optimum was
    feasible, :data:`FREE_INFO`'s fields with ``solve_time`` its seconds.
    """

    def __init__(
        self,
        model: Model,
        n: int,
        q=1.0,
        r=1e-3,
        s=0.0,
        u_min=-np.inf,
        u_max=np.inf,
        rate=None,
        settings: dict | None = None,
        free_first: bool = True,
        gains: RiccatiGains | None = None,
    ):
        if isinstance(model, np.ndarray):
            p, m = model.shape[0] // n, model.shape[1] // n
        else:
            _, m, p = model.shape
        self.n, self.m, self.p = n, m, p
        self.q, self.r, self.s = _weights(q, r, s, p, m)
        self.u_min = np.broadcast_to(np.asarray(u_min, dtype=float), (n, m))
        self.u_max = np.broadcast_to(np.asarray(u_max, dtype=float), (n, m))
        if np.any(self.u_min > self.u_max):
            raise ValueError("ConstrainedQP: u_min exceeds u_max")
        self.rate = None if rate is None else np.broadcast_to(np.asarray(rate, dtype=float), (m,))
        if self.rate is not None and np.any(self.rate < 0.0):
            raise ValueError(f"ConstrainedQP: rate {rate!r} must be >= 0")
        self.free_first = free_first
        self._model = model
        self._settings = {**OSQP_SETTINGS, **(settings or {})}
        self._dense = isinstance(model, np.ndarray)
        if self._dense:
            qg = np.einsum("ij,kjc->kic", self.q, model.reshape(n, p, n * m)).reshape(n * p, n * m)
            self._qg = qg
            h = model.T @ qg
            _add_block_diagonal(h, self.r + self.s, n)
            self._h = h
        if gains is not None and (self._dense or len(gains.system) != n):
            raise ValueError(f"ConstrainedQP: gains are for a LinearSystem over the QP's {n} samples")
        self._free = gains  # the unconstrained solver: a Cholesky factor or Riccati gains
        self._solver = None  # OSQP, set up at the first solve that needs it
        self.info = None

    def _setup(self) -> None:
        """Sets OSQP up (its KKT factorisation), with the bounds of u = 0."""
        import osqp  # imported here: only this law needs the solver

        self._osqp = osqp
        n, m, p = self.n, self.m, self.p
        nu_vars = n * m
        box = sparse.hstack(
            [sparse.identity(nu_vars, format="csc"), sparse.csc_matrix((nu_vars, 0))], format="csc"
        )
        if self._dense:
            p_mat = sparse.triu(sparse.csc_matrix(self._h), format="csc")
            n_vars = nu_vars
            eq = sparse.csc_matrix((0, n_vars))
        else:
            system = self._model.over(n)
            n_x = system.shape[0]
            nz = (n - 1) * n_x  # z_1 … z_{N−1}; z_0 = 0
            n_vars = nu_vars + nz + n * p
            z0, w0 = nu_vars, nu_vars + nz  # column offsets of z and ŷ
            rows, cols, vals = [], [], []

            def put(blocks, r0, c0, sign=1.0):
                rr, cc, vv = _stacked_coo(np.asarray(blocks), np.asarray(r0), np.asarray(c0))
                rows.append(rr)
                cols.append(cc)
                vals.append(sign * vv)

            k = np.arange(n - 1)
            # dynamics rows k (n_x each): z_{k+1} − A_k z_k − B_k Δ_k = 0
            put(np.broadcast_to(np.eye(n_x), (n - 1, n_x, n_x)), k * n_x, z0 + k * n_x)
            put(system.a[1 : n - 1], k[1:] * n_x, z0 + (k[1:] - 1) * n_x, -1.0)
            put(system.b[: n - 1], k * n_x, k * m, -1.0)
            # output rows k (p each): ŷ_k − C_k z_k − D_k Δ_k = 0
            r_out = nz
            kk = np.arange(n)
            put(np.broadcast_to(np.eye(p), (n, p, p)), r_out + kk * p, w0 + kk * p)
            put(system.c[1:], r_out + kk[1:] * p, z0 + (kk[1:] - 1) * n_x, -1.0)
            put(system.d, r_out + kk * p, kk * m, -1.0)
            eq = sparse.csc_matrix(
                (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                shape=(nz + n * p, n_vars),
            )
            box = sparse.hstack([box, sparse.csc_matrix((nu_vars, n_vars - nu_vars))], format="csc")
            p_mat = sparse.block_diag(
                [_block_diag(self.r + self.s, n), sparse.csc_matrix((nz, nz)), _block_diag(self.q, n)],
                format="csc",
            )
            p_mat = sparse.triu(p_mat, format="csc")
        self._n_eq = eq.shape[0]
        blocks = [eq, box]
        if self.rate is not None:
            diff = sparse.diags([-np.ones(n - 1), np.ones(n - 1)], [0, 1], shape=(n - 1, n))
            rate_rows = sparse.kron(diff, sparse.identity(m), format="csc")
            blocks.append(
                sparse.hstack([rate_rows, sparse.csc_matrix((rate_rows.shape[0], n_vars - nu_vars))])
            )
        self._a = sparse.vstack(blocks, format="csc")
        self._n_vars = n_vars
        self._solver = osqp.OSQP()
        lo, hi = self._bounds(np.zeros((n, m)))
        self._solver.setup(p_mat, np.zeros(n_vars), self._a, lo, hi, **self._settings)

    def _bounds(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Returns OSQP's (l, u) for the variables Δ = u⁺ − u."""
        lo = [np.zeros(self._n_eq), (self.u_min - u).reshape(-1)]
        hi = [np.zeros(self._n_eq), (self.u_max - u).reshape(-1)]
        if self.rate is not None:
            du = np.diff(u, axis=0)
            lo.append((-self.rate - du).reshape(-1))
            hi.append((self.rate - du).reshape(-1))
        clip = (-_OSQP_INFINITY, _OSQP_INFINITY)
        return np.clip(np.concatenate(lo), *clip), np.clip(np.concatenate(hi), *clip)

    def _linear_term(self, u: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Returns OSQP's q: ½ΔᵀPΔ + qᵀΔ is half the cost up to a constant."""
        su = (u @ self.s.T).reshape(-1)
        if self._dense:
            return su - self._qg.T @ e.reshape(-1)
        lin = np.zeros(self._n_vars)
        lin[: su.size] = su
        lin[self._n_vars - e.size :] = -(e @ self.q.T).reshape(-1)
        return lin

    def free_step(self, u: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Returns the unconstrained optimum Δu (N, m), the norm-optimal step: by the dense
        Hessian's Cholesky factor, or by the Riccati recursion (its gains computed once)."""
        if self._dense:
            if self._free is None:
                self._free = scipy.linalg.cho_factor(self._h)
            rhs = self._qg.T @ e.reshape(-1) - (u @ self.s.T).reshape(-1)
            return scipy.linalg.cho_solve(self._free, rhs).reshape(self.n, self.m)
        if self._free is None:
            self._free = riccati_gains(self._model, self.n, self.q, self.r, self.s)
        return riccati_step(self._free, u, e)

    def feasible(self, u_next: np.ndarray) -> bool:
        """Returns whether u⁺ (N, m) meets every bound: u_min ≤ u⁺ ≤ u_max and
        |u⁺(k+1) − u⁺(k)| ≤ rate (False where u⁺ has a NaN)."""
        inside = bool(np.all(self.u_min <= u_next) and np.all(u_next <= self.u_max))
        if inside and self.rate is not None:
            inside = bool(np.all(np.abs(np.diff(u_next, axis=0)) <= self.rate))
        return inside

    def solve(self, u: np.ndarray, e: np.ndarray, iteration: int) -> np.ndarray:
        """Returns u⁺ (N, m) for the trial's input u (N, m) and error e (N, p).

        Raises IlcError naming the iteration and OSQP's status unless the QP was solved.
        """
        u = np.asarray(u, dtype=float)
        e = np.asarray(e, dtype=float)
        if self.free_first:
            start = time.perf_counter()
            u_next = u + self.free_step(u, e)
            if self.feasible(u_next):
                self.info = SimpleNamespace(**FREE_INFO, solve_time=time.perf_counter() - start)
                return u_next
        if self._solver is None:
            self._setup()
        lo, hi = self._bounds(u)
        self._solver.update(q=self._linear_term(u, e), l=lo, u=hi)
        res = self._solver.solve(raise_error=False)
        self.info = res.info
        if res.info.status_val != self._osqp.SolverStatus.OSQP_SOLVED:
            raise IlcError(
                f"constrained ILC, iteration {iteration}: OSQP did not solve the QP "
                f"(status {res.info.status!r} after {res.info.iter} ADMM iterations)"
            )
        return u + res.x[: self.n * self.m].reshape(self.n, self.m)


def constrained_update(
    u: np.ndarray,
    e: np.ndarray,
    model: Model,
    iteration: int,
    q=1.0,
    r=1e-3,
    s=0.0,
    u_min=-np.inf,
    u_max=np.inf,
    rate=None,
    settings: dict | None = None,
    free_first: bool = True,
) -> np.ndarray:
    """Constrained norm-optimal ILC, one update (:class:`ConstrainedQP`; a policy keeps the
    object to reuse its factorisations across iterations)."""
    qp = ConstrainedQP(model, u.shape[0], q, r, s, u_min, u_max, rate, settings, free_first)
    return qp.solve(u, e, iteration)


# --- model-free gradient -------------------------------------------------------------------------


def time_reverse(x: np.ndarray) -> np.ndarray:
    """Returns T x: x reversed along time (axis 0)."""
    return np.ascontiguousarray(np.asarray(x)[::-1])


def probe_input(u_base: np.ndarray, e: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """Returns the extra experiment's input u_base + γ T e (N, m = p: SISO, or square with
    symmetric Markov parameters). γ (input per output unit) keeps the probe inside the
    actuator range; u_base is 0 (then y_base is the free response) or the trial's u_i (then
    y_base is the trial's own y_i: no second extra trial)."""
    if u_base.shape != e.shape:
        raise ValueError(f"probe_input: u {u_base.shape} and e {e.shape} must match (one input per output)")
    return u_base + scale * time_reverse(e)


def adjoint_estimate(y_probe: np.ndarray, y_base: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """Returns Gᵀe ≈ T(y_probe − y_base)/γ, (N, m): exact for an LTI SISO plant, where
    Gᵀ = T G T (G lower-triangular Toeplitz), so T G (γ T e) / γ = Gᵀ e."""
    return time_reverse(np.asarray(y_probe, dtype=float) - y_base) / scale


def model_free_update(u: np.ndarray, gte: np.ndarray, beta: float) -> np.ndarray:
    """Model-free gradient ILC: u⁺ = u + β·(Gᵀe measured) (:func:`adjoint_estimate`), (N, m).
    Each iteration costs one extra trial (the probe)."""
    return u + beta * gte
