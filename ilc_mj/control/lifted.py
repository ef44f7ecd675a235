"""Lifted (trial-domain) linear models from MuJoCo's own linearisation.

For a plant linearised about a state, one control step of Δ = n·h (n physics steps of
h, the input held) is x_{k+1} = A x_k + B u_k, y_k = C x_k + D u_k. Over a trial of N
samples the outputs are y = G u + y_free with G the (N·p)×(N·m) lower block-triangular
Toeplitz matrix of Markov parameters D, CB, CAB, … . ILC theory lives on G: P-type ILC
gives e_{i+1} = (I − p·G·S) e_i with S the lead shift. x is MuJoCo's tangent state
(2·nv + na), as returned by ``mujoco.mjd_transitionFD``.

About a trajectory the model is time-varying (LTV): (A_k, B_k, C_k, D_k) for k = 0 … N−1
and G[k, j] = C_k A_{k−1}···A_{j+1} B_j (k > j), D_k (k = j). :class:`LinearSystem` holds
either kind; :func:`forward` (G u) and :func:`adjoint` (Gᵀ e) apply G without forming it,
:func:`lifted` forms it where it fits ((N·p)·(N·m) doubles: N = 4000 SISO is 128 MB).

Lifted vectors are (time, channel) arrays; flattened, row k·p + i is channel i at sample k
(as :func:`lifted_matrix`).

Finite differences (:func:`linearize`, :func:`linearize_trajectory`): centred, with an
absolute step ``eps`` (default 1e-6) on every tangent-state coordinate and every control,
as ``mujoco.mjd_transitionFD(m, d, eps, flg_centered=True, …)`` does it (one-sided at a
control's ``ctrlrange`` limit). For a map that is linear the result is exact to round-off
(~1e-10 relative); otherwise the truncation error is O(eps²).
"""

from __future__ import annotations

import copy
import hashlib
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TypeVar

import mujoco
import numpy as np

FD_EPS = 1e-6
"""Default finite-difference step (tangent-state units: rad, rad/s, …; controls: V, N)."""

_STATE = mujoco.mjtState.mjSTATE_INTEGRATION  # qpos, qvel, act, warm-start, ctrl, applied forces


def linearize(
    model: mujoco.MjModel, data: mujoco.MjData, substeps: int = 1, eps: float = FD_EPS
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Returns (A, B, C, D) of one control step of ``substeps`` physics steps about the
    current state and control of ``data`` (centred finite differences; every physics step
    linearised about the same state: an LTI model). C, D have every sensordata row."""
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


# --- the linear system ---------------------------------------------------------------------


@dataclass(frozen=True)
class LinearSystem:
    """x_{k+1} = A_k x_k + B_k u_k, y_k = C_k x_k + D_k u_k, k = 0 … N−1.

    LTV: ``a`` (N, n, n), ``b`` (N, n, m), ``c`` (N, p, n), ``d`` (N, p, m); LTI: the same
    without the leading axis (valid for any N). ``system[k]`` is (A_k, B_k, C_k, D_k) and an
    LTV system iterates like the list of them. Units: x tangent state, u actuator (V, N),
    y sensor units (rad, m).
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray

    def __post_init__(self):
        a, b, c, d = (np.asarray(x, dtype=float) for x in (self.a, self.b, self.c, self.d))
        for name, x in zip("abcd", (a, b, c, d), strict=True):
            object.__setattr__(self, name, x)
        if {a.ndim, b.ndim, c.ndim, d.ndim} not in ({2}, {3}):
            raise ValueError("LinearSystem: a, b, c, d must all be 2-D (LTI) or all 3-D (LTV)")
        lead = a.shape[:-2]
        n, m, p = a.shape[-1], b.shape[-1], c.shape[-2]
        shapes = {"a": (n, n), "b": (n, m), "c": (p, n), "d": (p, m)}
        for name, x in zip("abcd", (a, b, c, d), strict=True):
            if x.shape != (*lead, *shapes[name]):
                raise ValueError(
                    f"LinearSystem: {name} has shape {x.shape}, expected {(*lead, *shapes[name])}"
                )

    @property
    def time_varying(self) -> bool:
        """Returns True for an LTV system (matrices per sample)."""
        return self.a.ndim == 3

    @property
    def horizon(self) -> int | None:
        """Returns N of an LTV system, None for LTI."""
        return self.a.shape[0] if self.time_varying else None

    @property
    def shape(self) -> tuple[int, int, int]:
        """Returns (n_states, n_inputs, n_outputs)."""
        return self.a.shape[-1], self.b.shape[-1], self.c.shape[-2]

    def __len__(self) -> int:
        if not self.time_varying:
            raise TypeError("an LTI LinearSystem has no length (it holds for any N)")
        return self.a.shape[0]

    def __iter__(self):
        if not self.time_varying:
            raise TypeError("an LTI LinearSystem is not a sequence (it holds for any N)")
        return (self[k] for k in range(len(self)))

    def __getitem__(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        if not self.time_varying:
            return self.a, self.b, self.c, self.d
        return self.a[k], self.b[k], self.c[k], self.d[k]

    def over(self, n: int) -> LinearSystem:
        """Returns the system as LTV arrays of length ``n`` (an LTI system broadcast, no copy)."""
        if self.time_varying:
            if n > len(self):
                raise ValueError(f"LinearSystem: horizon {len(self)} is shorter than {n} samples")
            return LinearSystem(self.a[:n], self.b[:n], self.c[:n], self.d[:n])
        return LinearSystem(*(np.broadcast_to(x, (n, *x.shape)) for x in (self.a, self.b, self.c, self.d)))


Model = LinearSystem | np.ndarray
"""A lifted model: a :class:`LinearSystem` or the dense G, (N·p × N·m)."""


def _check_horizon(system: LinearSystem, n: int) -> None:
    if system.time_varying and len(system) < n:
        raise ValueError(f"LinearSystem: horizon {len(system)} is shorter than the trial's {n} samples")


def forward(model: Model, u: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
    """Returns y = G u (+ the free response from x0, LinearSystem only), (N, p).

    Args:
      model: a LinearSystem (simulated, O(N n²)) or the dense G.
      u: input, (N, m) in actuator units.
      x0: initial tangent state (n,); default 0.
    """
    u = np.asarray(u, dtype=float)
    n_samples = u.shape[0]
    if isinstance(model, np.ndarray):
        if x0 is not None:
            raise ValueError("forward: a dense G has no state; x0 needs a LinearSystem")
        return (model @ u.reshape(-1)).reshape(n_samples, -1)
    _check_horizon(model, n_samples)
    n, _, p = model.shape
    y = np.empty((n_samples, p))
    x = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float)
    if not model.time_varying:
        a, b, c, d = model.a, model.b, model.c, model.d
        if b.shape[1] == 1:  # one input: B u_k, D u_k are single products, all at once (bitwise)
            bu, du = u @ b.T, u @ d.T
            for k in range(n_samples):
                y[k] = c @ x + du[k]
                x = a @ x + bu[k]
            return y
        for k in range(n_samples):
            y[k] = c @ x + d @ u[k]
            x = a @ x + b @ u[k]
        return y
    a, b, c, d = model.a, model.b, model.c, model.d
    for k in range(n_samples):
        y[k] = c[k] @ x + d[k] @ u[k]
        x = a[k] @ x + b[k] @ u[k]
    return y


def adjoint(model: Model, e: np.ndarray) -> np.ndarray:
    """Returns Gᵀ e, (N, m): the adjoint of :func:`forward` (x0 = 0).

    For a LinearSystem a backward pass over the time-reversed error, O(N n²):
    λ_N = 0, λ_k = C_kᵀ e_k + A_kᵀ λ_{k+1}, (Gᵀe)_k = D_kᵀ e_k + B_kᵀ λ_{k+1}.

    Args:
      model: a LinearSystem or the dense G.
      e: error (or any output-space vector), (N, p) in output units.
    """
    e = np.asarray(e, dtype=float)
    n_samples = e.shape[0]
    if isinstance(model, np.ndarray):
        return (model.T @ e.reshape(-1)).reshape(n_samples, -1)
    _check_horizon(model, n_samples)
    n, m, _ = model.shape
    out = np.empty((n_samples, m))
    lam = np.zeros(n)
    if not model.time_varying:
        at, bt, ct, dt = model.a.T, model.b.T, model.c.T, model.d.T
        if ct.shape[1] == 1:  # one output: Cᵀe_k, Dᵀe_k are single products, all at once (bitwise)
            ce, de = e @ model.c, e @ model.d
            for k in range(n_samples - 1, -1, -1):
                out[k] = de[k] + bt @ lam
                lam = ce[k] + at @ lam
            return out
        for k in range(n_samples - 1, -1, -1):
            out[k] = dt @ e[k] + bt @ lam
            lam = ct @ e[k] + at @ lam
        return out
    at, bt = np.swapaxes(model.a, 1, 2), np.swapaxes(model.b, 1, 2)
    ct, dt = np.swapaxes(model.c, 1, 2), np.swapaxes(model.d, 1, 2)
    for k in range(n_samples - 1, -1, -1):
        out[k] = dt[k] @ e[k] + bt[k] @ lam
        lam = ct[k] @ e[k] + at[k] @ lam
    return out


def lifted(system: LinearSystem, n: int) -> np.ndarray:
    """Returns the dense G (n·p × n·m) of ``system`` over ``n`` samples.

    LTI: from the Markov parameters. LTV: by lag, every sample at once:
    M_j^(1) = B_j, M_j^(L+1) = A_{j+L} M_j^(L), G[j+L, j] = C_{j+L} M_j^(L), O(n² n_x² m).
    """
    if not system.time_varying:
        return lifted_matrix(markov_parameters(system.a, system.b, system.c, system.d, n))
    _check_horizon(system, n)
    a, b, c, d = system.a[:n], system.b[:n], system.c[:n], system.d[:n]
    p, m = c.shape[1], b.shape[2]
    g = np.zeros((n, p, n, m))
    idx = np.arange(n)
    g[idx, :, idx, :] = d
    mj = b[: n - 1]  # M_j for j = 0 … n−1−L, lag L = 1
    for lag in range(1, n):
        cols = idx[: n - lag]
        g[cols + lag, :, cols, :] = c[cols + lag] @ mj
        if lag < n - 1:
            mj = a[cols[:-1] + lag] @ mj[:-1]
    return g.reshape(n * p, n * m)


def predicted_error(model: Model, e: np.ndarray, du: np.ndarray) -> np.ndarray:
    """Returns the error the model predicts after an update: e⁺ = e − G Δu, (N, p)."""
    return np.asarray(e, dtype=float) - forward(model, du)


def induced_norm(matrix: np.ndarray) -> float:
    """Returns ‖M‖₂, the largest singular value (the monotone-convergence factor of
    e_{i+1} = M e_i in the Euclidean norm)."""
    return float(np.linalg.norm(matrix, 2))


def spectral_radius(matrix: np.ndarray) -> float:
    """Returns max |λ(M)| (asymptotic convergence of e_{i+1} = M e_i iff < 1)."""
    return float(np.max(np.abs(np.linalg.eigvals(matrix))))


def lifted_norm(model: Model, n: int, iterations: int = 200, rtol: float = 1e-10, seed: int = 0) -> float:
    """Returns ‖G‖₂ over ``n`` samples: exact (SVD) for a dense G, else by power iteration on
    GᵀG with :func:`forward` / :func:`adjoint` (a lower bound that converges from below;
    stops when it changes by less than ``rtol`` relative)."""
    if isinstance(model, np.ndarray):
        return induced_norm(model)
    m = model.shape[1]
    v = np.random.default_rng(seed).standard_normal((n, m))
    v /= np.linalg.norm(v)
    sigma2 = 0.0
    for _ in range(iterations):
        w = adjoint(model, forward(model, v))
        new = float(np.linalg.norm(w))
        if new == 0.0:
            return 0.0
        v = w / new
        if abs(new - sigma2) <= rtol * new:
            sigma2 = new
            break
        sigma2 = new
    return float(np.sqrt(sigma2))


# --- a per-process cache on contents -------------------------------------------------------

T = TypeVar("T")

CACHE_ENTRIES = 16
"""How many results :func:`per_process` keeps (least recently used dropped first)."""
CACHE_BYTES = 128 * 2**20
"""How many bytes of arrays its results may hold together (a flexible arm's Riccati gains
over 20000 samples are 81 MB; a bigger result is computed and not kept)."""

_CACHE: OrderedDict[bytes, tuple[object, int]] = OrderedDict()


def content_key(*parts) -> bytes:
    """Returns a digest of the contents of ``parts``: an array by its dtype, shape and bytes,
    a :class:`LinearSystem` by its four arrays, anything else by its ``repr`` (exact for
    floats, ints, strings and tuples of them). Equal contents give equal keys, whatever the
    objects' identities."""
    digest = hashlib.blake2b(digest_size=20)
    for part in parts:
        if isinstance(part, LinearSystem):
            digest.update(content_key(part.a, part.b, part.c, part.d))
        elif isinstance(part, np.ndarray):
            digest.update(repr((part.dtype.str, part.shape)).encode())
            digest.update(part.tobytes())  # C order whatever the memory layout
        else:
            digest.update(repr(part).encode())
        digest.update(b"\x00")
    return digest.digest()


def per_process(kind: str, parts: tuple, compute: Callable[[], T], nbytes: int = 0) -> T:
    """Returns ``compute()``, kept for this process under the contents of ``(kind, *parts)``
    (:func:`content_key`): ``parts`` must be everything the result depends on, so a hit is
    the result a new computation would give, bitwise (a bench worker runs many jobs on the
    same model and horizon). Keep only results nobody mutates (floats, read-only arrays);
    ``nbytes``: the memory the result holds (at most :data:`CACHE_ENTRIES` results and
    :data:`CACHE_BYTES` bytes are kept, the least recently used dropped first)."""
    key = content_key(kind, *parts)
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key][0]
    value = compute()
    if nbytes <= CACHE_BYTES:
        _CACHE[key] = (value, nbytes)
        while len(_CACHE) > CACHE_ENTRIES or sum(size for _, size in _CACHE.values()) > CACHE_BYTES:
            _CACHE.popitem(last=False)
    return value


def clear_cache() -> None:
    """Empties the :func:`per_process` cache."""
    _CACHE.clear()


def operator_matrix(linear_map: Callable[[np.ndarray], np.ndarray], n: int) -> np.ndarray:
    """Returns the n×n matrix of a linear map on (n,) signals (a filter, a learning operator)
    by applying it to the unit vectors: column j = map(e_j). Small n only."""
    eye = np.eye(n)
    return np.stack([np.asarray(linear_map(eye[j]), dtype=float).reshape(n) for j in range(n)], axis=1)


# --- MuJoCo: replay, linearise, perturb ------------------------------------------------------


def sensor_rows(model: mujoco.MjModel, sensors: Sequence[str | tuple[str, int]]) -> np.ndarray:
    """Returns the sensordata rows of the named sensors, in order: a name gives all of that
    sensor's components, ``(name, i)`` its component i (``("tip_deflection", 1)``)."""
    rows: list[int] = []
    for entry in sensors:
        name, comp = (entry, None) if isinstance(entry, str) else entry
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
        if sid < 0:
            raise ValueError(f"sensor_rows: the model has no sensor {name!r}")
        adr, dim = int(model.sensor_adr[sid]), int(model.sensor_dim[sid])
        if comp is None:
            rows.extend(range(adr, adr + dim))
        elif 0 <= comp < dim:
            rows.append(adr + comp)
        else:
            raise ValueError(f"sensor_rows: sensor {name!r} has {dim} components, not index {comp}")
    return np.array(rows, dtype=int)


@dataclass(frozen=True)
class Replay:
    """A replayed input sequence.

    ``states``: (N, substeps, n_state) MuJoCo integration state (``mjSTATE_INTEGRATION``:
    qpos, qvel, act, warm-start, ctrl, …) at the start of every physics step;
    ``sensordata``: (N, nsensordata) the sensors at t_k (state x_k, input u_k).
    """

    states: np.ndarray
    sensordata: np.ndarray


def replay(
    model: mujoco.MjModel,
    u: np.ndarray,
    substeps: int,
    qpos: np.ndarray | None = None,
    qvel: np.ndarray | None = None,
    act: np.ndarray | None = None,
) -> Replay:
    """Replays u (N, nu) on ``model`` with an MjData of its own, each u_k held over
    ``substeps`` physics steps, from (qpos, qvel, act) (default: qpos0, at rest).

    ``model`` is not modified; pass the controller's own copy (:func:`perturb_model`),
    never needing the plant's data. Returns the states to linearise about.
    """
    u = np.atleast_2d(np.asarray(u, dtype=float))
    n_samples = u.shape[0]
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0 if qpos is None else qpos
    data.qvel[:] = 0.0 if qvel is None else qvel
    if model.na:
        data.act[:] = 0.0 if act is None else act
    mujoco.mj_forward(model, data)
    size = mujoco.mj_stateSize(model, _STATE)
    states = np.empty((n_samples, substeps, size))
    sensordata = np.empty((n_samples, model.nsensordata))
    for k in range(n_samples):
        data.ctrl[:] = u[k]
        for j in range(substeps):
            mujoco.mj_getState(model, data, states[k, j], _STATE)
            mujoco.mj_step(model, data)
            if j == 0:  # mj_step evaluates the sensors at the state it starts from
                sensordata[k] = data.sensordata
    return Replay(states, sensordata)


def linearize_trajectory(
    model: mujoco.MjModel,
    states: np.ndarray,
    rows: np.ndarray,
    eps: float = FD_EPS,
    every_substep: bool = True,
) -> LinearSystem:
    """Returns the LTV model (A_k, B_k, C_k, D_k) about a replayed trajectory.

    Each control step composes its physics steps with the input held:
    A_k = A_{k,n−1}···A_{k,0}, B_k = Σ_j A_{k,n−1}···A_{k,j+1} B_{k,j}; (C_k, D_k) are the
    sensor ``rows`` at t_k. ``every_substep=False`` linearises once per control step (about
    its first physics step) and uses A_{k,0}ⁿ, as :func:`linearize` does: n times cheaper,
    exact for a model linear in the state.

    Args:
      model: the model the states came from (not modified).
      states: :attr:`Replay.states`, (N, substeps, n_state).
      rows: sensordata rows of the outputs (:func:`sensor_rows`), (p,).
      eps: centred finite-difference step (module docstring).
    """
    n_samples, n_sub, _ = states.shape
    nx, nu, p = 2 * model.nv + model.na, model.nu, len(rows)
    data = mujoco.MjData(model)
    a_all = np.empty((n_samples, nx, nx))
    b_all = np.empty((n_samples, nx, nu))
    c_all = np.empty((n_samples, p, nx))
    d_all = np.empty((n_samples, p, nu))
    a, b = np.zeros((nx, nx)), np.zeros((nx, nu))
    c, d = np.zeros((model.nsensordata, nx)), np.zeros((model.nsensordata, nu))
    for k in range(n_samples):
        mujoco.mj_setState(model, data, states[k, 0], _STATE)
        mujoco.mjd_transitionFD(model, data, eps, True, a, b, c, d)
        c_all[k], d_all[k] = c[rows], d[rows]
        a_k, b_k = a.copy(), b.copy()
        for j in range(1, n_sub):
            if every_substep:
                mujoco.mj_setState(model, data, states[k, j], _STATE)
                mujoco.mjd_transitionFD(model, data, eps, True, a, b, None, None)
            a_k, b_k = a @ a_k, a @ b_k + b
        a_all[k], b_all[k] = a_k, b_k
    return LinearSystem(a_all, b_all, c_all, d_all)


def linearize_along(
    model: mujoco.MjModel,
    u: np.ndarray,
    substeps: int,
    rows: np.ndarray,
    qpos: np.ndarray | None = None,
    qvel: np.ndarray | None = None,
    act: np.ndarray | None = None,
    eps: float = FD_EPS,
    every_substep: bool = True,
) -> LinearSystem:
    """Returns the LTV model about the trajectory that u (N, nu) produces from (qpos, qvel,
    act): :func:`replay` then :func:`linearize_trajectory`."""
    run = replay(model, u, substeps, qpos, qvel, act)
    return linearize_trajectory(model, run.states, rows, eps, every_substep)


def linearize_state(
    model: mujoco.MjModel,
    substeps: int,
    rows: np.ndarray,
    qpos: np.ndarray | None = None,
    qvel: np.ndarray | None = None,
    act: np.ndarray | None = None,
    ctrl: np.ndarray | None = None,
    eps: float = FD_EPS,
) -> LinearSystem:
    """Returns the LTI model about one state (default: qpos0 at rest, zero control), the
    outputs the sensor ``rows``: :func:`linearize` on an MjData of its own."""
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0 if qpos is None else qpos
    data.qvel[:] = 0.0 if qvel is None else qvel
    if model.na:
        data.act[:] = 0.0 if act is None else act
    data.ctrl[:] = 0.0 if ctrl is None else ctrl
    mujoco.mj_forward(model, data)
    a, b, c, d = linearize(model, data, substeps, eps)
    return LinearSystem(a, b, c[rows], d[rows])


def perturb_model(
    model: mujoco.MjModel, inertia_error: float, gain_error: float | None = None
) -> mujoco.MjModel:
    """Returns a copy of ``model`` with a model error, for the controller's own model (never
    the plant's): every body mass and inertia and every dof armature (reflected rotor
    inertia) scaled by (1 + inertia_error), every actuator gain (``gainprm[:, 0]``: N·m/V,
    N per unit) by (1 + gain_error) (default: the same x). Damping and bias terms (back-EMF)
    are kept. The derived constants (``mj_setConst``) are recomputed. x > −1.
    """
    gain_error = inertia_error if gain_error is None else gain_error
    for name, x in (("inertia_error", inertia_error), ("gain_error", gain_error)):
        if not x > -1.0:
            raise ValueError(f"perturb_model: {name} = {x!r} must be > -1 (a scale of 1 + x)")
    out = copy.copy(model)  # an independent MjModel (checked: edits do not reach the original)
    scale = 1.0 + inertia_error
    out.body_mass[:] *= scale
    out.body_inertia[:] *= scale
    out.dof_armature[:] *= scale
    out.actuator_gainprm[:, 0] *= 1.0 + gain_error
    mujoco.mj_setConst(out, mujoco.MjData(out))
    return out
