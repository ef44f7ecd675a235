<mujoco>
  <!-- Quanser QDrone default classes, shared by qdrone.xml and gimbal.xml. Included inside
       <default>. No collisions anywhere: the benchmark flies in free space. -->
  <default class="qdrone">
    <geom contype="0" conaffinity="0" density="0"/>
    <site group="4" size="0.005" rgba="1 0.2 0.2 1"/>
    <!-- rotor thrust [N]: first-order lag, tau = 40 ms (Quanser motor time constant),
         ctrl and act in N; 0 ... 5.5 N is the dynamometer ceiling per rotor. -->
    <general dyntype="filterexact" dynprm="0.04" gaintype="fixed" gainprm="1"
             biastype="none" ctrllimited="true" ctrlrange="0 5.5"/>
    <default class="qdrone_visual">
      <geom group="2" rgba="0.2 0.2 0.22 1"/>
    </default>
  </default>
</mujoco>
