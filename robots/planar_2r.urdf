<?xml version="1.0"?>
<!--
  A planar two-link (2R) arm in the vertical x-z plane, for multi-joint lessons
  and for checking the dynamics by hand.
  Both axes are -y, so q = (0, 0) is the arm stretched out horizontally and a
  positive angle lifts a link.
    link 1: m1 = 1.0 kg, length L1 = 0.5 m, centre of mass r1 = 0.25 m,
            inertia about its centre of mass I1 = 0.02 kg m^2
    link 2: m2 = 0.7 kg, length L2 = 0.4 m, centre of mass r2 = 0.2 m,
            inertia about its centre of mass I2 = 0.01 kg m^2
    viscous friction b = 0.05 N m s/rad at each joint.
  Mass matrix (the hand check in tests/test_robots.py):
    M11 = I1 + I2 + m1 r1^2 + m2 (L1^2 + r2^2 + 2 L1 r2 cos q2)
    M12 = I2 + m2 (r2^2 + L1 r2 cos q2),  M22 = I2 + m2 r2^2
  Gravity torques:
    g1 = (m1 r1 + m2 L1) g cos q1 + m2 r2 g cos(q1 + q2),  g2 = m2 r2 g cos(q1 + q2)
-->
<robot name="planar_2r">
  <link name="base">
    <visual>
      <origin xyz="0 0.05 -0.4" rpy="0 0 0"/>
      <geometry><box size="0.06 0.03 0.8"/></geometry>
      <material name="stand"><color rgba="0.35 0.35 0.38 1"/></material>
    </visual>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>
    </inertial>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <geometry><box size="0.5 0.04 0.04"/></geometry>
      <material name="link1"><color rgba="0.2 0.45 0.8 1"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.035" length="0.06"/></geometry>
      <material name="hub"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="0.7"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <geometry><box size="0.4 0.035 0.035"/></geometry>
      <material name="link2"><color rgba="0.9 0.55 0.15 1"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.03" length="0.05"/></geometry>
      <material name="hub"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
  </link>
  <link name="tip"/>
  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-100" upper="100" effort="100" velocity="100"/>
    <dynamics damping="0.05" friction="0"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-100" upper="100" effort="100" velocity="100"/>
    <dynamics damping="0.05" friction="0"/>
  </joint>
  <joint name="tip_joint" type="fixed">
    <parent link="link2"/>
    <child link="tip"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
  </joint>
</robot>
