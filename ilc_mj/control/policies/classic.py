"""The thesis' rigid-manipulator controllers: P-type, PD-type and adaptive-type ILC.

Each has a frozen gains dataclass (validated from the task TOML, ``[controllers.<name>]``)
and a policy class. One input channel per output channel (square plants).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ilc_mj.control.laws import classic as laws
from ilc_mj.control.policies.base import ILCPolicy, require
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

    def act(self, k, observation):
        return self.u_ff[k], {}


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


class AdaptivePolicy(ILCPolicy):
    """Adaptive-type ILC: τ_i = β·L·s_i + H_i + Y·Θ̂_i, s = ė + α·e.

    Feedback acts from the first trial; H and Θ̂ (pointwise in time) are learned
    between trials with projection. Records ``s``.
    """

    def __init__(self, gains: AdaptiveGains, horizon: int, action_spec):
        super().__init__(horizon, action_spec)
        self.gains = gains
        self.learning = gains.learning
        self.h = np.zeros((self.horizon, self.n_actions))
        self.theta = np.zeros((self.horizon, 2 * self.n_actions))
        self._regressor = np.zeros((self.horizon, self.n_actions, 2 * self.n_actions))

    def act(self, k, observation):
        name = type(self).__name__
        e = require(observation, "error", name)
        e_dot = require(observation, "error_rate", name)
        s = laws.sliding_variable(e, e_dot, self.gains.alpha)
        y = desired_regressor(
            require(observation, "reference_accel", name), require(observation, "reference_rate", name)
        )
        self._regressor[k] = y
        u = laws.adaptive_control(s, self.h[k], self.theta[k], y, self.gains.beta, self.gains.gain_l)
        return u, {"s": s}

    def learn(self, record):
        g = self.gains
        self.h, self.theta = laws.adaptive_update(
            self.h, self.theta, record["s"], self._regressor, g.beta, g.gain_l, g.h_bound, g.theta_bound
        )

    def signal_names(self):
        return ("s",)
