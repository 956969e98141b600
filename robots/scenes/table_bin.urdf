<?xml version="1.0"?>
<!-- A table top under a UR5 mounted at the world origin (its base on the table, 2 cm above the top surface)
     and an open bin (a bottom and 4 walls, 2 cm thick) on the table for pick-and-place: chaosplan constraints.scene.
     Every link is on a fixed joint; the collision boxes are the obstacles, the visuals match them. -->
<robot name="table_bin">
  <material name="wood"><color rgba="0.72 0.55 0.36 1"/></material>
  <material name="blue"><color rgba="0.25 0.45 0.75 1"/></material>
  <link name="table">
    <visual name="top"><origin xyz="0.2 0.0 -0.04" rpy="0 0 0"/><geometry><box size="1.6 1.2 0.04"/></geometry><material name="wood"/></visual>
    <collision name="top"><origin xyz="0.2 0.0 -0.04" rpy="0 0 0"/><geometry><box size="1.6 1.2 0.04"/></geometry></collision>
  </link>
  <joint name="table_to_bin" type="fixed">
    <parent link="table"/>
    <child link="bin"/>
    <origin xyz="0.45 0.35 -0.02" rpy="0 0 0.3"/>
  </joint>
  <link name="bin">
    <visual name="bottom"><origin xyz="0 0 0.01" rpy="0 0 0"/><geometry><box size="0.3 0.3 0.02"/></geometry><material name="blue"/></visual>
    <collision name="bottom"><origin xyz="0 0 0.01" rpy="0 0 0"/><geometry><box size="0.3 0.3 0.02"/></geometry></collision>
    <visual name="wall_px"><origin xyz="0.14 0 0.095" rpy="0 0 0"/><geometry><box size="0.02 0.3 0.15"/></geometry><material name="blue"/></visual>
    <collision name="wall_px"><origin xyz="0.14 0 0.095" rpy="0 0 0"/><geometry><box size="0.02 0.3 0.15"/></geometry></collision>
    <visual name="wall_nx"><origin xyz="-0.14 0 0.095" rpy="0 0 0"/><geometry><box size="0.02 0.3 0.15"/></geometry><material name="blue"/></visual>
    <collision name="wall_nx"><origin xyz="-0.14 0 0.095" rpy="0 0 0"/><geometry><box size="0.02 0.3 0.15"/></geometry></collision>
    <visual name="wall_py"><origin xyz="0 0.14 0.095" rpy="0 0 0"/><geometry><box size="0.26 0.02 0.15"/></geometry><material name="blue"/></visual>
    <collision name="wall_py"><origin xyz="0 0.14 0.095" rpy="0 0 0"/><geometry><box size="0.26 0.02 0.15"/></geometry></collision>
    <visual name="wall_ny"><origin xyz="0 -0.14 0.095" rpy="0 0 0"/><geometry><box size="0.26 0.02 0.15"/></geometry><material name="blue"/></visual>
    <collision name="wall_ny"><origin xyz="0 -0.14 0.095" rpy="0 0 0"/><geometry><box size="0.26 0.02 0.15"/></geometry></collision>
  </link>
</robot>
