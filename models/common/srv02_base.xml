<mujoco>
  <!-- SRV02 housing, fixed to the world. Visual only (approximate outline of the
       unit; its size plays no part in the dynamics). Included inside <worldbody>. -->
  <geom name="srv02_housing" class="srv02_visual" type="box" pos="0 0 0.045"
        size="0.05 0.045 0.045" rgba="0.15 0.15 0.17 1"/>
</mujoco>
