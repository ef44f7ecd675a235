"""The thesis' rigid-manipulator controllers: P-type, PD-type and adaptive-type ILC.

Each has a frozen gains dataclass (validated from the task TOML, ``[controllers.<name>]``)
and a policy class. One input channel per output channel (square plants).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ilc_mj.control.laws import classic as laws
from ilc_mj.control.policies.base import ILCPolicy, clip_like_step
from ilc_mj.schema import bounds


@dataclass(frozen=True)
class PGains:
    """P-type ILC (eq. 2.4). ``p``: learning gain (input units per output unit);
    ``lead``: samples the error is advanced by (see :func:`ilc_mj.control.laws.classic.p_type_update`)."""

    p: float = field(metadata=bounds(lo=0.0, lo_open=True))
    lead: int = field(default=1, metadata=bounds(lo=0))


@dataclass(frozen=True)
class PDGains:
    """PD-type ILC (eq. 3.29). Thesis: Γ = 0.8, R = −0.12 (with e = y_d − y)."""

    gamma: float = field(default=0.8, metadata=bounds(lo=0.0, lo_open=True))
    r: float = -0.12


@dataclass(frozen=True)
class AdaptiveGains:
    """Adaptive-type ILC (eqs. 3.45–3.49). Thesis: β = 1, L = 2, α = 1/3; H₁ = Θ̂₁ = 0.

    ``h_bound`` and ``theta_bound`` are the projection bounds T^b, Θ^b of eqs. 2.33/2.44
    (the thesis gives none: ours are the actuator range and a bound several times the
    true parameters). ``learning = false`` keeps the feedback E and drops the learning:
    the feedback-only baseline.
    """

    beta: float = field(default=1.0, metadata=bounds(lo=0.0, lo_open=True))
    gain_l: float = field(default=2.0, metadata=bounds(lo=0.0, lo_open=True))
    alpha: float = field(default=1.0 / 3.0, metadata=bounds(lo=0.0, lo_open=True))
    h_bound: float = field(default=10.0, metadata=bounds(lo=0.0, lo_open=True))
    theta_bound: float = field(default=1.0, metadata=bounds(lo=0.0, lo_open=True))
    learning: bool = True


class FeedforwardPolicy(ILCPolicy):
    """A pure feed-forward ILC: trial i plays u_i back (u₁ = 0); subclasses say how
    u_{i+1} is learned from the record."""

    def __init__(self, gains, horizon: int, action_spec):
        super().__init__(horizon, action_spec)
        self.gains = gains
        self.u_ff = np.zeros((self.horizon, self.n_actions))

    def act_arrays(self, k, t, e, e_dot, ref_rate, ref_accel, extra):
        if k == 0:
            self._u_rows = self.u_ff.tolist()
        return self._u_rows[k], ()

    def planned_input(self) -> np.ndarray:
        return clip_like_step(self.u_ff, self.lower, self.upper)


class PTypePolicy(FeedforwardPolicy):
    """P-type ILC: u_{i+1} = u_i + p·e_i (advanced by ``lead`` samples)."""

    def learn(self, record):
        self.u_ff = laws.p_type_update(record["u"], record["error"], self.gains.p, self.gains.lead)


class PDTypePolicy(FeedforwardPolicy):
    """PD-type ILC: u_{i+1} = u_i + Γ(ė_i − R e_i); no response in trial 1."""

    def learn(self, record):
        self.u_ff = laws.pd_type_update(
            record["u"], record["error"], record["error_rate"], self.gains.gamma, self.gains.r
        )


def desired_regressor(reference_accel: np.ndarray, reference_rate: np.ndarray) -> np.ndarray:
    """Returns the regressor Y for J·q̈ + B·q̇ = u evaluated on the reference.

    Per channel c, Y[c] = [q̈_d,c, q̇_d,c] placed in columns (2c, 2c+1): shape
    (n_channels, 2·n_channels), or with a leading time axis. Using the desired
    trajectory (not the measured one) keeps Y identical in every trial and free of
    sensor noise — a choice the thesis leaves open.
    """
    acc = np.asarray(reference_accel, dtype=float)
    rate = np.asarray(reference_rate, dtype=float)
    n = acc.shape[-1]
    y = np.zeros((*acc.shape, 2 * n))
    idx = np.arange(n)
    y[..., idx, 2 * idx] = acc
    y[..., idx, 2 * idx + 1] = rate
    return y


def adaptive_control_sample(
    s: list[float],
    h: list[float],
    theta: list[float],
    reference_accel: list[float],
    reference_rate: list[float],
    beta: float,
    gain_l: float,
) -> list[float]:
    """Returns :func:`~ilc_mj.control.laws.classic.adaptive_control` at one sample with the
    :func:`desired_regressor` of (ÿ_d, ẏ_d), as floats: the same IEEE operations in the
    same order, so bitwise the same τ (tests/test_fast_path.py checks it), without numpy's
    per-call cost on 1–2-element arrays at every control step.

    s, h, ÿ_d, ẏ_d: (n,) floats; theta (2n,): Θ̂ of sample k. With Y = [ÿ_d,c, ẏ_d,c] in
    columns (2c, 2c+1): Θ' = Θ̂ + β·Yᵀs, τ_c = β·L·s_c + H_c + Y_c·Θ'. The einsums of the
    law sum from 0.0 (``0.0 + …`` here: it turns −0.0 into +0.0 as they do).
    """
    bl = beta * gain_l
    out = []
    for c, (s_c, acc, rate) in enumerate(zip(s, reference_accel, reference_rate, strict=True)):
        th_a = theta[2 * c] + beta * (0.0 + acc * s_c)
        th_r = theta[2 * c + 1] + beta * (0.0 + rate * s_c)
        out.append(bl * s_c + h[c] + ((0.0 + acc * th_a) + rate * th_r))
    return out


class AdaptivePolicy(ILCPolicy):
    """Adaptive-type ILC: τ_i = β·L·s_i + H_i + Y·Θ̂ (:func:`~ilc_mj.control.laws.classic.adaptive_control`),
    s = ė + α·e.

    Feedback acts from the first trial; H and Θ̂ (pointwise in time) are learned
    between trials with projection. Records ``s``.
    """

    def __init__(self, gains: AdaptiveGains, horizon: int, action_spec):
        super().__init__(horizon, action_spec)
        self.gains = gains
        self.learning = gains.learning
        self.h = np.zeros((self.horizon, self.n_actions))
        self.theta = np.zeros((self.horizon, 2 * self.n_actions))
        # this trial's H, Θ̂ and reference as rows of floats (the per-step law is scalar)
        self._h_rows: list = []
        self._theta_rows: list = []
        self._accel_rows: list = []
        self._rate_rows: list = []

    def act_arrays(self, k, t, e, e_dot, ref_rate, ref_accel, extra):
        g = self.gains
        if k == 0:
            self._h_rows, self._theta_rows = self.h.tolist(), self.theta.tolist()
            self._accel_rows, self._rate_rows = [None] * self.horizon, [None] * self.horizon
        s = [laws.sliding_variable(x, x_dot, g.alpha) for x, x_dot in zip(e, e_dot, strict=True)]
        self._accel_rows[k] = ref_accel
        self._rate_rows[k] = ref_rate
        u = adaptive_control_sample(
            s, self._h_rows[k], self._theta_rows[k], ref_accel, ref_rate, g.beta, g.gain_l
        )
        return u, (s,)

    def learn(self, record):
        g = self.gains
        regressor = desired_regressor(np.array(self._accel_rows), np.array(self._rate_rows))
        self.h, self.theta = laws.adaptive_update(
            self.h, self.theta, record["s"], regressor, g.beta, g.gain_l, g.h_bound, g.theta_bound
        )

    def signal_names(self):
        return ("s",)
