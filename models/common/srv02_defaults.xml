<mujoco>
  <!-- Quanser SRV02 default classes, shared by srv02_rigid.xml and srv02_flex.xml.
       Included inside <default>. Nothing collides: the plants move in a horizontal
       plane and never touch anything. -->
  <default class="srv02">
    <joint type="hinge" axis="0 0 1" limited="false"/>
    <geom contype="0" conaffinity="0" density="0"/>
    <site group="4" size="0.004" rgba="1 0.2 0.2 1"/>
    <general ctrllimited="true"/>
    <default class="srv02_visual">
      <geom group="2"/>
    </default>
  </default>
</mujoco>
