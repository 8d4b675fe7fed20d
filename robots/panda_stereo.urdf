<?xml version="1.0"?>
<!--
  Franka Emika Panda (arm + Franka Hand) carrying a stereo head, for the Strata manipulation engine:
  the 7-DoF stand-in of the eye-vergence experiments. On the hand, a common tilt joint (stereo_tilt,
  about the head's x, the baseline) and on it a pan joint per camera (left_pan, right_pan, about the
  head's y), the cameras 100 mm apart; each camera frame (left_camera, right_camera) is an optical
  frame (z along the optical axis, x to the right of the image, y down), looking along the hand's
  approach axis when the joints are at zero. The head's frame (stereo_head) is the hand's turned by
  45 degrees about its z, so the baseline is along link 8's x.
  Kinematic parameters (joint origins, axes, position/velocity/effort limits) are the published values
  of franka_description (panda_arm.urdf.xacro / hand.xacro, Franka "robot and interface
  specifications"). Link masses approximate franka_description's inertial data.
  Collision primitives (cylinders/spheres/boxes approximating Franka's coarse capsule model) and the
  inertia tensors (uniform-density primitives scaled to the link mass) were written by the Strata
  project; there are no meshes.
-->
<robot name="panda_stereo">
  <material name="grey"><color rgba="0.7 0.7 0.7 1"/></material>
  <material name="dark"><color rgba="0.25 0.25 0.25 1"/></material>

  <!-- base: joint-1 housing + rear connector block -->
  <link name="panda_link0">
    <inertial>
      <origin xyz="-0.03120246159 0 0.06343106072" rpy="0 0 0"/>
      <mass value="2.92"/>
      <inertia ixx="0.00798433" ixy="0" ixz="-0.00122372" iyy="0.013797" iyz="0" izz="0.0132619"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.14"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="-0.095 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.11 0.11 0.1"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.14"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.095 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.11 0.11 0.1"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/>
    <child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>

  <!-- vertical column between base (world z 0.14) and joint-2 housing -->
  <link name="panda_link1">
    <inertial>
      <origin xyz="0 0 -0.1265" rpy="0 0 0"/>
      <mass value="2.74"/>
      <inertia ixx="0.00650499" ixy="0" ixz="0" iyy="0.00650499" iyz="0" izz="0.004932"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.1265" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.133"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.1265" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.133"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/>
    <child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" effort="87" velocity="2.175"/>
  </joint>

  <!-- joint-2 housing (axis z) + lower upper-arm (along -y) -->
  <link name="panda_link2">
    <inertial>
      <origin xyz="0 -0.04 0" rpy="0 0 0"/>
      <mass value="2.74"/>
      <inertia ixx="0.0115993" ixy="0" ixz="0" iyy="0.0054252" iyz="0" izz="0.0111061"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0 -0.1 0" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.06" length="0.08"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 -0.1 0" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.06" length="0.08"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/>
    <child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>

  <!-- upper arm below the elbow -->
  <link name="panda_link3">
    <inertial>
      <origin xyz="0 0 -0.113" rpy="0 0 0"/>
      <mass value="2.38"/>
      <inertia ixx="0.00529074" ixy="0" ixz="0" iyy="0.00529074" iyz="0" izz="0.004284"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.113" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.126"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.113" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.126"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/>
    <child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" effort="87" velocity="2.175"/>
  </joint>

  <!-- elbow (joint-4) housing -->
  <link name="panda_link4">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.38"/>
      <inertia ixx="0.004998" ixy="0" ixz="0" iyy="0.004998" iyz="0" izz="0.004284"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/>
    <child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>

  <!-- forearm: joint-5 housing near the elbow + slim strut (offset +y) up to the wrist -->
  <link name="panda_link5">
    <inertial>
      <origin xyz="0 0.01426533524 -0.2381562054" rpy="0 0 0"/>
      <mass value="2.74"/>
      <inertia ixx="0.0156207" ixy="0" ixz="0" iyy="0.0130513" iyz="-0.00393435" izz="0.0067746"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.26" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.14"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0 0.08 -0.1375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.175"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.26" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.14"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.08 -0.1375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.175"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/>
    <child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" effort="12" velocity="2.61"/>
  </joint>

  <!-- joint-6 (wrist) housing -->
  <link name="panda_link6">
    <inertial>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <mass value="1.55"/>
      <inertia ixx="0.00226042" ixy="0" ixz="0" iyy="0.00226042" iyz="0" izz="0.0019375"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/>
    <child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>

  <!-- joint-7 housing up to the flange (z = 0.107) -->
  <link name="panda_link7">
    <inertial>
      <origin xyz="0 0 0.0135" rpy="0 0 0"/>
      <mass value="0.54"/>
      <inertia ixx="0.0017896" ixy="0" ixz="0" iyy="0.0017896" iyz="0" izz="0.000432"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0135" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.187"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0135" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.187"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint8" type="fixed">
    <parent link="panda_link7"/>
    <child link="panda_link8"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>

  <!-- flange frame (no geometry) -->
  <link name="panda_link8"/>

  <joint name="panda_hand_joint" type="fixed">
    <parent link="panda_link8"/>
    <child link="panda_hand"/>
    <origin xyz="0 0 0" rpy="0 0 -0.785398163"/>
  </joint>

  <!-- Franka Hand body, z in [0, 0.058] -->
  <link name="panda_hand">
    <inertial>
      <origin xyz="0 0 0.029" rpy="0 0 0"/>
      <mass value="0.73"/>
      <inertia ixx="0.00263798" ixy="0" ixz="0" iyy="0.000423643" iyz="0" izz="0.00265233"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.029" rpy="0 0 0"/>
      <geometry><box size="0.06 0.2 0.058"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.029" rpy="0 0 0"/>
      <geometry><box size="0.06 0.2 0.058"/></geometry>
    </collision>
  </link>

  <!-- Stereo head: a common tilt and a pan per camera. No collision geometry: the cameras
       sit beside the hand's body and are not obstacles at this scale. -->
  <joint name="stereo_mount" type="fixed">
    <parent link="panda_hand"/>
    <child link="stereo_head"/>
    <origin xyz="0 0 0" rpy="0 0 0.785398163"/>
  </joint>
  <link name="stereo_head"/>
  <joint name="stereo_tilt" type="revolute">
    <parent link="stereo_head"/>
    <child link="stereo_tilt_link"/>
    <origin xyz="0 0 0.02" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.7" upper="0.7" effort="5" velocity="8"/>
  </joint>
  <link name="stereo_tilt_link">
    <inertial>
      <mass value="0.1"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>
    </inertial>
  </link>
  <joint name="left_pan" type="revolute">
    <parent link="stereo_tilt_link"/>
    <child link="left_eye"/>
    <origin xyz="-0.05 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.8" upper="0.8" effort="5" velocity="8"/>
  </joint>
  <link name="left_eye">
    <inertial>
      <mass value="0.05"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.04"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <joint name="left_camera_joint" type="fixed">
    <parent link="left_eye"/>
    <child link="left_camera"/>
    <origin xyz="0 0 0.03" rpy="0 0 0"/>
  </joint>
  <link name="left_camera"/>
  <joint name="right_pan" type="revolute">
    <parent link="stereo_tilt_link"/>
    <child link="right_eye"/>
    <origin xyz="0.05 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.8" upper="0.8" effort="5" velocity="8"/>
  </joint>
  <link name="right_eye">
    <inertial>
      <mass value="0.05"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.04"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <joint name="right_camera_joint" type="fixed">
    <parent link="right_eye"/>
    <child link="right_camera"/>
    <origin xyz="0 0 0.03" rpy="0 0 0"/>
  </joint>
  <link name="right_camera"/>

  <joint name="panda_finger_joint1" type="prismatic">
    <parent link="panda_hand"/>
    <child link="panda_leftfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.2"/>
  </joint>

  <!-- finger pad, inner face at y = 0.0005 when closed -->
  <link name="panda_leftfinger">
    <inertial>
      <origin xyz="0 0.0095 0.025" rpy="0 0 0"/>
      <mass value="0.015"/>
      <inertia ixx="3.53e-06" ixy="0" ixz="0" iyy="3.625e-06" iyz="0" izz="9.05e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0.0095 0.025" rpy="0 0 0"/>
      <geometry><box size="0.02 0.018 0.05"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0.0095 0.025" rpy="0 0 0"/>
      <geometry><box size="0.02 0.018 0.05"/></geometry>
    </collision>
  </link>

  <joint name="panda_finger_joint2" type="prismatic">
    <parent link="panda_hand"/>
    <child link="panda_rightfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.2"/>
    <mimic joint="panda_finger_joint1" multiplier="1" offset="0"/>
  </joint>

  <link name="panda_rightfinger">
    <inertial>
      <origin xyz="0 -0.0095 0.025" rpy="0 0 0"/>
      <mass value="0.015"/>
      <inertia ixx="3.53e-06" ixy="0" ixz="0" iyy="3.625e-06" iyz="0" izz="9.05e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.0095 0.025" rpy="0 0 0"/>
      <geometry><box size="0.02 0.018 0.05"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 -0.0095 0.025" rpy="0 0 0"/>
      <geometry><box size="0.02 0.018 0.05"/></geometry>
    </collision>
  </link>

  <joint name="panda_hand_tcp_joint" type="fixed">
    <parent link="panda_hand"/>
    <child link="panda_hand_tcp"/>
    <origin xyz="0 0 0.1034" rpy="0 0 0"/>
  </joint>

  <!-- tool centre point between the fingertips (no geometry) -->
  <link name="panda_hand_tcp"/>

</robot>
