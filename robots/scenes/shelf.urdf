<?xml version="1.0"?>
<!-- A shelf in front of a Panda at the world origin: front at x = 0.55 m, 0.3 m deep, 0.8 m wide,
     three boards (z = 0.2, 0.5, 0.8 m), two sides and a back: chaosplan constraints.scene.
     The root link has no geometry; every part is a link on a fixed joint. -->
<robot name="shelf">
  <material name="wood"><color rgba="0.72 0.55 0.36 1"/></material>
  <material name="blue"><color rgba="0.25 0.45 0.75 1"/></material>
  <link name="shelf"/>
  <joint name="shelf_to_board_low" type="fixed">
    <parent link="shelf"/>
    <child link="board_low"/>
    <origin xyz="0.7 0 0.2" rpy="0 0 0"/>
  </joint>
  <link name="board_low">
    <visual name="board_low"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.3 0.76 0.02"/></geometry><material name="wood"/></visual>
    <collision name="board_low"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.3 0.76 0.02"/></geometry></collision>
  </link>
  <joint name="shelf_to_board_mid" type="fixed">
    <parent link="shelf"/>
    <child link="board_mid"/>
    <origin xyz="0.7 0 0.5" rpy="0 0 0"/>
  </joint>
  <link name="board_mid">
    <visual name="board_mid"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.3 0.76 0.02"/></geometry><material name="wood"/></visual>
    <collision name="board_mid"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.3 0.76 0.02"/></geometry></collision>
  </link>
  <joint name="shelf_to_board_top" type="fixed">
    <parent link="shelf"/>
    <child link="board_top"/>
    <origin xyz="0.7 0 0.8" rpy="0 0 0"/>
  </joint>
  <link name="board_top">
    <visual name="board_top"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.3 0.76 0.02"/></geometry><material name="wood"/></visual>
    <collision name="board_top"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.3 0.76 0.02"/></geometry></collision>
  </link>
  <joint name="shelf_to_side_left" type="fixed">
    <parent link="shelf"/>
    <child link="side_left"/>
    <origin xyz="0.7 0.39 0.45" rpy="0 0 0"/>
  </joint>
  <link name="side_left">
    <visual name="side_left"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.3 0.02 0.9"/></geometry><material name="wood"/></visual>
    <collision name="side_left"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.3 0.02 0.9"/></geometry></collision>
  </link>
  <joint name="shelf_to_side_right" type="fixed">
    <parent link="shelf"/>
    <child link="side_right"/>
    <origin xyz="0.7 -0.39 0.45" rpy="0 0 0"/>
  </joint>
  <link name="side_right">
    <visual name="side_right"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.3 0.02 0.9"/></geometry><material name="wood"/></visual>
    <collision name="side_right"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.3 0.02 0.9"/></geometry></collision>
  </link>
  <joint name="shelf_to_back" type="fixed">
    <parent link="shelf"/>
    <child link="back"/>
    <origin xyz="0.84 0 0.45" rpy="0 0 0"/>
  </joint>
  <link name="back">
    <visual name="back"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.02 0.76 0.9"/></geometry><material name="wood"/></visual>
    <collision name="back"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.02 0.76 0.9"/></geometry></collision>
  </link>
</robot>
