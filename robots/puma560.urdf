<?xml version="1.0"?>
<!--
  Unimation Puma 560 for the Strata manipulation engine.
  Kinematics: standard Denavit-Hartenberg parameters of P. Corke's Puma 560 model (Robotics Toolbox
  mdl_puma560 / rtb.models.DH.Puma560), joint limits as in that model; link masses from Corke
  (m2..m6 = 17.4, 4.8, 0.82, 0.34, 0.09 kg; m1 is 0 there and is set to a plausible 10 kg here).
  Collision primitives, velocity/effort limits and inertia tensors (uniform-density primitives)
  were written by the Strata project (no meshes).

  DH table (standard DH,  A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i),  T_0^6 = A_1 ... A_6):
     i   theta_i   d_i [m]   a_i [m]   alpha_i
     1   q1        0         0         +pi/2
     2   q2        0         0.4318    0
     3   q3        0.15005   0.0203    -pi/2
     4   q4        0.4318    0         +pi/2
     5   q5        0         0         -pi/2
     6   q6        0         0         0
  URDF construction: base_link = DH frame 0; joint1 origin = identity; joint{i} (i >= 2) origin =
  Tz(d_{i-1}) Tx(a_{i-1}) Rx(alpha_{i-1})  (xyz = "a 0 d", rpy = "alpha 0 0"), every axis = z;
  joint6_flange (fixed) = Tz(d6) Tx(a6) Rx(alpha6) = identity.  Hence FK(link{i}) = A_1..A_{i-1} Rz(q_i)
  and FK(flange) = A_1 ... A_6 exactly (DH frame 6 = wrist centre, no tool offset).
  Zero pose (qz = 0): flange at (0.4521, -0.15005, 0.4318) in base_link.
  base_link is at shoulder height; the pedestal primitive reaches down to z = -0.672 (the floor).
-->
<robot name="puma560">
  <material name="grey"><color rgba="0.7 0.7 0.7 1"/></material>
  <material name="dark"><color rgba="0.25 0.25 0.25 1"/></material>
  <material name="orange"><color rgba="1.0 0.5 0.1 1"/></material>

  <!-- pedestal, z in [-0.672, -0.25] -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 -0.461" rpy="0 0 0"/>
      <mass value="30"/>
      <inertia ixx="0.52021" ixy="0" ixz="0" iyy="0.52021" iyz="0" izz="0.15"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.461" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.422"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.461" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.422"/></geometry>
    </collision>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.7925" upper="2.7925" effort="100" velocity="2"/>
  </joint>

  <!-- trunk column (z in [-0.25, 0.1]) + shoulder hub along the joint-2 axis (-y), y in [-0.2, -0.1] -->
  <link name="link1">
    <inertial>
      <origin xyz="0 -0.0231884058 -0.0634057971" rpy="0 0 0"/>
      <mass value="10"/>
      <inertia ixx="0.147956" ixy="0" ixz="0" iyy="0.119736" iyz="0.0147028" izz="0.0754378"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.35"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0 -0.15 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.08" length="0.1"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.35"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 -0.15 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.08" length="0.1"/></geometry>
    </collision>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.7854" upper="3.927" effort="100" velocity="2"/>
  </joint>

  <!-- upper arm: x in [-0.13, 0.5] (shoulder to beyond the elbow axis), lateral z in [0.2, 0.29] -->
  <link name="link2">
    <inertial>
      <origin xyz="0.185 0 0.245" rpy="0 0 0"/>
      <mass value="17.4"/>
      <inertia ixx="0.048865" ixy="0" ixz="0" iyy="0.58725" iyz="0" izz="0.612625"/>
    </inertial>
    <visual>
      <origin xyz="0.185 0 0.245" rpy="0 0 0"/>
      <geometry><box size="0.63 0.16 0.09"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0.185 0 0.245" rpy="0 0 0"/>
      <geometry><box size="0.63 0.16 0.09"/></geometry>
    </collision>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.4318 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.927" upper="0.7854" effort="80" velocity="2.5"/>
  </joint>

  <!-- forearm housing along +y (DH z3), y in [-0.1, 0.32], lateral z in [0.10005, 0.20005] -->
  <link name="link3">
    <inertial>
      <origin xyz="0.0203 0.11 0.15005" rpy="0 0 0"/>
      <mass value="4.8"/>
      <inertia ixx="0.07456" ixy="0" ixz="0" iyy="0.00976" iyz="0" izz="0.07632"/>
    </inertial>
    <visual>
      <origin xyz="0.0203 0.11 0.15005" rpy="0 0 0"/>
      <geometry><box size="0.12 0.42 0.1"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0.0203 0.11 0.15005" rpy="0 0 0"/>
      <geometry><box size="0.12 0.42 0.1"/></geometry>
    </collision>
  </link>

  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.0203 0 0.15005" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.9199" upper="2.9671" effort="25" velocity="4"/>
  </joint>

  <!-- wrist roll housing, z in [0.325, 0.395] (wrist centre at 0.4318) -->
  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.36" rpy="0 0 0"/>
      <mass value="0.82"/>
      <inertia ixx="0.000749958" ixy="0" ixz="0" iyy="0.000749958" iyz="0" izz="0.00083025"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.36" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.07"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.36" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.07"/></geometry>
    </collision>
  </link>

  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.4318" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7453" upper="1.7453" effort="20" velocity="4"/>
  </joint>

  <!-- wrist pitch housing (axis z5) around the wrist centre -->
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.34"/>
      <inertia ixx="0.000285458" ixy="0" ixz="0" iyy="0.000285458" iyz="0" izz="0.00020825"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.08"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.08"/></geometry>
    </collision>
  </link>

  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.6426" upper="4.6426" effort="20" velocity="4"/>
  </joint>

  <!-- tool flange disc, z in [0.036, 0.056] -->
  <link name="link6">
    <inertial>
      <origin xyz="0 0 0.046" rpy="0 0 0"/>
      <mass value="0.09"/>
      <inertia ixx="2.325e-05" ixy="0" ixz="0" iyy="2.325e-05" iyz="0" izz="4.05e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.046" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.02"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.046" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.02"/></geometry>
    </collision>
  </link>

  <!-- Tz(d6) Tx(a6) Rx(alpha6) = identity -->
  <joint name="joint6_flange" type="fixed">
    <parent link="link6"/>
    <child link="flange"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <!-- DH frame 6 (wrist centre), no geometry -->
  <link name="flange"/>

</robot>
