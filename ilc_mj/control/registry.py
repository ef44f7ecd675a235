"""Controllers: ILC policies and the registry that task files name them by (``law``).

A law registers its frozen gains dataclass and its policy class here; adding a law
touches its own module and one line below.

Laws from other packages (your own ILC design) need no edit here: :func:`get_law` also
finds

* an entry point of the group ``ilc_mj.laws`` (``[project.entry-points."ilc_mj.laws"]``
  in the package's pyproject.toml), by its name: ``law = "mine"`` in a task file, or
  ``ilc-mj score mine``;
* ``"package.module:Name"``, imported on first use (``ilc-mj score package.module:Name``).

What an entry point or ``module:Name`` points at is a :class:`Law`, or a policy class (an
:class:`~ilc_mj.control.policies.base.ILCPolicy` taking ``(gains, horizon, action_spec)``)
with class attributes ``Gains`` (its frozen gains dataclass) and ``plants`` (the plant
names it applies to); the first line of its docstring is its summary. A plug-in that
cannot be imported or is malformed is a one-line :class:`~ilc_mj.errors.IlcError` naming
the entry point, raised only when that law is looked up. The installed entry points are
scanned once per process: after installing a plug-in into a running process, call
:func:`refresh_plugins`.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import importlib.metadata
from dataclasses import dataclass
from types import MappingProxyType

from ilc_mj.control.policies.architectures import (
    DroneGradientGains,
    DroneInversionGains,
    DroneNormOptimalGains,
    DroneQPDGains,
    GimbalGradientGains,
    GimbalInversionGains,
    GimbalNormOptimalGains,
    GimbalQPDGains,
    GradientClosedLoop,
    InversionClosedLoop,
    NormOptimalClosedLoop,
    QPDClosedLoop,
)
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
from ilc_mj.control.policies.variants import (
    ConstrainedGains,
    ConstrainedPolicy,
    GradientGains,
    GradientPolicy,
    InversionGains,
    InversionPolicy,
    ModelFreeGains,
    ModelFreePolicy,
    NormOptimalGains,
    NormOptimalPolicy,
    QPDGains,
    QPDPolicy,
    plant_model,
)
from ilc_mj.errors import IlcError
from ilc_mj.plants import plant_names


@dataclass(frozen=True)
class Law:
    """A registered learning law: its gains schema, policy class and a one-line summary.

    ``plants``: the plants it applies to (a task of another plant naming it is an error;
    ``ilc-mj score`` runs it on every task of these); empty: not declared, no check.
    ``origin``: where it came from (empty for this package's own; an entry point, or
    ``module:Name``)."""

    gains: type
    policy: type
    summary: str
    plants: tuple[str, ...] = ()
    origin: str = ""


#: the plants with one actuator per tracked output (the rigid-arm laws act channel by channel)
_ARMS = ("srv02_rigid", "srv02_flex")

LAWS: dict[str, Law] = {
    "p": Law(PGains, PTypePolicy, "P-type ILC, eq. 2.4", _ARMS),
    "pd": Law(PDGains, PDTypePolicy, "PD-type (Arimoto) ILC, eq. 3.29", _ARMS),
    "adaptive": Law(AdaptiveGains, AdaptivePolicy, "adaptive-type ILC, eqs. 3.45-3.49", _ARMS),
    "drone_ilc": Law(DroneILCGains, DroneILCPolicy, "hierarchical adaptive ILC, thesis 4.2", ("qdrone",)),
    "gimbal_ilc": Law(GimbalILCGains, GimbalILCPolicy, "attitude-loop adaptive ILC, 4.2.1", ("gimbal",)),
    "flexible": Law(
        FlexibleGains, FlexibleAdaptivePolicy, "flexible-arm adaptive ILC, §3.2.3", ("srv02_flex",)
    ),
    # the literature's variants on the rotorcraft's stabilising feedback (serial / parallel)
    "drone_norm_optimal": Law(
        DroneNormOptimalGains, NormOptimalClosedLoop, "norm-optimal ILC on the closed loop", ("qdrone",)
    ),
    "gimbal_norm_optimal": Law(
        GimbalNormOptimalGains, NormOptimalClosedLoop, "norm-optimal ILC on the closed loop", ("gimbal",)
    ),
    "drone_qpd": Law(DroneQPDGains, QPDClosedLoop, "Q-filtered PD ILC on the reference", ("qdrone",)),
    "gimbal_qpd": Law(GimbalQPDGains, QPDClosedLoop, "Q-filtered PD ILC on the reference", ("gimbal",)),
    "drone_gradient": Law(
        DroneGradientGains, GradientClosedLoop, "gradient ILC on the closed loop", ("qdrone",)
    ),
    "gimbal_gradient": Law(
        GimbalGradientGains, GradientClosedLoop, "gradient ILC on the closed loop", ("gimbal",)
    ),
    "drone_inversion": Law(
        DroneInversionGains, InversionClosedLoop, "model-inversion ILC on the closed loop", ("qdrone",)
    ),
    "gimbal_inversion": Law(
        GimbalInversionGains, InversionClosedLoop, "model-inversion ILC on the closed loop", ("gimbal",)
    ),
    # the literature's variants on the servos, feed-forward (ilc_mj/control/policies/variants.py)
    "qpd": Law(QPDGains, QPDPolicy, "Q-filtered PD-type ILC", _ARMS),
    "gradient": Law(GradientGains, GradientPolicy, "gradient ILC on the linearisation", _ARMS),
    "norm_optimal": Law(NormOptimalGains, NormOptimalPolicy, "norm-optimal ILC (Riccati form)", _ARMS),
    "constrained": Law(ConstrainedGains, ConstrainedPolicy, "norm-optimal ILC in the input range", _ARMS),
    "inversion": Law(InversionGains, InversionPolicy, "model-inversion ILC (regularised)", _ARMS),
    "model_free": Law(ModelFreeGains, ModelFreePolicy, "gradient ILC, Gᵀe from one probe trial", _ARMS),
}

#: the entry-point group other packages register their laws in
ENTRY_POINT_GROUP = "ilc_mj.laws"


@functools.cache
def _scan_entry_points() -> MappingProxyType[str, importlib.metadata.EntryPoint]:
    # scanned once per process: importlib.metadata reads every installed distribution's
    # metadata (~10 ms), and a task-file error lists the law names; refresh_plugins() rescans
    found: dict[str, importlib.metadata.EntryPoint] = {}
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(ep.name, ep)
    return MappingProxyType(found)


def _entry_points() -> dict[str, importlib.metadata.EntryPoint]:
    """Returns the group's entry points by name, none loaded (the first of a name wins),
    as installed when this process first asked (:func:`refresh_plugins` to rescan)."""
    return dict(_scan_entry_points())


def refresh_plugins() -> None:
    """Forgets the scanned entry points and the laws loaded so far: a package installed
    (or removed) since this process first looked is seen by the next lookup."""
    _scan_entry_points.cache_clear()
    get_law.cache_clear()


def law_names() -> tuple[str, ...]:
    """Returns the names a task file may give as ``law``: this package's laws, then the
    entry points of ``ilc_mj.laws`` (not imported); ``module:Name`` is accepted besides."""
    return (*LAWS, *(n for n in _entry_points() if n not in LAWS))


def as_law(obj: object, origin: str) -> Law:
    """Returns ``obj`` as a :class:`Law`: a Law (its ``origin`` set), or a policy class with
    ``Gains`` and ``plants``. Anything else, or a law declaring unknown plants or none, is
    an IlcError naming ``origin``."""
    if isinstance(obj, Law):
        law = obj if obj.origin else dataclasses.replace(obj, origin=origin)
    elif isinstance(obj, type) and hasattr(obj, "Gains"):
        doc = (obj.__doc__ or obj.__name__).strip().splitlines()[0]
        plants = getattr(obj, "plants", ())
        if isinstance(plants, str):
            plants = (plants,)
        law = Law(obj.Gains, obj, doc, tuple(plants), origin)
    else:
        raise IlcError(
            f"{origin}: expected an ilc_mj Law or a policy class with class attributes Gains "
            f"and plants, got {obj!r}"
        )
    if not (isinstance(law.gains, type) and dataclasses.is_dataclass(law.gains)):
        raise IlcError(f"{origin}: Gains must be a dataclass, got {law.gains!r}")
    if not callable(law.policy):
        raise IlcError(f"{origin}: the policy must be a class taking (gains, horizon, action_spec)")
    known = plant_names()
    if not law.plants or not all(isinstance(p, str) for p in law.plants):
        raise IlcError(f"{origin}: declares no plants (plants = a tuple of {', '.join(known)})")
    unknown = [p for p in law.plants if p not in known]
    if unknown:
        raise IlcError(f"{origin}: unknown plant {unknown[0]!r} (known: {', '.join(known)})")
    return law


def _load(ep_or_spec: importlib.metadata.EntryPoint | str, origin: str) -> Law:
    try:
        if isinstance(ep_or_spec, str):
            module, _, attr = ep_or_spec.partition(":")
            obj = importlib.import_module(module)
            for part in attr.split("."):
                obj = getattr(obj, part)
        else:
            obj = ep_or_spec.load()
    except Exception as err:  # noqa: BLE001 - any failure of a plug-in's import is the user's to fix
        message = str(err).splitlines()[0] if str(err) else ""
        raise IlcError(f"{origin}: cannot load: {type(err).__name__}: {message}") from None
    return as_law(obj, origin)


@functools.cache
def get_law(name: str) -> Law | None:
    """Returns the law a task file names: this package's, an ``ilc_mj.laws`` entry point's
    (loaded on first use) or ``module:Name``'s (imported); None if there is no such law.
    A plug-in that fails to load raises a one-line IlcError naming it."""
    if name in LAWS:
        return LAWS[name]
    if ":" in name:
        module, _, attr = name.partition(":")
        if not module or not attr:
            raise IlcError(f"law {name!r}: expected package.module:Name")
        return _load(name, f"law {name!r}")
    ep = _entry_points().get(name)
    if ep is None:
        return None
    return _load(ep, f"entry point {name!r} = {ep.value!r} (group {ENTRY_POINT_GROUP})")


def make_policy(controller, env, horizon: int | None = None) -> ILCPolicy:
    """Returns a fresh policy for a ``ControllerSpec`` on ``env``.

    ``horizon`` defaults to the task's N (``env.task.spec.horizon_steps``). A policy class
    with ``uses_plant_model = True`` also gets ``plant=``, the
    :class:`~ilc_mj.control.policies.variants.PlantModel` of ``env`` (a copy of its MjModel,
    the initial state, substeps, output rows and actuator range).
    """
    if horizon is None:
        horizon = env.task.spec.horizon_steps
    law = get_law(controller.law)
    if law is None:
        raise IlcError(f"unknown law {controller.law!r} (known: {', '.join(law_names())})")
    if getattr(law.policy, "uses_plant_model", False):  # a model-based law: its own model copy
        return law.policy(controller.gains, horizon, env.action_spec(), plant=plant_model(env))
    return law.policy(controller.gains, horizon, env.action_spec())


__all__ = ["ENTRY_POINT_GROUP", "LAWS", "ILCPolicy", "Law", "as_law", "get_law", "law_names", "make_policy"]
