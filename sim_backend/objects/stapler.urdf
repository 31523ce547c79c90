<?xml version="1.0"?>
<robot name="stapler">
  <link name="base">
    <inertial><origin xyz="0 0 0"/><mass value="0.25"/><inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/></inertial>
    <visual><origin xyz="0.0000 0.0000 0.0100" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.15 0.04 0.02"/></geometry><material name="base"><color rgba="0.100 0.100 0.100 1.000"/></material></visual>
    <collision><origin xyz="0.0000 0.0000 0.0100" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.15 0.04 0.02"/></geometry></collision>
    <visual><origin xyz="0.0040 0.0000 0.0325" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.14 0.034 0.025"/></geometry><material name="top"><color rgba="0.750 0.100 0.150 1.000"/></material></visual>
    <collision><origin xyz="0.0040 0.0000 0.0325" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.14 0.034 0.025"/></geometry></collision>
    <visual><origin xyz="0.0660 0.0000 0.0470" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.02 0.034 0.004"/></geometry><material name="head"><color rgba="0.550 0.550 0.580 1.000"/></material></visual>
    <collision><origin xyz="0.0660 0.0000 0.0470" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.02 0.034 0.004"/></geometry></collision>
  </link>
</robot>
