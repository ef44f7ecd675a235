"""The flexible link of ``models/srv02_flex.xml``, added to its MjSpec as N hinged segments.

The link (thesis Table 3.1: linear density rho, length l, bending stiffness EI, tip mass m_t)
is a chain of ``segments`` rigid bodies joined by hinges about the vertical axis, each hinge a
rotational spring ``k = EI / dl`` with ``dl = l / segments``. The hinges sit at the middles of
the segments: a rigid half-segment (length dl/2) is clamped to the hub, hinges ``flex_1`` ...
``flex_N`` sit at x = (i - 1/2)·dl, the segments between them are dl long and the last one is
dl/2 long and carries the tip mass at x = l. Each spring thus stands for the flexibility of the
dl of beam centred on it, which converges much faster than hinges at segment ends.

Damping is stiffness-proportional (Kelvin–Voigt-like material damping), ``c = beta·k`` on
every hinge, with ``beta = 2·zeta_1/omega_1`` so that the first hub-locked bending mode has the
damping ratio ``zeta_1`` (custom numeric ``flex_damping_ratio``) and higher modes proportionally
more (zeta_n = zeta_1·omega_n/omega_1), which also tames the stiff high chain modes.

``models/srv02_flex.xml`` is the plant without the chain (hub, clamp, actuator, sensors,
defaults, the link constants in its ``<custom>`` block); :func:`add_link` adds the chain to
its MjSpec. ``ilc_mj.plants.srv02_flex.build_model`` is the one caller that compiles it.
"""

from __future__ import annotations

import math

import mujoco

CONTROL_PERIOD = 0.002
"""Control period [s] the timestep must divide exactly."""

_CONSTANTS = ("flex_rho", "flex_length", "flex_ei", "flex_tip_mass", "flex_damping_ratio")
# Parent of the chain and default class of its elements, both in models/srv02_flex.xml.
_PARENT, _CLASS = "clamp", "flex_link"
# A thin aluminium strip: its width 0.02 m (vertical) and thickness serve only the picture and
# the (irrelevant) inertias about the link's own axis; only rotations about z exist.
_WIDTH, _THICKNESS = 0.02, 0.0016
_TIP_RADIUS = 0.01  # m, the tip mass' sphere (picture; its rotary inertia is negligible)


def flex_constants(spec: mujoco.MjSpec) -> dict[str, float]:
    """Returns the link constants (SI units) from the ``<custom>`` numerics of ``spec``.

    Keys: flex_rho [kg/m], flex_length [m], flex_ei [N·m²], flex_tip_mass [kg],
    flex_damping_ratio [-].
    """
    values: dict[str, float] = {}
    for name in _CONSTANTS:
        numeric = spec.numeric(name)
        if numeric is None or len(numeric.data) != 1:
            raise KeyError(f"model {spec.modelname!r}: <custom> lacks a scalar numeric {name}")
        values[name] = float(numeric.data[0])
    return values


def beam_lambdas(mu: float, count: int = 2) -> list[float]:
    """Returns the first ``count`` roots of the clamped–free beam-with-tip-mass equation.

    1 + cos λ cosh λ + μ λ (cos λ sinh λ − sin λ cosh λ) = 0, μ = m_t / (ρ l); plain bisection
    on a fine grid so that this module needs no scipy.
    """

    def f(x: float) -> float:
        return (
            1
            + math.cos(x) * math.cosh(x)
            + mu * x * (math.cos(x) * math.sinh(x) - math.sin(x) * math.cosh(x))
        )

    roots: list[float] = []
    step = 0.01
    x = step
    while len(roots) < count:
        a, b = x, x + step
        if f(a) * f(b) < 0:
            for _ in range(100):
                c = 0.5 * (a + b)
                if f(a) * f(c) <= 0:
                    b = c
                else:
                    a = c
            roots.append(0.5 * (a + b))
        x += step
    return roots


def timestep_for(segments: int, constants: dict[str, float]) -> float:
    """Returns the timestep [s]: the largest CONTROL_PERIOD/n meeting both rules below.

    Accuracy: h·omega_2 <= 0.06 for the second bending mode (about 100 steps per period).
    Stability: implicitfast integrates the hinge springs explicitly but the hinge damping
    c = beta·k implicitly. For a mode of frequency omega that update is stable iff
    omega²·(h² − 2·beta·h) < 4, so with stiffness-proportional damping every mode is stable
    once h < 2·beta; we require omega_max²·(h² − 2·beta·h) <= 1 (a factor 2 on omega) with
    omega_max <= 7·N²·sqrt(EI/(rho·l⁴)), a bound on the stiffest hub-locked chain mode
    (eigenvalues for N = 4…40 give 6.3…6.91 times that scale).
    """
    rho, length, ei = constants["flex_rho"], constants["flex_length"], constants["flex_ei"]
    mu = constants["flex_tip_mass"] / (rho * length)
    scale = math.sqrt(ei / (rho * length**4))
    lam1, lam2 = beam_lambdas(mu, 2)
    beta = 2 * constants["flex_damping_ratio"] / (lam1**2 * scale)
    omega_2 = lam2**2 * scale
    omega_max = 7.0 * segments**2 * scale
    substeps = 1
    while True:
        h = CONTROL_PERIOD / substeps
        if h * omega_2 <= 0.06 and omega_max**2 * (h * h - 2 * beta * h) <= 1:
            return h
        substeps += 1


def _r(x: float) -> float:
    # Derived values carry 7 significant digits, the precision the model had when it was
    # written out as MJCF text: the compiled model, and so every result, stays bitwise that
    # of the earlier generated models/srv02_flex.xml (the constants themselves have 3-4).
    return float(f"{x:.7g}")


def _strip_inertia(mass: float, length: float) -> list[float]:
    """Returns the diagonal inertia [kg·m²] of a segment of the strip about its centre.

    izz (in-plane) is that of a slender rod, m·length²/12; the other two belong to the strip
    cross-section and play no part (only rotations about z exist).
    """
    izz = mass * length**2 / 12
    iyy = mass * (length**2 + _WIDTH**2) / 12
    ixx = mass * (_WIDTH**2 + _THICKNESS**2) / 12
    return [_r(ixx), _r(iyy), _r(izz)]


def add_link(spec: mujoco.MjSpec, segments: int) -> None:
    """Adds the N = ``segments`` (>= 2) segment link and the tip mass to the srv02_flex spec.

    Under body ``clamp``: ``link_0`` (rigid half-segment [0, dl/2]), ``link_1`` ...
    ``link_N`` each behind hinge ``flex_i`` at x = (i − ½)·dl (link_N is dl/2 long), then
    body ``tip_mass`` with site ``tip`` at x = l. Sets the timestep (:func:`timestep_for`)
    and appends numeric ``flex_segments`` = N. Constants: :func:`flex_constants` of ``spec``.
    """
    if isinstance(segments, bool) or not isinstance(segments, int) or segments < 2:
        raise ValueError(f"segments must be an int >= 2, got {segments!r}")
    c = flex_constants(spec)
    rho, length, ei, tip_mass = c["flex_rho"], c["flex_length"], c["flex_ei"], c["flex_tip_mass"]
    n = segments
    dl = length / n
    k = ei / dl
    lam1 = beam_lambdas(tip_mass / (rho * length), 1)[0]
    beta = 2 * c["flex_damping_ratio"] / (lam1**2 * math.sqrt(ei / (rho * length**4)))
    spec.option.timestep = timestep_for(n, c)  # exact: it must divide the control period
    full_mass, half_mass = rho * dl, rho * dl / 2

    def segment(parent: mujoco.MjsBody, i: int, pos: float, seg: float, mass: float) -> mujoco.MjsBody:
        body = parent.add_body(
            name=f"link_{i}",
            pos=[_r(pos), 0, 0],
            mass=_r(mass),
            ipos=[_r(seg / 2), 0, 0],
            inertia=_strip_inertia(mass, seg),
            explicitinertial=True,
            **({"childclass": _CLASS} if i == 0 else {}),
        )
        if i > 0:  # hinge at the body's origin, the middle of the dl of beam it stands for
            body.add_joint(name=f"flex_{i}", stiffness=[_r(k), 0, 0], damping=[_r(beta * k), 0, 0])
        body.add_geom(
            name=f"link_{i}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[_r(seg / 2), 0, 0],
            size=[_r(seg / 2), _r(_THICKNESS / 2), _r(_WIDTH / 2)],
        )
        return body

    body = segment(spec.body(_PARENT), 0, 0.0, dl / 2, half_mass)
    for i in range(1, n + 1):
        last = i == n
        body = segment(
            body, i, dl / 2 if i == 1 else dl, dl / 2 if last else dl, half_mass if last else full_mass
        )
    # m_t (thesis Table 3.1) as a point mass at x = l; the rotary inertia of a 0.01 m sphere,
    # 2/5·m·r², is negligible and only keeps the body valid.
    tip_inertia = _r(0.4 * tip_mass * _TIP_RADIUS**2)
    tip = body.add_body(
        name="tip_mass",
        pos=[_r(dl / 2), 0, 0],
        mass=_r(tip_mass),
        ipos=[0, 0, 0],
        inertia=[tip_inertia] * 3,
        explicitinertial=True,
    )
    tip.add_geom(
        name="tip_mass", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[_TIP_RADIUS, 0, 0], rgba=[0.8, 0.3, 0.2, 1]
    )
    tip.add_site(name="tip")
    spec.add_numeric(name="flex_segments", data=[n])
