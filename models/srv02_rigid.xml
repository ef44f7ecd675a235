<mujoco model="srv02_rigid">
  <!-- Quanser SRV02 rotary servo, high gear (Kg = 14*5 = 70), voltage driven, carrying the
       rigid bar load. Rotation in the horizontal plane about the vertical load shaft, so
       gravity does no work. Every number is sourced here, in common/*.xml or in
       models/README.md. -->
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>

  <!-- timestep 1 ms: 1/27 of the mechanical time constant (27.2 ms) and an exact divisor
       of the 2 ms control period. gravity set explicitly (no effect: vertical axis). -->
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>

  <default>
    <include file="common/srv02_defaults.xml"/>
  </default>

  <worldbody>
    <light name="top" pos="0 0 1.5" dir="0 0 -1"/>
    <include file="common/srv02_base.xml"/>
    <!-- load shaft 0.1 m above the table (visual placement only) -->
    <body name="hub" pos="0 0 0.1" childclass="srv02">
      <include file="common/srv02_hub.xml"/>
      <!-- Quanser rigid bar load: m = 0.038 kg, L = 0.1525 m, J = 1.993e-4 kg m^2 about the
           shaft. A uniform bar with J = m*L^2/12 + m*d^2 puts its centre of mass at
           d = sqrt(J/m - L^2/12) = 0.0575 m from the shaft, so the bar runs from
           x = -0.01875 to x = 0.13375 m. izz about the CoM = J - m*d^2 = 7.36625e-5, which
           makes the inertia about the shaft exactly 1.993e-4. ixx (about the bar's own
           axis) is tiny and irrelevant: the only rotation is about z. -->
      <body name="bar" pos="0 0 0.012">
        <inertial pos="0.0575 0 0" mass="0.038" diaginertia="1e-7 7.36625e-5 7.36625e-5"/>
        <geom name="bar" class="srv02_visual" type="box" pos="0.0575 0 0"
              size="0.07625 0.0064 0.0032" rgba="0.2 0.4 0.8 1"/>
        <site name="tip" pos="0.13375 0 0"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <include file="common/srv02_actuator.xml"/>
  </actuator>

  <sensor>
    <include file="common/srv02_sensor.xml"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="0" qvel="0" ctrl="0"/>
  </keyframe>
</mujoco>
