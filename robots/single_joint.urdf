<?xml version="1.0"?>
<!--
  The single-joint robot of Modern Robotics section 11.4.1 (Figure 11.11).
  One link turns about a horizontal axis under gravity:
    M = 0.5 kg m^2 (inertia about the joint axis), m = 1 kg, r = 0.1 m, b = 0.1 N m s/rad.
  theta = 0 is horizontal (link along +x); positive theta lifts the link, so the
  gravity torque is m g r cos(theta). The joint axis is -y so that a positive
  rotation takes +x towards +z (up).
  Inertia about the centre of mass along the axis: 0.5 - m r^2 = 0.49 kg m^2
  (a heavy hub with a light arm, so the link is slow enough to watch).
-->
<robot name="single_joint">
  <link name="base">
    <visual>
      <origin xyz="0 0.06 -0.3" rpy="0 0 0"/>
      <geometry><box size="0.08 0.04 0.6"/></geometry>
      <material name="stand"><color rgba="0.35 0.35 0.38 1"/></material>
    </visual>
  </link>
  <link name="link">
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.25" ixy="0" ixz="0" iyy="0.49" iyz="0" izz="0.25"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.05" length="0.06"/></geometry>
      <material name="hub"><color rgba="0.2 0.45 0.8 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <geometry><box size="0.3 0.03 0.03"/></geometry>
      <material name="arm"><color rgba="0.9 0.55 0.15 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.025"/></geometry>
      <material name="com"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
  </link>
  <link name="tip"/>
  <joint name="joint" type="revolute">
    <parent link="base"/>
    <child link="link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-100" upper="100" effort="100" velocity="100"/>
    <dynamics damping="0.1" friction="0"/>
  </joint>
  <joint name="tip_joint" type="fixed">
    <parent link="link"/>
    <child link="tip"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
  </joint>
</robot>
