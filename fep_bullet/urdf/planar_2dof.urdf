<?xml version="1.0"?>
<!--
  fep-bullet default arm: a planar two-link arm drawing on the z = 0 plane.

  Geometry: two links of 1.0 m each (shoulder at the origin, elbow at x = 1.0 m
  along link_1, pen at x = 1.0 m along link_2). Both joints turn about +z, so
  the arm moves in the horizontal plane and gravity (-z) does no work on it.
  Each link is a 1 kg box rod (1.0 x 0.05 x 0.05 m) whose inertia is that of a
  solid box about its centre. The pen is a massless-looking 10 g sphere on a
  fixed joint at the tip of link_2; its frame is the drawing point.

  Limits: joint angles in [-3.14, 3.14] rad, speed 2.0 rad/s, torque 1000 N m.
  The torque limit is high on purpose: velocity control then tracks the
  command within one control period (see docs).
-->
<robot name="planar_2dof">
  <material name="grey"><color rgba="0.6 0.6 0.6 1"/></material>
  <material name="blue"><color rgba="0.2 0.3 0.8 1"/></material>
  <material name="red"><color rgba="0.85 0.1 0.1 1"/></material>

  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.0208" ixy="0" ixz="0" iyy="0.0208" iyz="0" izz="0.025"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.05"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.05"/></geometry>
    </collision>
  </link>

  <joint name="shoulder" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="1000" velocity="2.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>

  <link name="link_1">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.000417" ixy="0" ixz="0" iyy="0.083542" iyz="0" izz="0.083542"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <geometry><box size="1.0 0.05 0.05"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <geometry><box size="1.0 0.05 0.05"/></geometry>
    </collision>
  </link>

  <joint name="elbow" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="1000" velocity="2.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>

  <link name="link_2">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.000417" ixy="0" ixz="0" iyy="0.083542" iyz="0" izz="0.083542"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <geometry><box size="1.0 0.05 0.05"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <geometry><box size="1.0 0.05 0.05"/></geometry>
    </collision>
  </link>

  <joint name="pen_joint" type="fixed">
    <parent link="link_2"/>
    <child link="pen"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="pen">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="red"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
    </collision>
  </link>
</robot>
