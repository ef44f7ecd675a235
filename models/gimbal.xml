<mujoco model="gimbal">
  <!-- Quanser QDrone on a fixed, passive 2-DOF gimbal (thesis 4.4.1): an outer ring turns
       on a vertical hinge (yaw), the drone turns in the ring about its own x axis (roll).
       No actuators of its own: only the four rotors act. The drone (mass, inertia, rotors,
       IMU) is the one of qdrone.xml, through common/qdrone_*.xml. Ring mass and inertia and
       the bearing damping and friction are our estimates (models/README.md). -->
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>

  <!-- timestep 2 ms, as qdrone.xml (an exact divisor of the 10 ms control period). -->
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81"/>

  <default>
    <include file="common/qdrone_defaults.xml"/>
    <default class="gimbal">
      <joint type="hinge" limited="false"/>
      <geom contype="0" conaffinity="0" density="0" group="2" rgba="0.55 0.57 0.6 1"/>
    </default>
  </default>

  <worldbody>
    <light name="top" pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.05" contype="0" conaffinity="0"
          rgba="0.6 0.6 0.6 1"/>
    <!-- fixed stand (visual): a mast from the floor to the yaw bearing below the ring -->
    <geom name="stand" class="gimbal" type="cylinder" fromto="0 0 0 0 0 0.7" size="0.015"/>
    <!-- The rotation centre (drone centre of mass) 1 m above the floor (visual choice). -->
    <body name="yaw_ring" pos="0 0 1" childclass="gimbal">
      <!-- yaw bearing: viscous damping 2e-3 N m s/rad and dry friction 2e-3 N m (estimates:
           a few percent of the 0.025 N m a 0.5 N yaw thrust pattern gives) -->
      <joint name="yaw" axis="0 0 1" damping="2e-3" frictionloss="2e-3"/>
      <!-- horizontal ring, radius 0.25 m (clears the 0.2 m rotor tips while the drone rolls),
           mass 0.4 kg (estimate: aluminium tube ~0.25 kg/m over 1.57 m); thin hoop inertia
           m*R^2 = 0.025 about z, m*R^2/2 = 0.0125 about x and y. -->
      <inertial pos="0 0 0" mass="0.4" diaginertia="0.0125 0.0125 0.025"/>
      <geom name="yaw_ring" type="cylinder" size="0.25 0.006" rgba="0.55 0.57 0.6 0.35"/>
      <geom name="yaw_fork" type="capsule" fromto="0 0 -0.3 0 0 -0.25" size="0.012"/>
      <geom name="yaw_spoke" type="capsule" fromto="-0.25 0 -0.25 0.25 0 -0.25" size="0.008"/>
      <geom name="roll_post_front" type="capsule" fromto="0.25 0 -0.25 0.25 0 0" size="0.008"/>
      <geom name="roll_post_back" type="capsule" fromto="-0.25 0 -0.25 -0.25 0 0" size="0.008"/>
      <!-- the drone's centre of mass (body origin) lies on the roll axis -->
      <body name="qdrone" childclass="qdrone">
        <!-- roll bearings: damping 1e-3 N m s/rad, dry friction 1e-3 N m (estimates) -->
        <joint name="roll" class="gimbal" axis="1 0 0" damping="1e-3" frictionloss="1e-3"/>
        <include file="common/qdrone_body.xml"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <include file="common/qdrone_actuator.xml"/>
  </actuator>

  <sensor>
    <jointpos name="roll_angle" joint="roll"/>
    <jointvel name="roll_velocity" joint="roll"/>
    <jointpos name="yaw_angle" joint="yaw"/>
    <jointvel name="yaw_velocity" joint="yaw"/>
    <include file="common/qdrone_sensor.xml"/>
  </sensor>

  <keyframe>
    <!-- level, rotors at the free-flight hover thrust m*g/4 = 2.7492525 N (thrust lag
         settled): the four reaction torques cancel, so this too is an equilibrium. -->
    <key name="hover" qpos="0 0" qvel="0 0"
         act="2.7492525 2.7492525 2.7492525 2.7492525"
         ctrl="2.7492525 2.7492525 2.7492525 2.7492525"/>
  </keyframe>
</mujoco>
