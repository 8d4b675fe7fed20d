<?xml version="1.0"?>
<!--
  UR5 + simple parallel gripper for the Strata manipulation engine.
  Kinematic parameters (joint origins, axes, limits, link masses) are the published values of the
  ROS-Industrial ur_description ur5 URDF (ur5.urdf.xacro, DH: d1=0.089159, a2=-0.425, a3=-0.39225,
  d4=0.10915, d5=0.09465, d6=0.0823; shoulder_offset=0.13585, elbow_offset=0.1197).
  Collision primitives, inertia tensors and the gripper were written by the Strata project
  (boxes/cylinders only, no meshes). Inertia tensors are those of the collision primitives with
  uniform density scaled to the published link mass.
  Generated and checked with a small numpy FK/collision script; see robots/ur5_gripper.srdf.
-->
<robot name="ur5">
  <material name="grey"><color rgba="0.7 0.7 0.7 1"/></material>
  <material name="dark"><color rgba="0.25 0.25 0.25 1"/></material>
  <material name="blue"><color rgba="0.2 0.4 0.8 1"/></material>
  <material name="orange"><color rgba="1.0 0.5 0.1 1"/></material>

  <!-- base: mounting flange, z in [0, 0.025] (the pan housing above it belongs to shoulder_link) -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.0125" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.00583333" ixy="0" ixz="0" iyy="0.00583333" iyz="0" izz="0.01125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.025"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.025"/></geometry>
    </collision>
  </link>

  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.089159" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="150" velocity="3.15"/>
  </joint>

  <link name="shoulder_link">
    <inertial>
      <origin xyz="0 0.01393704156 0.000315403423" rpy="0 0 0"/>
      <mass value="3.7"/>
      <inertia ixx="0.00844372" ixy="0" ixz="0" iyy="0.00779628" iyz="1.62644e-05" izz="0.00730744"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0005" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.129"/></geometry>
      <material name="blue"/>
    </visual>
    <visual>
      <origin xyz="0 0.03775 0" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.06" length="0.0755"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0005" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.129"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.03775 0" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.06" length="0.0755"/></geometry>
    </collision>
  </link>

  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0.13585 0" rpy="0 1.570796327 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="150" velocity="3.15"/>
  </joint>

  <link name="upper_arm_link">
    <inertial>
      <origin xyz="0 0 0.2125" rpy="0 0 0"/>
      <mass value="8.393"/>
      <inertia ixx="0.228708" ixy="0" ixz="0" iyy="0.227799" iyz="0" izz="0.0160161"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.2125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.425"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.425" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.2125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.425"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.425" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
    </collision>
  </link>

  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="0 -0.1197 0.425" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="150" velocity="3.15"/>
  </joint>

  <link name="forearm_link">
    <inertial>
      <origin xyz="0 0.001228681766 0.1532677956" rpy="0 0 0"/>
      <mass value="2.275"/>
      <inertia ixx="0.0474936" ixy="0" ixz="0" iyy="0.0473798" iyz="0.000428422" izz="0.00323066"/>
    </inertial>
    <visual>
      <origin xyz="0 0.0045 0" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.06" length="0.109"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.1725" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.345"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.39225" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.045" length="0.09"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0.0045 0" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.06" length="0.109"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.1725" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.345"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.39225" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.045" length="0.09"/></geometry>
    </collision>
  </link>

  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="0 0 0.39225" rpy="0 1.570796327 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="28" velocity="3.15"/>
  </joint>

  <!-- wrist-2 housing (axis z) centred on the wrist_2 joint -->
  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0 0.093 0" rpy="0 0 0"/>
      <mass value="1.219"/>
      <inertia ixx="0.00143994" ixy="0" ixz="0" iyy="0.00143994" iyz="0" izz="0.00123424"/>
    </inertial>
    <visual>
      <origin xyz="0 0.093 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.09"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0.093 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.09"/></geometry>
    </collision>
  </link>

  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0.093 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="28" velocity="3.15"/>
  </joint>

  <!-- wrist-3 housing (axis y), y in [-0.045, 0.055] -->
  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0 0.005 0.09465" rpy="0 0 0"/>
      <mass value="1.219"/>
      <inertia ixx="0.00163295" ixy="0" ixz="0" iyy="0.00123424" iyz="0" izz="0.00163295"/>
    </inertial>
    <visual>
      <origin xyz="0 0.005 0.09465" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0.005 0.09465" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
    </collision>
  </link>

  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.09465" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="28" velocity="3.15"/>
  </joint>

  <!-- tool flange, y in [0.056, 0.0823] -->
  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0 0.06915 0" rpy="0 0 0"/>
      <mass value="0.1879"/>
      <inertia ixx="7.68893e-05" ixy="0" ixz="0" iyy="0.000132117" iyz="0" izz="7.68893e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0.06915 0" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.0263"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0.06915 0" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.0263"/></geometry>
    </collision>
  </link>

  <joint name="ee_fixed_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="ee_link"/>
    <origin xyz="0 0.0823 0" rpy="0 0 1.570796327"/>
  </joint>

  <!-- flange frame of ur_description (no geometry) -->
  <link name="ee_link"/>

  <joint name="gripper_mount_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="gripper_base_link"/>
    <origin xyz="0 0.0823 0" rpy="0 0 0"/>
  </joint>

  <!-- gripper body 0.08 x 0.04 x 0.06, y in [0, 0.04] (wrist_3 y 0.0823..0.1223) -->
  <link name="gripper_base_link">
    <inertial>
      <origin xyz="0 0.02 0" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="0.000195" ixy="0" ixz="0" iyy="0.000375" iyz="0" izz="0.0003"/>
    </inertial>
    <visual>
      <origin xyz="0 0.02 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.04 0.06"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0.02 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.04 0.06"/></geometry>
    </collision>
  </link>

  <!-- Fingers are fixed, open for a 5 cm box (inner faces at x = ±0.0305): the arm has
       exactly the six joints of HPP's ur5_gripper, so configurations match its benchmark. -->
  <joint name="gripper_finger_left_joint" type="fixed">
    <parent link="gripper_base_link"/>
    <child link="gripper_finger_left"/>
    <origin xyz="0.03 0 0" rpy="0 0 0"/>
  </joint>

  <!-- finger 0.01 (closing axis x) x 0.02 (approach y) x 0.05; tip at wrist_3 y = 0.1373 -->
  <link name="gripper_finger_left">
    <inertial>
      <origin xyz="0.0055 0.045 0" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="7.25e-06" ixy="0" ixz="0" iyy="6.5e-06" iyz="0" izz="1.25e-06"/>
    </inertial>
    <visual>
      <origin xyz="0.0055 0.045 0" rpy="0 0 0"/>
      <geometry><box size="0.01 0.02 0.05"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0.0055 0.045 0" rpy="0 0 0"/>
      <geometry><box size="0.01 0.02 0.05"/></geometry>
    </collision>
  </link>

  <joint name="gripper_finger_right_joint" type="fixed">
    <parent link="gripper_base_link"/>
    <child link="gripper_finger_right"/>
    <origin xyz="-0.03 0 0" rpy="0 0 0"/>
  </joint>

  <link name="gripper_finger_right">
    <inertial>
      <origin xyz="-0.0055 0.045 0" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="7.25e-06" ixy="0" ixz="0" iyy="6.5e-06" iyz="0" izz="1.25e-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.0055 0.045 0" rpy="0 0 0"/>
      <geometry><box size="0.01 0.02 0.05"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="-0.0055 0.045 0" rpy="0 0 0"/>
      <geometry><box size="0.01 0.02 0.05"/></geometry>
    </collision>
  </link>

  <!-- rotation [[0,1,0],[1,0,0],[0,0,-1]]: x = approach (+y of wrist_3), y = closing axis -->
  <joint name="gripper_frame_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="gripper_frame"/>
    <origin xyz="0 0.1373 0" rpy="3.141592654 0 1.570796327"/>
  </joint>

  <!-- grasp / tool frame (HPP gripper handle frame), no geometry -->
  <link name="gripper_frame"/>

</robot>
