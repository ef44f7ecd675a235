<mujoco>
  <!-- SRV02 voltage drive, included inside <actuator>. Control = motor voltage Vm [V].
       Torque at the load shaft (motor inductance neglected, Quanser model):
         tau = Am * Vm - Bemf * omega
         Am   = eta_g*eta_m*kt*Kg/Rm       = 0.90*0.69*7.68e-3*70/2.6       = 0.128404 N m/V
         Bemf = eta_g*eta_m*kt*km*Kg^2/Rm  = 0.90*0.69*7.68e-3^2*70^2/2.6  = 0.0690299 N m s/rad
       (Constants: Quanser SRV02 user manual, high gear; see models/README.md.)
       biastype="affine" is required: with the default biastype="none" the velocity term
       biasprm[2] is silently ignored.
       ctrlrange: the Quanser amplifier's +-10 V command range. -->
  <general name="servo_voltage" class="srv02" joint="servo" gaintype="fixed"
           gainprm="0.128404" biastype="affine" biasprm="0 0 -0.0690299" ctrlrange="-10 10"/>
</mujoco>
