<?xml version="1.0"?>
<robot name="table">
  <link name="top">
    <collision>
      <origin xyz="0.45 0 -0.02" rpy="0 0 0"/>
      <geometry><box size="0.6 1.0 0.04"/></geometry>
    </collision>
  </link>
  <joint name="wall_joint" type="fixed">
    <parent link="top"/><child link="wall"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="wall">
    <collision>
      <origin xyz="0.45 0 0.1" rpy="0 0 0"/>
      <geometry><box size="0.2 0.04 0.2"/></geometry>
    </collision>
  </link>
</robot>
