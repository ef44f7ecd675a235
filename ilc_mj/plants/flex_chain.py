"""Generator of ``models/srv02_flex.xml``: the SRV02 hub carrying an N-segment flexible link.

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

The physics constants are read from the ``<custom>`` block of the checked-in
``models/srv02_flex.xml`` (they live only in the MJCF); ``python -m ilc_mj.plants.flex_chain``
regenerates that file for :data:`DEFAULT_SEGMENTS`.

The returned XML includes ``common/srv02_*.xml`` by relative path. Load it with
:func:`load_flex_model`, or with ``mujoco.MjModel.from_xml_string(xml, flex_model_assets())``,
or write it into the models folder and use ``from_xml_path``.

This module imports nothing from the rest of ``ilc_mj`` on purpose.
"""

from __future__ import annotations

import math
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from ilc_mj.resources import models_dir

DEFAULT_SEGMENTS = 10
"""Default N: hub-locked modes 1 and 2 within 0.14 % and 0.40 % of the Euler–Bernoulli beam."""

CONTROL_PERIOD = 0.002
"""Control period [s] the timestep must divide exactly."""

_COMMON_FILES = (
    "srv02_defaults.xml",
    "srv02_base.xml",
    "srv02_hub.xml",
    "srv02_actuator.xml",
    "srv02_sensor.xml",
)
_CONSTANTS = ("flex_rho", "flex_length", "flex_ei", "flex_tip_mass", "flex_damping_ratio")


def flex_constants(path: Path | None = None) -> dict[str, float]:
    """Returns the link constants (SI units) from the ``<custom>`` block of srv02_flex.xml.

    Keys: flex_rho [kg/m], flex_length [m], flex_ei [N·m²], flex_tip_mass [kg],
    flex_damping_ratio [-].
    """
    path = path or models_dir() / "srv02_flex.xml"
    root = ET.parse(path).getroot()
    values = {el.get("name"): el.get("data") for el in root.iter("numeric")}
    missing = [name for name in _CONSTANTS if values.get(name) is None]
    if missing:
        raise KeyError(f"{path}: <custom> lacks numeric {', '.join(missing)}")
    return {name: float(values[name]) for name in _CONSTANTS}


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


def _num(x: float) -> str:
    return f"{x:.7g}"


def flex_model_xml(segments: int = DEFAULT_SEGMENTS, constants: dict[str, float] | None = None) -> str:
    """Returns the full srv02_flex MJCF (str) for a link of ``segments`` (>= 2) segments.

    ``constants`` defaults to :func:`flex_constants` of the checked-in model. The string
    includes ``common/srv02_*.xml``; see the module docstring for how to load it.
    """
    if not isinstance(segments, int) or segments < 2:
        raise ValueError(f"segments must be an int >= 2, got {segments!r}")
    c = dict(constants or flex_constants())
    rho, length, ei, tip_mass = c["flex_rho"], c["flex_length"], c["flex_ei"], c["flex_tip_mass"]
    zeta = c["flex_damping_ratio"]
    n = segments
    dl = length / n
    k = ei / dl
    lam1 = beam_lambdas(tip_mass / (rho * length), 1)[0]
    omega1 = lam1**2 * math.sqrt(ei / (rho * length**4))
    beta = 2 * zeta / omega1
    damping = beta * k
    h = timestep_for(n, c)
    # A thin aluminium strip: width 0.02 m (vertical) is only for the picture and for the
    # (irrelevant) inertia about the link's own axis; thickness for the picture only.
    width, thick = 0.02, 0.0016
    full_mass, half_mass = rho * dl, rho * dl / 2

    def inertia(mass: float, seg: float) -> str:
        # in-plane (z) rotary inertia of a slender rod about its centre; the other two
        # belong to the strip cross-section and play no part (only z rotations exist).
        izz = mass * seg**2 / 12
        iyy = mass * (seg**2 + width**2) / 12
        ixx = mass * (width**2 + thick**2) / 12
        return f"{_num(ixx)} {_num(iyy)} {_num(izz)}"

    lines: list[str] = []
    add = lines.append
    add('<mujoco model="srv02_flex">')
    add("  <!-- GENERATED by `python -m ilc_mj.plants.flex_chain` (ilc_mj/plants/flex_chain.py); edit the")
    add("       generator or the <custom> constants at the end, then regenerate.")
    add("       Quanser SRV02 (high gear, voltage driven; hub shared with srv02_rigid.xml via")
    add("       common/srv02_*.xml) carrying the FLEXGAGE flexible link with a tip mass,")
    add(f"       modelled as {n} hinged rigid segments in the horizontal plane (hinges at")
    add("       segment middles, a rigid half-segment clamped at the root). Constants: thesis")
    add("       Table 3.1 (rho, l, EI, m_t); derivations in models/README.md. -->")
    add('  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>')
    add("")
    add(
        f"  <!-- timestep = {CONTROL_PERIOD:g} s (control period) / {round(CONTROL_PERIOD / h)}:"
        " about 100 steps per period of"
    )
    add("       the 2nd bending mode; the stiff chain modes stay stable because implicitfast")
    add("       treats the stiffness-proportional hinge damping implicitly")
    add("       (ilc_mj.plants.flex_chain.timestep_for, models/README.md). -->")
    add(f'  <option timestep="{_num(h)}" integrator="implicitfast" gravity="0 0 -9.81"/>')
    add("")
    add("  <default>")
    add('    <include file="common/srv02_defaults.xml"/>')
    add(f"    <!-- k = EI/dl = {_num(ei)}/{_num(dl)} N m/rad; damping = beta*k with")
    add(
        f"         beta = 2*zeta_1/omega_1 = 2*{_num(zeta)}/{_num(omega1)} rad/s = {_num(beta)} s"
        " (zeta_1 = flex_damping_ratio). -->"
    )
    add('    <default class="flex_link">')
    add(
        f'      <joint type="hinge" axis="0 0 1" limited="false" stiffness="{_num(k)}"'
        f' damping="{_num(damping)}"/>'
    )
    add('      <geom contype="0" conaffinity="0" density="0" group="2" rgba="0.75 0.75 0.8 1"/>')
    add('      <site group="4" size="0.004" rgba="1 0.2 0.2 1"/>')
    add("    </default>")
    add("  </default>")
    add("")
    add("  <worldbody>")
    add('    <light name="top" pos="0 0 1.5" dir="0 0 -1"/>')
    add('    <include file="common/srv02_base.xml"/>')
    add('    <body name="hub" pos="0 0 0.1" childclass="srv02">')
    add('      <include file="common/srv02_hub.xml"/>')
    add("      <!-- FLEXGAGE clamp: inertia 2e-4 kg m^2 about the shaft (Quanser), centred on the")
    add("           shaft; its mass (0.1 kg) is an estimate with no effect (fixed axis). -->")
    add('      <body name="clamp" pos="0 0 0.012">')
    add('        <inertial pos="0 0 0" mass="0.1" diaginertia="1e-4 1e-4 2e-4"/>')
    add(
        '        <geom name="clamp" class="srv02_visual" type="box" size="0.02 0.02 0.012"'
        ' rgba="0.3 0.3 0.3 1"/>'
    )
    add(f"        <!-- rigid root half-segment [0, dl/2], dl = l/N = {_num(dl)} m; mass rho*dl/2 -->")
    add('        <body name="link_0" childclass="flex_link">')
    add(
        f'          <inertial pos="{_num(dl / 4)} 0 0" mass="{_num(half_mass)}"'
        f' diaginertia="{inertia(half_mass, dl / 2)}"/>'
    )
    add(
        f'          <geom name="link_0" type="box" pos="{_num(dl / 4)} 0 0"'
        f' size="{_num(dl / 4)} {_num(thick / 2)} {_num(width / 2)}"/>'
    )
    indent = "          "
    for i in range(1, n + 1):
        last = i == n
        seg = dl / 2 if last else dl
        mass = half_mass if last else full_mass
        parent_pos = dl / 2 if i == 1 else dl
        add(f'{indent}<body name="link_{i}" pos="{_num(parent_pos)} 0 0">')
        indent += "  "
        add(f'{indent}<joint name="flex_{i}"/>')
        add(
            f'{indent}<inertial pos="{_num(seg / 2)} 0 0" mass="{_num(mass)}"'
            f' diaginertia="{inertia(mass, seg)}"/>'
        )
        add(
            f'{indent}<geom name="link_{i}" type="box" pos="{_num(seg / 2)} 0 0"'
            f' size="{_num(seg / 2)} {_num(thick / 2)} {_num(width / 2)}"/>'
        )
    add(f"{indent}<!-- tip mass m_t (thesis Table 3.1) at x = l; point mass (rotary inertia of a")
    add(f"{indent}     0.01 m sphere, 2/5 m r^2, is negligible and only keeps the body valid) -->")
    add(f'{indent}<body name="tip_mass" pos="{_num(dl / 2)} 0 0">')
    add(
        f'{indent}  <inertial pos="0 0 0" mass="{_num(tip_mass)}"'
        f' diaginertia="{_num(0.4 * tip_mass * 1e-4)} {_num(0.4 * tip_mass * 1e-4)}'
        f' {_num(0.4 * tip_mass * 1e-4)}"/>'
    )
    add(f'{indent}  <geom name="tip_mass" type="sphere" size="0.01" rgba="0.8 0.3 0.2 1"/>')
    add(f'{indent}  <site name="tip"/>')
    add(f"{indent}</body>")
    for _ in range(n):
        indent = indent[:-2]
        add(f"{indent}</body>")
    add("        </body>")
    add("      </body>")
    add("    </body>")
    add("  </worldbody>")
    add("")
    add("  <actuator>")
    add('    <include file="common/srv02_actuator.xml"/>')
    add("  </actuator>")
    add("")
    add("  <sensor>")
    add('    <include file="common/srv02_sensor.xml"/>')
    add("    <!-- tip_deflection: position of site tip in the frame of body hub (3 values);")
    add("         component 1 (y) is the tip's lateral offset from the hub's rigid line (the")
    add("         hub x axis, along which the undeformed link lies) [m], the thesis' p. -->")
    add('    <framepos name="tip_deflection" objtype="site" objname="tip" reftype="body" refname="hub"/>')
    add("    <!-- tip_deflection_rate: time derivative of tip_deflection (velocity of tip")
    add("         relative to, and expressed in, the rotating hub frame) [m/s]; component 1. -->")
    add(
        '    <framelinvel name="tip_deflection_rate" objtype="site" objname="tip" reftype="body"'
        ' refname="hub"/>'
    )
    add("  </sensor>")
    add("")
    add("  <keyframe>")
    add(
        f'    <key name="home" qpos="{" ".join(["0"] * (n + 1))}"'
        f' qvel="{" ".join(["0"] * (n + 1))}" ctrl="0"/>'
    )
    add("  </keyframe>")
    add("")
    add("  <!-- Link constants, read by ilc_mj.plants.flex_chain (SI units):")
    add("       flex_rho [kg/m], flex_length [m], flex_ei [N m^2], flex_tip_mass [kg]:")
    add("         thesis Table 3.1;")
    add("       flex_damping_ratio [-]: first hub-locked mode, our choice (models/README.md);")
    add("       flex_segments: N of this file (information only). -->")
    add("  <custom>")
    for name in _CONSTANTS:
        add(f'    <numeric name="{name}" data="{_num(c[name])}"/>')
    add(f'    <numeric name="flex_segments" data="{n}"/>')
    add("  </custom>")
    add("</mujoco>")
    return "\n".join(lines) + "\n"


def flex_model_assets(directory: Path | None = None) -> dict[str, bytes]:
    """Returns the include files {"common/<name>": bytes} for ``from_xml_string``."""
    directory = directory or models_dir()
    return {f"common/{name}": (directory / "common" / name).read_bytes() for name in _COMMON_FILES}


def load_flex_model(segments: int = DEFAULT_SEGMENTS):
    """Returns a ``mujoco.MjModel`` of the flexible-link SRV02 with ``segments`` segments."""
    import mujoco  # local import: generating the XML needs no MuJoCo

    return mujoco.MjModel.from_xml_string(flex_model_xml(segments), flex_model_assets())


def main(argv: list[str] | None = None) -> int:
    """Regenerates models/srv02_flex.xml (``python -m ilc_mj.plants.flex_chain [N]``)."""
    argv = sys.argv[1:] if argv is None else argv
    segments = int(argv[0]) if argv else DEFAULT_SEGMENTS
    path = models_dir() / "srv02_flex.xml"
    path.write_text(flex_model_xml(segments, flex_constants(path)))
    print(f"wrote {path} (N = {segments})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
