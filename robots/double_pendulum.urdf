<?xml version="1.0"?>
<!--
  Double pendulum of the paper's inverting case study (Hays et al., Fig. 8).
  Link 1 of 0.5 m and link 2 of 1 m, uniform rods of 1 kg each, lying along their
  own z axes; the joint axes are y, so the pendulum swings in the x-z plane with
  gravity (Pinocchio's default, -9.81 m/s^2 along z) in the plane of motion.
  q = (0, 0) is the inverted (upright) configuration and q = (-pi, 0) hangs down.
  Only joint1 is meant to be actuated (|tau_1| <= 10 N m); joint2 is passive.
  A massless `tip` frame sits at the end of link 2.
  Collision shapes are cylinders of radius 0.03 m.
-->
<robot name="double_pendulum">
  <material name="blue"><color rgba="0.2 0.4 0.8 1.0"/></material>
  <material name="orange"><color rgba="0.9 0.5 0.1 1.0"/></material>
  <material name="grey"><color rgba="0.5 0.5 0.5 1.0"/></material>

  <link name="base_link">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
      <material name="grey"/>
    </visual>
  </link>

  <!-- revolute with wide limits rather than continuous: Pinocchio represents a
       continuous joint by (cos, sin), which a B-spline in joint angle cannot use. -->
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-12.566" upper="12.566" effort="10" velocity="30"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.25" rpy="0 0 0"/>
      <mass value="1.0"/>
      <!-- uniform rod of 0.5 m: m L^2 / 12 = 0.0208333 -->
      <inertia ixx="0.0208333333333333" ixy="0" ixz="0" iyy="0.0208333333333333" iyz="0" izz="0.0001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.25" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.5"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.25" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.5"/></geometry>
    </collision>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-12.566" upper="12.566" effort="0" velocity="30"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <mass value="1.0"/>
      <!-- uniform rod of 1 m: m L^2 / 12 = 0.0833333 -->
      <inertia ixx="0.0833333333333333" ixy="0" ixz="0" iyy="0.0833333333333333" iyz="0" izz="0.0001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="1.0"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="1.0"/></geometry>
    </collision>
  </link>

  <joint name="tip_joint" type="fixed">
    <parent link="link2"/>
    <child link="tip"/>
    <origin xyz="0 0 1.0" rpy="0 0 0"/>
  </joint>
  <link name="tip"/>
</robot>
