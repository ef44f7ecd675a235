"""P-type ILC with a Q-filter over a PD feedback loop: an example of a law from your own
package, scored on the ilc_mj suite without editing ilc_mj (see this package's README).

Per trial i and sample k (one input per output channel, e = y_d − y, arrays (time, channel)):

    u_i(k) = f_i(k) + k_p·e_i(k) + k_d·ė_i(k)           feedback acts from trial 1
    f_{i+1} = Q[f_i + γ·e_i(· + lead)]                  P-type learning of the feed-forward

Q is a zero-phase low-pass (cut-off ``q_cutoff`` Hz). The feedback makes the loop from f
to y a stable low-pass with DC gain 1/k_p, so the P-type update converges at low
frequencies for 0 < γ/k_p < 2 (on an integrating plant — volts to angle — P-type learning
alone cannot: |1 − γ·P(jω)| > 1 as ω → 0); Q stops the learning where the loop's phase
lag passes 90° (|Q(1 − γ·G)| < 1 is the condition for every frequency).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ilc_mj.control.laws.classic import shift_ahead, zero_phase_lowpass
from ilc_mj.control.policies.base import ILCPolicy
from ilc_mj.schema import bounds


def pq_update(
    f: np.ndarray, e: np.ndarray, gamma: float, lead: int, cutoff_hz: float, dt: float
) -> np.ndarray:
    """Returns f_{i+1} = Q[f_i + γ·e_i(k + lead)]: f, e (N, channels) in V and rad, γ in V/rad,
    ``lead`` in samples, Q a zero-phase low-pass at ``cutoff_hz`` for samples ``dt`` s apart."""
    return zero_phase_lowpass(f + gamma * shift_ahead(e, lead), cutoff_hz, dt)


@dataclass(frozen=True)
class PQGains:
    """Gains of :class:`PQPolicy`, validated from a task file's ``[controllers.<name>]`` or
    ``--set`` (units for the arms: V per rad).

    ``k_p``, ``k_d``: the PD feedback (V/rad, V·s/rad); ``gamma``: the P-type learning
    gain (V/rad; γ/k_p = 1 learns the low frequencies in one trial); ``lead``: samples the
    error is advanced by (the plant's lag); ``q_cutoff``: the Q-filter (Hz, 0 = none).
    """

    k_p: float = field(default=5.0, metadata=bounds(lo=0.0))
    k_d: float = field(default=0.1, metadata=bounds(lo=0.0))
    gamma: float = field(default=5.0, metadata=bounds(lo=0.0, lo_open=True))
    lead: int = field(default=10, metadata=bounds(lo=0))
    q_cutoff: float = field(default=4.0, metadata=bounds(lo=0.0))


class PQPolicy(ILCPolicy):
    """P-type ILC with a Q-filter over PD feedback (example plug-in law)."""

    #: what ilc_mj reads: the gains dataclass and the plants the law applies to
    Gains = PQGains
    plants = ("srv02_rigid", "srv02_flex")

    def __init__(self, gains: PQGains, horizon: int, action_spec):
        super().__init__(horizon, action_spec)
        self.gains = gains
        self.f = np.zeros((self.horizon, self.n_actions))  # the learned feed-forward (V)
        self._f_rows: list[list[float]] = []
        self.dt = 0.0

    def act_arrays(self, k, t, e, e_dot, ref_rate, ref_accel, extra):
        """Returns u(k) = f(k) + k_p·e(k) + k_d·ė(k) (e, ė: floats per output channel) and
        no signals of its own."""
        if k == 0:
            self._f_rows = self.f.tolist()  # this trial's feed-forward, as floats
        elif k == 1 and not self.dt:
            self.dt = t  # Δ, the control step (s): t_1 = Δ
        g = self.gains
        f = self._f_rows[k]
        return [f[c] + g.k_p * e[c] + g.k_d * e_dot[c] for c in range(len(e))], ()

    def learn(self, record):
        g = self.gains
        self.f = pq_update(self.f, record["error"], g.gamma, g.lead, g.q_cutoff, self.dt)
