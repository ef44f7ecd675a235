<mujoco model="qdrone">
  <!-- Quanser QDrone (first generation) in free flight. Body, rotors and IMU are shared
       with gimbal.xml through common/qdrone_*.xml. Every number is sourced here, in
       common/*.xml or in models/README.md. -->
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>

  <!-- timestep 2 ms: 1/20 of the 40 ms motor lag, far below the attitude time scales, and
       an exact divisor of the 10 ms (100 Hz) control period. gravity 9.81 explicitly, so
       that the hover keyframe (ctrl = m*g/4) is an exact equilibrium. -->
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81"/>

  <default>
    <include file="common/qdrone_defaults.xml"/>
  </default>

  <worldbody>
    <light name="top" pos="0 0 4" dir="0 0 -1" directional="true"/>
    <!-- visual floor only: no contact (contype 0), the drone can fall through it -->
    <geom name="floor" type="plane" size="3 3 0.05" contype="0" conaffinity="0"
          rgba="0.6 0.6 0.6 1"/>
    <body name="qdrone" pos="0 0 1" childclass="qdrone">
      <freejoint name="root"/>
      <include file="common/qdrone_body.xml"/>
    </body>
  </worldbody>

  <actuator>
    <include file="common/qdrone_actuator.xml"/>
  </actuator>

  <sensor>
    <include file="common/qdrone_sensor.xml"/>
    <!-- position [m] and linear velocity [m/s] of the centre of mass in the world frame -->
    <framepos name="qdrone_position" objtype="site" objname="imu"/>
    <framelinvel name="qdrone_velocity" objtype="site" objname="imu"/>
  </sensor>

  <keyframe>
    <!-- hover at z = 1 m: each rotor m*g/4 = 1.121*9.81/4 = 2.7492525 N, thrust lag settled
         (act = ctrl), so qacc = 0 exactly. -->
    <key name="hover" qpos="0 0 1 1 0 0 0" qvel="0 0 0 0 0 0"
         act="2.7492525 2.7492525 2.7492525 2.7492525"
         ctrl="2.7492525 2.7492525 2.7492525 2.7492525"/>
  </keyframe>
</mujoco>
