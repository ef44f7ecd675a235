<mujoco>
  <!-- QDrone IMU, included inside <sensor>. All in the imu site frame (= body frame).
       imu_gyro [rad/s] body angular velocity; imu_accelerometer [m/s^2] specific force
       (reads +9.81 on z at rest or in hover); imu_orientation: quaternion (w x y z) of the
       imu frame in the world frame. Noise, if wanted, belongs to the task. -->
  <gyro name="imu_gyro" site="imu"/>
  <accelerometer name="imu_accelerometer" site="imu"/>
  <framequat name="imu_orientation" objtype="site" objname="imu"/>
</mujoco>
