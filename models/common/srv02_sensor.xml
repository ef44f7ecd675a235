<mujoco>
  <!-- SRV02 hub sensors, included inside <sensor>. The real encoder has 4096 counts/rev;
       quantisation, if wanted, belongs to the task, not to the model. -->
  <jointpos name="servo_angle" joint="servo"/>
  <jointvel name="servo_velocity" joint="servo"/>
</mujoco>
