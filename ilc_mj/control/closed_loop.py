"""A stabilising feedback and the physics as one closed loop, simulated and linearised on a
model of the controller's own, for the ILC laws that learn on top of the feedback.

Architectures (how the ILC input v_k enters, :func:`loop_input`):

* ``serial``: the feedback tracks r' = r + v on the tracked channels (v (N, p), output
  units): its error is e' = e + v, while ė, ẏ_d and ÿ_d stay those of the original
  reference (v is learned trial by trial and not smooth enough to differentiate; its
  effect through the feedback's proportional path is what the linearisation models).
* ``parallel``: v (N, nu) in actuator units (N of rotor thrust) is added to the feedback's
  plant input, u = κ(·) + v, then clipped to the actuator range.

One control step of the closed loop is x_{k+1} = f_k(x_k, v_k): the sensors of x_k give the
tracked outputs y, their rates ẏ and the plant entries the feedback reads (``euler``…),
u_k = clip(κ(e, ė, ẏ_d, ÿ_d, entries) (+ v_k)), then n physics steps with u_k held. With
learning off the hierarchical feedback (ilc_mj.control.policies.quadrotor) is a static
function of the sensors and the reference sample (its memory H, Θ̂ stays at its initial
value), and the rotor lag is the physics' own actuator state ``act``, so x = MuJoCo's
state (qpos, qvel, act) is the closed loop's whole state.

Linearisation (:meth:`ClosedLoop.linearize`), in MuJoCo's tangent space (2·nv + na: the
free joint's quaternion perturbed with ``mj_integratePos``, as ``mjd_transitionFD`` does):

    A_k = Φ_x + Φ_u·K_x,   B_k = Φ_u·K_v,   C_k = ∂y/∂x,   D_k = 0

(Φ_x, Φ_u) is the physics' control step with u held
(:func:`~ilc_mj.control.lifted.linearize_trajectory`: ``mjd_transitionFD`` per physics
step, composed); K_x = ∂u/∂x and C_k by centred differences of the feedback's input and of
the outputs at the perturbed state (``mj_forward`` for its sensors), K_v = ∂u/∂v by
centred differences in v (parallel: the identity, but for a rotor at its limit). D_k = 0:
v_k reaches the outputs one step later. The result is a
:class:`~ilc_mj.control.lifted.LinearSystem` (LTV about a trajectory; LTI about rest,
:meth:`ClosedLoop.linearize_rest`), which the pure laws of ilc_mj.control.laws.variants use
unchanged.

Everything runs on the physics the caller gives: the controller's own (its copy of the
model — the nominal one, say, perturbed with :func:`~ilc_mj.control.lifted.perturb_model` —
with its own MjData), never the plant's.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from ilc_mj.control import lifted

SERIAL = "serial"
PARALLEL = "parallel"
ARCHITECTURES = (SERIAL, PARALLEL)

_STATE = mujoco.mjtState.mjSTATE_INTEGRATION  # what lifted.linearize_trajectory replays

#: ``read() -> (y, ẏ, entries)``: the tracked outputs, their rates (float lists) and the
#: plant entries the feedback reads, from the sensors of the physics' current state
Reader = Callable[[], tuple[list[float], list[float], tuple]]


def loop_input(
    feedback, architecture: str, k: int, t: float, e, e_dot, ref_rate, ref_accel, extra, v
) -> list[float]:
    """Returns the plant input of the closed loop at sample k, unclipped (nu floats).

    ``feedback`` is a policy with an array-level ``act_arrays`` (learning off); e, ė, ẏ_d,
    ÿ_d and ``extra`` as its ``act_arrays`` takes them (e = y_d − y of the original
    reference); ``v`` the ILC input at sample k: p floats (serial, added to e) or nu floats
    (parallel, added to the feedback's input). The policy on the plant and the model of
    :class:`ClosedLoop` both call this: one arithmetic.
    """
    if architecture == SERIAL:
        e = [a + b for a, b in zip(e, v, strict=True)]
        u, _ = feedback.act_arrays(k, t, e, e_dot, ref_rate, ref_accel, extra)
        return list(u)
    u, _ = feedback.act_arrays(k, t, e, e_dot, ref_rate, ref_accel, extra)
    return [a + b for a, b in zip(u, v, strict=True)]


def sensor_reader(physics, names: Sequence[str]) -> Reader:
    """Returns ``read() -> (y, ẏ, entries)`` on a plant physics (``TrackingPhysics``) for the
    plant entries ``names``, from its current sensordata: the plant's ``sample_reader``
    where it has one (the QDrone's), else ``outputs()``, ``output_rates()`` and each entry
    from the physics method of that name or ``state_observation()``: where the runner's
    fast path (ilc_mj.run.fast.make_reader, a layer above) reads them on the plant."""
    names = tuple(names)
    custom = getattr(physics, "sample_reader", None)
    read = custom(names) if callable(custom) else None
    if read is not None:
        sensordata = physics.data.ptr.sensordata
        return lambda: read(sensordata.tolist())

    def entry(name: str):
        method = getattr(physics, name, None)
        if callable(method):
            return lambda: np.asarray(method(), dtype=float).ravel().tolist()
        return lambda: np.asarray(physics.state_observation()[name], dtype=float).ravel().tolist()

    entries = tuple(entry(n) for n in names)
    return lambda: (
        np.asarray(physics.outputs(), dtype=float).tolist(),
        np.asarray(physics.output_rates(), dtype=float).tolist(),
        tuple(f() for f in entries),
    )


@dataclass(frozen=True)
class LoopRun:
    """A simulated closed-loop trial: ``states`` (N, substeps, n_state) MuJoCo integration
    state at the start of every physics step (ctrl = u_k), ``y`` (N, p) the tracked outputs
    at t_k, ``u`` (N, nu) the plant input, clipped."""

    states: np.ndarray
    y: np.ndarray
    u: np.ndarray


class ClosedLoop:
    """The feedback and the physics of ``physics`` (the controller's own) as one loop.

    Args:
      physics: the plant's ``Physics`` (a ``TrackingPhysics``) on the controller's copy of
        the model, never the plant's: its data is overwritten, its outputs read as the
        runner reads the plant's.
      feedback: a policy with ``act_arrays`` and ``observes`` whose action is a static
        function of its arguments (learning off).
      architecture: ``serial`` or ``parallel`` (module docstring).
      substeps: physics steps per control step.
      dt: the control period Δ (s): the feedback sees t_k = k·Δ.
      reference: (N, 3, p) y_d, ẏ_d, ÿ_d at the samples t_k.
      initial: (qpos, qvel, act) at t_0.
    """

    def __init__(
        self,
        physics,
        feedback,
        architecture: str,
        substeps: int,
        dt: float,
        reference: np.ndarray,
        initial: tuple[np.ndarray, np.ndarray, np.ndarray],
    ):
        if architecture not in ARCHITECTURES:
            raise ValueError(f"ClosedLoop: architecture {architecture!r} (known: {', '.join(ARCHITECTURES)})")
        self.physics = physics
        self.model = model = physics.model.ptr
        self.data = physics.data.ptr
        self.feedback = feedback
        self.architecture = architecture
        self.substeps = int(substeps)
        self.dt = float(dt)
        self.reference = np.asarray(reference, dtype=float)
        self.initial = tuple(np.asarray(x, dtype=float) for x in initial)
        self._read = sensor_reader(self.physics, feedback.observes)
        self._ref = tuple(np.ascontiguousarray(self.reference[:, j]).tolist() for j in range(3))
        self._lo, self._hi = (np.asarray(b, dtype=float) for b in model.actuator_ctrlrange.T)
        limited = model.actuator_ctrllimited.astype(bool)
        self._lo = np.where(limited, self._lo, -np.inf).tolist()
        self._hi = np.where(limited, self._hi, np.inf).tolist()
        self.n_outputs = self.reference.shape[2]
        self.n_inputs = self.n_outputs if architecture == SERIAL else model.nu

    @property
    def horizon(self) -> int:
        """Returns N, the samples of the reference."""
        return self.reference.shape[0]

    def _reset(self) -> None:
        qpos, qvel, act = self.initial
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        if self.model.na:
            self.data.act[:] = act

    def _input(self, k: int, v_k: list[float]) -> tuple[list[float], list[float]]:
        """Returns (u_k clipped, y_k) at the data's current state (sensors computed)."""
        y, y_dot, extra = self._read()
        y_d, yd_dot, yd_ddot = self._ref[0][k], self._ref[1][k], self._ref[2][k]
        e = [a - b for a, b in zip(y_d, y, strict=True)]
        e_dot = [a - b for a, b in zip(yd_dot, y_dot, strict=True)]
        u = loop_input(
            self.feedback, self.architecture, k, k * self.dt, e, e_dot, yd_dot, yd_ddot, extra, v_k
        )
        return list(map(min, map(max, u, self._lo), self._hi)), y

    def simulate(self, v: np.ndarray | None = None) -> LoopRun:
        """Returns the closed-loop trial with ILC input v (N, n_inputs), default 0."""
        m, d, n = self.model, self.data, self.horizon
        v_rows = np.zeros((n, self.n_inputs)).tolist() if v is None else np.asarray(v, float).tolist()
        size = mujoco.mj_stateSize(m, _STATE)
        states = np.empty((n, self.substeps, size))
        y = np.empty((n, self.n_outputs))
        u = np.empty((n, m.nu))
        self._reset()
        for k in range(n):
            mujoco.mj_forward(m, d)  # the sensors of x_k, as the plant's step leaves them
            u[k], y[k] = self._input(k, v_rows[k])
            d.ctrl[:] = u[k]
            for j in range(self.substeps):
                mujoco.mj_getState(m, d, states[k, j], _STATE)
                mujoco.mj_step(m, d)
        return LoopRun(states, y, u)

    def linearize(
        self,
        run: LoopRun,
        v: np.ndarray | None = None,
        eps: float = lifted.FD_EPS,
        every_substep: bool = True,
    ) -> lifted.LinearSystem:
        """Returns the LTV closed-loop model (A_k, B_k, C_k, D_k) about ``run`` (made by
        :meth:`simulate` with the same v, default 0): from v (N, n_inputs) to the tracked
        outputs y (N, p), in the tangent state (module docstring). ``every_substep``: as
        :func:`~ilc_mj.control.lifted.linearize_trajectory`."""
        m, d = self.model, self.data
        n = run.states.shape[0]
        v_rows = np.zeros((n, self.n_inputs)).tolist() if v is None else np.asarray(v, float).tolist()
        plant = lifted.linearize_trajectory(m, run.states, np.zeros(0, dtype=int), eps, every_substep)
        nv, na = m.nv, m.na
        nx, nu, p, q = 2 * nv + na, m.nu, self.n_outputs, self.n_inputs
        k_x = np.empty((n, nu, nx))
        c = np.empty((n, p, nx))
        k_v = np.empty((n, nu, q))
        dq = np.zeros(nv)
        for k in range(n):
            mujoco.mj_setState(m, d, run.states[k, 0], _STATE)
            qpos0, qvel0, act0 = d.qpos.copy(), d.qvel.copy(), d.act.copy()
            for j in range(nx):
                columns = []
                for sign in (1.0, -1.0):
                    if j < nv:  # qpos in the tangent space: a free joint's quaternion stays unit
                        dq[j] = sign * eps
                        mujoco.mj_integratePos(m, d.qpos, dq, 1.0)
                        dq[j] = 0.0
                    elif j < 2 * nv:
                        d.qvel[j - nv] += sign * eps
                    else:
                        d.act[j - 2 * nv] += sign * eps
                    mujoco.mj_forward(m, d)
                    columns.append(self._input(k, v_rows[k]))
                    d.qpos[:], d.qvel[:], d.act[:] = qpos0, qvel0, act0
                (u_p, y_p), (u_m, y_m) = columns
                k_x[k, :, j] = np.subtract(u_p, u_m) / (2.0 * eps)
                c[k, :, j] = np.subtract(y_p, y_m) / (2.0 * eps)
            mujoco.mj_forward(m, d)  # the sensors of x_k again
            for i in range(q):
                plus, minus = list(v_rows[k]), list(v_rows[k])
                plus[i] += eps
                minus[i] -= eps
                u_p, _ = self._input(k, plus)
                u_m, _ = self._input(k, minus)
                k_v[k, :, i] = np.subtract(u_p, u_m) / (2.0 * eps)
        a = plant.a + plant.b @ k_x
        b = plant.b @ k_v
        return lifted.LinearSystem(a, b, c, np.zeros((n, p, q)))

    def linearize_rest(self, eps: float = lifted.FD_EPS) -> lifted.LinearSystem:
        """Returns the LTI closed-loop model about the initial state with the reference held
        at its first sample (ẏ_d = ÿ_d = 0) and v = 0: about hover / rest."""
        rest = np.zeros((1, 3, self.n_outputs))
        rest[0, 0] = self.reference[0, 0]
        held = ClosedLoop(
            self.physics,
            self.feedback,
            self.architecture,
            self.substeps,
            self.dt,
            rest,
            self.initial,
        )
        system = held.linearize(held.simulate(), eps=eps)
        return lifted.LinearSystem(*(x[0] for x in (system.a, system.b, system.c, system.d)))
