<mujoco model="srv02_flex">
  <!-- Quanser SRV02 (high gear, voltage driven; hub shared with srv02_rigid.xml via
       common/srv02_*.xml) carrying the FLEXGAGE flexible link with a tip mass, in the
       horizontal plane. This file is the plant without the link's chain:
       ilc_mj.plants.flex_chain.add_link adds, under body "clamp", the N hinged segments
       link_0 ... link_N (joints flex_1 ... flex_N, hinges at segment middles, a rigid
       half-segment at the root), body "tip_mass" with site "tip", and sets the timestep,
       all from the link constants in <custom> below and N (task key [model] segments).
       Build the plant with ilc_mj.plants.srv02_flex.build_model(); on its own this file
       does not compile (the sensors below name site "tip"). Derivations: models/README.md. -->
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>

  <!-- No timestep here: it follows from N and the link constants
       (ilc_mj.plants.flex_chain.timestep_for, models/README.md): 0.5 ms = 2 ms / 4 for every
       N up to 40, about 100 steps per period of the 2nd bending mode; the stiff chain modes
       stay stable because implicitfast treats the stiffness-proportional hinge damping
       implicitly. gravity set explicitly (no effect: vertical axis). -->
  <option integrator="implicitfast" gravity="0 0 -9.81"/>

  <default>
    <include file="common/srv02_defaults.xml"/>
    <!-- The link's segments. Hinge stiffness k = EI/dl and damping beta*k depend on N
         (dl = l/N) and are set on each joint by the builder. -->
    <default class="flex_link">
      <joint type="hinge" axis="0 0 1" limited="false"/>
      <geom contype="0" conaffinity="0" density="0" group="2" rgba="0.75 0.75 0.8 1"/>
      <site group="4" size="0.004" rgba="1 0.2 0.2 1"/>
    </default>
  </default>

  <worldbody>
    <light name="top" pos="0 0 1.5" dir="0 0 -1"/>
    <include file="common/srv02_base.xml"/>
    <!-- load shaft 0.1 m above the table (visual placement only) -->
    <body name="hub" pos="0 0 0.1" childclass="srv02">
      <include file="common/srv02_hub.xml"/>
      <!-- FLEXGAGE clamp: inertia 2e-4 kg m^2 about the shaft (Quanser), centred on the
           shaft; its mass (0.1 kg) is an estimate with no effect (fixed axis). The link
           (link_0 ... tip_mass) is added here by ilc_mj.plants.flex_chain.add_link. -->
      <body name="clamp" pos="0 0 0.012">
        <inertial pos="0 0 0" mass="0.1" diaginertia="1e-4 1e-4 2e-4"/>
        <geom name="clamp" class="srv02_visual" type="box" size="0.02 0.02 0.012" rgba="0.3 0.3 0.3 1"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <include file="common/srv02_actuator.xml"/>
  </actuator>

  <sensor>
    <include file="common/srv02_sensor.xml"/>
    <!-- tip_deflection: position of site tip in the frame of body hub (3 values);
         component 1 (y) is the tip's lateral offset from the hub's rigid line (the
         hub x axis, along which the undeformed link lies) [m], the thesis' p. -->
    <framepos name="tip_deflection" objtype="site" objname="tip" reftype="body" refname="hub"/>
    <!-- tip_deflection_rate: time derivative of tip_deflection (velocity of tip
         relative to, and expressed in, the rotating hub frame) [m/s]; component 1. -->
    <framelinvel name="tip_deflection_rate" objtype="site" objname="tip" reftype="body" refname="hub"/>
  </sensor>

  <keyframe>
    <!-- at rest with the link straight (qpos, qvel: zeros for every N) -->
    <key name="home" ctrl="0"/>
  </keyframe>

  <!-- Link constants, read by ilc_mj.plants.flex_chain (SI units):
       flex_rho [kg/m], flex_length [m], flex_ei [N m^2], flex_tip_mass [kg]:
         thesis Table 3.1;
       flex_damping_ratio [-]: first hub-locked bending mode, our choice (models/README.md).
       The builder appends numeric flex_segments = N to the compiled model. -->
  <custom>
    <numeric name="flex_rho" data="0.1354"/>
    <numeric name="flex_length" data="0.435"/>
    <numeric name="flex_ei" data="0.181"/>
    <numeric name="flex_tip_mass" data="0.0324"/>
    <numeric name="flex_damping_ratio" data="0.01"/>
  </custom>
</mujoco>
