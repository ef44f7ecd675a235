"""Controllers: ILC policies and the registry that task files name them by (``law``).

A law registers its frozen gains dataclass and its policy class here; adding a law
touches its own module and one line below.
"""

from __future__ import annotations

from dataclasses import dataclass

from ilc_mj.control.policies.base import ILCPolicy
from ilc_mj.control.policies.classic import (
    AdaptiveGains,
    AdaptivePolicy,
    PDGains,
    PDTypePolicy,
    PGains,
    PTypePolicy,
)
from ilc_mj.control.policies.flexible import FlexibleAdaptivePolicy, FlexibleGains
from ilc_mj.control.policies.quadrotor import (
    DroneILCGains,
    DroneILCPolicy,
    GimbalILCGains,
    GimbalILCPolicy,
)


@dataclass(frozen=True)
class Law:
    """A registered learning law: its gains schema, policy class and a one-line summary."""

    gains: type
    policy: type
    summary: str


LAWS: dict[str, Law] = {
    "p": Law(PGains, PTypePolicy, "P-type ILC, eq. 2.4"),
    "pd": Law(PDGains, PDTypePolicy, "PD-type (Arimoto) ILC, eq. 3.29"),
    "adaptive": Law(AdaptiveGains, AdaptivePolicy, "adaptive-type ILC, eqs. 3.45-3.49"),
    "drone_ilc": Law(DroneILCGains, DroneILCPolicy, "hierarchical adaptive ILC, thesis 4.2"),
    "gimbal_ilc": Law(GimbalILCGains, GimbalILCPolicy, "attitude-loop adaptive ILC, 4.2.1"),
    "flexible": Law(FlexibleGains, FlexibleAdaptivePolicy, "flexible-arm adaptive ILC, §3.2.3"),
}


def make_policy(controller, env, horizon: int | None = None) -> ILCPolicy:
    """Returns a fresh policy for a ``ControllerSpec`` on ``env``.

    ``horizon`` defaults to the task's N (``env.task.spec.horizon_steps``).
    """
    if horizon is None:
        horizon = env.task.spec.horizon_steps
    law = LAWS[controller.law]
    return law.policy(controller.gains, horizon, env.action_spec())


__all__ = ["LAWS", "ILCPolicy", "Law", "make_policy"]
