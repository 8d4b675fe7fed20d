<?xml version="1.0"?>
<!--
  "tiago_like": a TIAGo-like mobile manipulator for the Strata manipulation engine.
  This is a FIXED-BASE description rooted at base_footprint; the engine adds the planar base joint.
  Arm kinematics (arm_1..arm_7 joint origins, axes, position limits, velocity limits, wrist efforts)
  follow PAL Robotics' published tiago_description (as mirrored in MuJoCo Menagerie pal_tiago), with
  the body quaternions there written as URDF rpy (arm_1..4 efforts 43/43/26/26 N.m are approximate). The base (cylinder r=0.27, h=0.3), the torso origin
  (-0.062, 0, 0.8) from base_link, the parallel gripper, gripper_grasping_frame, drill_tip/tool_link,
  all collision primitives and all inertia tensors (uniform-density primitives scaled to plausible
  masses) were written by the Strata project. There is no head and no wheels (not needed for
  manipulation planning); there are no meshes.
  Frames: arm_tool_link, gripper_base_link, gripper_grasping_frame, drill_tip and tool_link all have
  x = approach direction, y = finger closing axis.
-->
<robot name="tiago_like">
  <material name="grey"><color rgba="0.7 0.7 0.7 1"/></material>
  <material name="dark"><color rgba="0.25 0.25 0.25 1"/></material>
  <material name="orange"><color rgba="1.0 0.5 0.1 1"/></material>

  <!-- ground projection of the base centre (no geometry) -->
  <link name="base_footprint"/>

  <joint name="base_footprint_joint" type="fixed">
    <parent link="base_footprint"/>
    <child link="base_link"/>
    <origin xyz="0 0 0.15" rpy="0 0 0"/>
  </joint>

  <!-- mobile base cylinder (world z 0..0.3) + fixed outer torso column (world z 0.2935..0.8435) -->
  <link name="base_link">
    <inertial>
      <origin xyz="-0.01387014715 0 0.09362349324" rpy="0 0 0"/>
      <mass value="28"/>
      <inertia ixx="1.58959" ixy="0" ixz="0.12617" iyy="1.60432" iyz="0" izz="0.848764"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.27" length="0.3"/></geometry>
      <material name="dark"/>
    </visual>
    <visual>
      <origin xyz="-0.062 0 0.4185" rpy="0 0 0"/>
      <geometry><box size="0.18 0.2 0.55"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.27" length="0.3"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.062 0 0.4185" rpy="0 0 0"/>
      <geometry><box size="0.18 0.2 0.55"/></geometry>
    </collision>
  </link>

  <joint name="torso_lift_joint" type="prismatic">
    <parent link="base_link"/>
    <child link="torso_lift_link"/>
    <origin xyz="-0.062 0 0.8" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="0.35" effort="2000" velocity="0.07"/>
  </joint>

  <!-- inner (telescoping) torso column z in [-0.45, 0] + shoulder bracket holding arm_1_joint -->
  <link name="torso_lift_link">
    <inertial>
      <origin xyz="0.01510240689 0.001536577131 -0.2118293389" rpy="0 0 0"/>
      <mass value="7"/>
      <inertia ixx="0.133159" ixy="-0.00131759" ixz="-0.0112937" iyy="0.14252" iyz="-0.00114906" izz="0.044623"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.225" rpy="0 0 0"/>
      <geometry><box size="0.16 0.18 0.45"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0.1175 0.014 -0.105" rpy="0 0 0"/>
      <geometry><box size="0.075 0.11 0.09"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0.15505 0.014 -0.105" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.09"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.225" rpy="0 0 0"/>
      <geometry><box size="0.16 0.18 0.45"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.1175 0.014 -0.105" rpy="0 0 0"/>
      <geometry><box size="0.075 0.11 0.09"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.15505 0.014 -0.105" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.09"/></geometry>
    </collision>
  </link>

  <joint name="arm_1_joint" type="revolute">
    <parent link="torso_lift_link"/>
    <child link="arm_1_link"/>
    <origin xyz="0.15505 0.014 -0.151" rpy="0 0 -1.5707963267948966"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="2.74889" effort="43" velocity="1.95"/>
  </joint>

  <!-- shoulder yaw link: joint housing + horizontal bracket toward arm_2_joint -->
  <link name="arm_1_link">
    <inertial>
      <origin xyz="0.01730970892 0.002769553427 -0.03369203881" rpy="0 0 0"/>
      <mass value="1.56343"/>
      <inertia ixx="0.00137235" ixy="-9.65152e-05" ixz="-7.28533e-05" iyy="0.00196013" iyz="-1.16565e-05" izz="0.00204828"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.036" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.07"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0.0375 0.006 -0.031" rpy="-1.570796327 1.412141065 -1.412141065"/>
      <geometry><cylinder radius="0.04" length="0.07595393341"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.036" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.07"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.0375 0.006 -0.031" rpy="-1.570796327 1.412141065 -1.412141065"/>
      <geometry><cylinder radius="0.04" length="0.07595393341"/></geometry>
    </collision>
  </link>

  <joint name="arm_2_joint" type="revolute">
    <parent link="arm_1_link"/>
    <child link="arm_2_link"/>
    <origin xyz="0.125 0.0195 -0.031" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5708" upper="1.09083" effort="43" velocity="1.95"/>
  </joint>

  <!-- shoulder pitch housing (axis z) + start of the upper arm (+x) -->
  <link name="arm_2_link">
    <inertial>
      <origin xyz="0.01732973053 0 -0.0006116375481" rpy="0 0 0"/>
      <mass value="1.8004"/>
      <inertia ixx="0.00229926" ixy="0" ixz="2.77173e-05" iyy="0.00315494" iyz="0" izz="0.00293182"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
      <material name="dark"/>
    </visual>
    <visual>
      <origin xyz="0.0425 0 -0.0015" rpy="0 1.570796327 0"/>
      <geometry><cylinder radius="0.045" length="0.085"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.0425 0 -0.0015" rpy="0 1.570796327 0"/>
      <geometry><cylinder radius="0.045" length="0.085"/></geometry>
    </collision>
  </link>

  <joint name="arm_3_joint" type="revolute">
    <parent link="arm_2_link"/>
    <child link="arm_3_link"/>
    <origin xyz="0.0895 0 -0.0015" rpy="-1.5707963267948966 0 1.5707963267948966"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.53429" upper="1.5708" effort="26" velocity="2.35"/>
  </joint>

  <!-- upper arm (along -z, 0.222 to the elbow) -->
  <link name="arm_3_link">
    <inertial>
      <origin xyz="-0.0075 -0.01 -0.0875" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.00506236" ixy="-3.5184e-05" ixz="-0.000290268" iyy="0.00504184" iyz="-0.000387024" izz="0.0018958"/>
    </inertial>
    <visual>
      <origin xyz="-0.0075 -0.01 -0.0875" rpy="3.020968985 -0.09000469747 -1.281563619"/>
      <geometry><cylinder radius="0.045" length="0.1668831927"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="-0.0075 -0.01 -0.0875" rpy="3.020968985 -0.09000469747 -1.281563619"/>
      <geometry><cylinder radius="0.045" length="0.1668831927"/></geometry>
    </collision>
  </link>

  <joint name="arm_4_joint" type="revolute">
    <parent link="arm_3_link"/>
    <child link="arm_4_link"/>
    <origin xyz="-0.02 -0.027 -0.222" rpy="0 -1.5707963267948966 -1.5707963267948966"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.392699" upper="2.35619" effort="26" velocity="2.35"/>
  </joint>

  <!-- elbow housing (axis z) + forearm (along -x, 0.162 to arm_5_joint) -->
  <link name="arm_4_link">
    <inertial>
      <origin xyz="-0.0434562212 0.008479262673 0.01144700461" rpy="0 0 0"/>
      <mass value="1.4327"/>
      <inertia ixx="0.0020845" ixy="0.000717278" ixz="0.000968325" iyy="0.00604705" iyz="-0.000188942" izz="0.00576"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
      <material name="dark"/>
    </visual>
    <visual>
      <origin xyz="-0.1025 0.02 0.027" rpy="0 -1.570796327 0"/>
      <geometry><cylinder radius="0.04" length="0.115"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.1025 0.02 0.027" rpy="0 -1.570796327 0"/>
      <geometry><cylinder radius="0.04" length="0.115"/></geometry>
    </collision>
  </link>

  <joint name="arm_5_joint" type="revolute">
    <parent link="arm_4_link"/>
    <child link="arm_5_link"/>
    <origin xyz="-0.162 0.02 0.027" rpy="0 -1.5707963267948966 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0944" upper="2.0944" effort="3" velocity="1.95"/>
  </joint>

  <!-- wrist roll body (along +z, 0.15 to the wrist-pitch axis) -->
  <link name="arm_5_link">
    <inertial>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <mass value="0.935914"/>
      <inertia ixx="0.00131808" ixy="0" ixz="0" iyy="0.00131808" iyz="0" izz="0.000748731"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.11"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.11"/></geometry>
    </collision>
  </link>

  <joint name="arm_6_joint" type="revolute">
    <parent link="arm_5_link"/>
    <child link="arm_6_link"/>
    <origin xyz="0 0 0.15" rpy="0 -1.5707963267948966 -1.5707963267948966"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.41372" upper="1.41372" effort="6.6" velocity="1.76"/>
  </joint>

  <!-- wrist pitch housing (axis z) -->
  <link name="arm_6_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.302758"/>
      <inertia ixx="0.000282574" ixy="0" ixz="0" iyy="0.000282574" iyz="0" izz="0.000242206"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.08"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.08"/></geometry>
    </collision>
  </link>

  <joint name="arm_7_joint" type="revolute">
    <parent link="arm_6_link"/>
    <child link="arm_7_link"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 1.5707963267948966"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0944" upper="2.0944" effort="6.6" velocity="1.76"/>
  </joint>

  <!-- wrist flange / F-T adapter, z in [0.042, 0.0766] -->
  <link name="arm_7_link">
    <inertial>
      <origin xyz="0 0 0.0592875" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="9.73858e-05" ixy="0" ixz="0" iyy="9.73858e-05" iyz="0" izz="0.000135"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0592875" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.034575"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0592875" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.034575"/></geometry>
    </collision>
  </link>

  <joint name="arm_tool_joint" type="fixed">
    <parent link="arm_7_link"/>
    <child link="arm_tool_link"/>
    <origin xyz="0 0 0.046" rpy="1.5707963267948966 -1.5707963267948966 1.5707963267948966"/>
  </joint>

  <!-- tool flange frame, x along arm_7 z (no geometry) -->
  <link name="arm_tool_link"/>

  <joint name="gripper_joint" type="fixed">
    <parent link="arm_tool_link"/>
    <child link="gripper_base_link"/>
    <origin xyz="0.030575 0 0" rpy="0 0 0"/>
  </joint>

  <!-- gripper palm, x in [0, 0.09] -->
  <link name="gripper_base_link">
    <inertial>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <mass value="0.6"/>
      <inertia ixx="0.000965" ixy="0" ixz="0" iyy="0.00065" iyz="0" izz="0.001125"/>
    </inertial>
    <visual>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <geometry><box size="0.09 0.12 0.07"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <geometry><box size="0.09 0.12 0.07"/></geometry>
    </collision>
  </link>

  <!-- q = 0: closed (1 mm gap), q = 0.045: fully open -->
  <joint name="gripper_left_finger_joint" type="prismatic">
    <parent link="gripper_base_link"/>
    <child link="gripper_left_finger_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.045" effort="16" velocity="0.05"/>
  </joint>

  <!-- finger, x in [0.09, 0.18], inner face y = 0.0005 when closed -->
  <link name="gripper_left_finger_link">
    <inertial>
      <origin xyz="0.135 0.0065 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="1.45333e-05" ixy="0" ixz="0" iyy="8.08333e-05" iyz="0" izz="6.87e-05"/>
    </inertial>
    <visual>
      <origin xyz="0.135 0.0065 0" rpy="0 0 0"/>
      <geometry><box size="0.09 0.012 0.04"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0.135 0.0065 0" rpy="0 0 0"/>
      <geometry><box size="0.09 0.012 0.04"/></geometry>
    </collision>
  </link>

  <joint name="gripper_right_finger_joint" type="prismatic">
    <parent link="gripper_base_link"/>
    <child link="gripper_right_finger_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.045" effort="16" velocity="0.05"/>
    <mimic joint="gripper_left_finger_joint" multiplier="1" offset="0"/>
  </joint>

  <link name="gripper_right_finger_link">
    <inertial>
      <origin xyz="0.135 -0.0065 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="1.45333e-05" ixy="0" ixz="0" iyy="8.08333e-05" iyz="0" izz="6.87e-05"/>
    </inertial>
    <visual>
      <origin xyz="0.135 -0.0065 0" rpy="0 0 0"/>
      <geometry><box size="0.09 0.012 0.04"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0.135 -0.0065 0" rpy="0 0 0"/>
      <geometry><box size="0.09 0.012 0.04"/></geometry>
    </collision>
  </link>

  <joint name="gripper_grasping_frame_joint" type="fixed">
    <parent link="gripper_base_link"/>
    <child link="gripper_grasping_frame"/>
    <origin xyz="0.165 0 0" rpy="0 0 0"/>
  </joint>

  <!-- centre of the finger pads (between the fingertips), no geometry -->
  <link name="gripper_grasping_frame"/>

  <joint name="drill_tip_joint" type="fixed">
    <parent link="gripper_grasping_frame"/>
    <child link="drill_tip"/>
    <origin xyz="0.15 0 0" rpy="0 0 0"/>
  </joint>

  <!-- tip of the held drill: 0.15 m beyond the grasping frame along the approach (x) axis;
       the drill's body (a cylinder of radius 2 cm) ends 1 cm short of the tip, so the bit
       can enter a hole without the body touching the part -->
  <link name="drill_tip">
    <collision>
      <origin xyz="-0.075 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.13"/></geometry>
    </collision>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="drill_tip"/>
    <child link="tool_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <!-- alias of drill_tip (engine tool frame) -->
  <link name="tool_link"/>

</robot>
