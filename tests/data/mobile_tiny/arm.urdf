<?xml version="1.0"?>
<robot name="tiny_arm">
  <link name="arm_base">
    <collision><origin xyz="0 0 0.05"/><geometry><box size="0.15 0.15 0.1"/></geometry></collision>
  </link>
  <link name="mast">
    <collision><origin xyz="0 0 0.35"/><geometry><box size="0.1 0.1 0.5"/></geometry></collision>
  </link>
  <joint name="turn" type="revolute">
    <parent link="arm_base"/><child link="mast"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" effort="10" velocity="1"/>
  </joint>
</robot>
