<mujoco>
  <!-- Quanser QDrone (first generation), the contents of body "qdrone" (body frame:
       x forward, y left, z up, origin at the centre of mass). Included inside
       <body name="qdrone" childclass="qdrone"> by qdrone.xml (free joint) and gimbal.xml
       (roll hinge). Sources: Quanser QDrone (first generation) parametrisation
       documents; each value with its source in models/README.md.
       mass 1.121 kg with battery; Ixx, Iyy, Izz = 1.0e-2, 8.2e-3, 1.48e-2 kg m^2 (the
       thesis' Iz = 0.002 is not used). Inertia is explicit; every geom is massless. -->
  <inertial pos="0 0 0" mass="1.121" diaginertia="1.0e-2 8.2e-3 1.48e-2"/>
  <!-- Visual outline only (approximate): centre frame, four arms, four 5-inch rotor discs
       (radius 0.0635 m). Rotor discs: orange = CCW seen from above, blue = CW. -->
  <geom name="frame" class="qdrone_visual" type="box" size="0.06 0.045 0.025"/>
  <geom name="arm_1" class="qdrone_visual" type="capsule" size="0.006"
        fromto="0 0 0.02 -0.0879 -0.1068 0.02"/>
  <geom name="arm_2" class="qdrone_visual" type="capsule" size="0.006"
        fromto="0 0 0.02 0.0879 -0.1068 0.02"/>
  <geom name="arm_3" class="qdrone_visual" type="capsule" size="0.006"
        fromto="0 0 0.02 -0.0879 0.1068 0.02"/>
  <geom name="arm_4" class="qdrone_visual" type="capsule" size="0.006"
        fromto="0 0 0.02 0.0879 0.1068 0.02"/>
  <geom name="prop_1" class="qdrone_visual" type="cylinder" size="0.0635 0.002"
        pos="-0.0879 -0.1068 0.03" rgba="0.2 0.4 0.9 0.5"/>
  <geom name="prop_2" class="qdrone_visual" type="cylinder" size="0.0635 0.002"
        pos="0.0879 -0.1068 0.03" rgba="0.95 0.55 0.1 0.5"/>
  <geom name="prop_3" class="qdrone_visual" type="cylinder" size="0.0635 0.002"
        pos="-0.0879 0.1068 0.03" rgba="0.95 0.55 0.1 0.5"/>
  <geom name="prop_4" class="qdrone_visual" type="cylinder" size="0.0635 0.002"
        pos="0.0879 0.1068 0.03" rgba="0.2 0.4 0.9 0.5"/>
  <!-- Rotor sites at x = +-0.0879 m, y = +-0.1068 m (Quanser), 0.03 m above the centre of
       mass (visual estimate; the height does not change the moment of a thrust along z).
       Numbering (Quad-X as in Betaflight/MultiWii; the Quanser diagram was not available,
       see models/README.md): 1 back-right, 2 front-right, 3 back-left, 4 front-left. -->
  <site name="rotor_1" pos="-0.0879 -0.1068 0.03"/>  <!-- back-right, spins CW -->
  <site name="rotor_2" pos="0.0879 -0.1068 0.03"/>   <!-- front-right, spins CCW -->
  <site name="rotor_3" pos="-0.0879 0.1068 0.03"/>   <!-- back-left, spins CCW -->
  <site name="rotor_4" pos="0.0879 0.1068 0.03"/>    <!-- front-left, spins CW -->
  <!-- IMU at the centre of mass, axes aligned with the body frame. -->
  <site name="imu" pos="0 0 0"/>
</mujoco>
