<mujoco>
  <!-- SRV02 load shaft (high-gear configuration), the contents of body "hub".
       Included inside <body name="hub" childclass="srv02">; the model that includes it
       attaches its own load (rigid bar or flexible link) as a welded child body.
       Sources: Quanser SRV02 user manual / config_srv02.m; see models/README.md.

       armature = eta_g * Kg^2 * (Jm + Jtach)
                = 0.90 * 70^2 * (3.90e-7 + 7.06e-8) = 2.031246e-3 kg m^2
                  (motor rotor + tachometer reflected to the load shaft)
       damping  = Beq = 0.015 N m s/rad (viscous friction at the load shaft)
       The back-EMF damping is not here: it is the affine velocity bias of actuator
       servo_voltage (common/srv02_actuator.xml). -->
  <joint name="servo" armature="2.031246e-3" damping="0.015"/>
  <!-- Gear-train inertia at the load shaft, Jgears = 5.28e-5 kg m^2 (Quanser), so that
       armature + Jgears = Jeq = 2.084e-3 kg m^2 (no load, with tach). The mass is a
       placeholder (0.05 kg, an estimate): the hub only spins about a fixed axis through
       its own centre of mass, so its mass and transverse inertia have no effect. -->
  <inertial pos="0 0 0" mass="0.05" diaginertia="5.28e-5 5.28e-5 5.28e-5"/>
  <geom name="hub_shaft" class="srv02_visual" type="cylinder" pos="0 0 -0.005"
        size="0.004 0.01" rgba="0.7 0.7 0.7 1"/>
  <geom name="hub_collar" class="srv02_visual" type="cylinder" pos="0 0 0.004"
        size="0.012 0.004" rgba="0.3 0.3 0.3 1"/>
</mujoco>
