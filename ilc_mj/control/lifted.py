"""Lifted (trial-domain) linear models from MuJoCo's own linearisation.

For a plant linearised about a state, one control step of Δ = n·h (n physics steps of
h, the input held) is x_{k+1} = A x_k + B u_k, y_k = C x_k + D u_k. Over a trial of N
samples the outputs are y = G u + y_free with G the (N·p)×(N·m) lower block-triangular
Toeplitz matrix of Markov parameters D, CB, CAB, … . ILC theory lives on G: P-type ILC
gives e_{i+1} = (I − p·G·S) e_i with S the lead shift. x is MuJoCo's tangent state
(2·nv + na), as returned by ``mujoco.mjd_transitionFD``.
"""

from __future__ import annotations

import mujoco
import numpy as np


def linearize(
    model: mujoco.MjModel, data: mujoco.MjData, substeps: int = 1, eps: float = 1e-6
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Returns (A, B, C, D) of one control step of ``substeps`` physics steps about the
    current state and control of ``data`` (centred finite differences)."""
    nx = 2 * model.nv + model.na
    a = np.zeros((nx, nx))
    b = np.zeros((nx, model.nu))
    c = np.zeros((model.nsensordata, nx))
    d = np.zeros((model.nsensordata, model.nu))
    mujoco.mjd_transitionFD(model, data, eps, True, a, b, c, d)
    a_step, b_step = np.eye(nx), np.zeros_like(b)
    for _ in range(substeps):  # hold u over the control step
        a_step, b_step = a @ a_step, a @ b_step + b
    return a_step, b_step, c, d


def markov_parameters(a, b, c, d, n: int) -> np.ndarray:
    """Returns the first ``n`` Markov parameters [D, CB, CAB, …], shape (n, p, m)."""
    out = np.empty((n, c.shape[0], b.shape[1]))
    out[0] = d
    x = b
    for k in range(1, n):
        out[k] = c @ x
        x = a @ x
    return out


def lifted_matrix(markov: np.ndarray) -> np.ndarray:
    """Returns G (N·p × N·m) with G[k, j] = markov[k − j] for k ≥ j (samples interleaved
    by channel: row k·p + i is output i at sample k)."""
    n, p, m = markov.shape
    g = np.zeros((n, p, n, m))
    for lag in range(n):
        idx = np.arange(lag, n)
        g[idx, :, idx - lag, :] = markov[lag]
    return g.reshape(n * p, n * m)
