<mujoco>
  <!-- QDrone rotors, included inside <actuator>. ctrl = commanded thrust [N], act = thrust
       after the 40 ms first-order lag (class qdrone). Force along the rotor site's +z.
       gear[5] = reaction yaw moment per newton of thrust, +-0.01234 m (Quanser). A rotor
       spinning CW seen from above drags the air CW, so the air and, through the motor, the
       airframe receive a CCW (+z) reaction torque: CW rotors have +0.01234, CCW rotors
       -0.01234. tests/test_models.py checks this sign. -->
  <general name="rotor_1" class="qdrone" site="rotor_1" gear="0 0 1 0 0 0.01234"/>   <!-- CW -->
  <general name="rotor_2" class="qdrone" site="rotor_2" gear="0 0 1 0 0 -0.01234"/>  <!-- CCW -->
  <general name="rotor_3" class="qdrone" site="rotor_3" gear="0 0 1 0 0 -0.01234"/>  <!-- CCW -->
  <general name="rotor_4" class="qdrone" site="rotor_4" gear="0 0 1 0 0 0.01234"/>   <!-- CW -->
</mujoco>
