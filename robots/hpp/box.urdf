<?xml version="1.0"?>
<!-- The 5 cm box of HPP's pick-and-place problem (hpp_tutorial's box.urdf: one link, a
     0.05 m cube centred on its frame). Written by the project from the problem definition. -->
<robot name="box">
  <link name="base_link">
    <inertial><mass value="0.1"/><inertia ixx="4.2e-5" ixy="0" ixz="0" iyy="4.2e-5" iyz="0" izz="4.2e-5"/></inertial>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.05 0.05 0.05"/></geometry></collision>
  </link>
</robot>
