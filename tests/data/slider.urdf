<?xml version="1.0"?>
<!-- A carriage on a horizontal rail (one prismatic joint along x, gravity along -z): the linear system
     m q'' = tau of chaosplan's closed-loop tests, whose PD closed loop has a closed-form solution. -->
<robot name="slider">
  <link name="base"/>
  <link name="carriage">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="base"/>
    <child link="carriage"/>
    <axis xyz="1 0 0"/>
    <limit lower="-10" upper="10" effort="100" velocity="20"/>
  </joint>
</robot>
