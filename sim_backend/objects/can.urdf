<?xml version="1.0"?>
<robot name="can">
  <link name="base">
    <inertial><origin xyz="0 0 0"/><mass value="0.2"/><inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/></inertial>
    <visual><origin xyz="0.0000 0.0000 0.0500" rpy="0.0000 0.0000 0.0000"/><geometry><cylinder radius="0.028" length="0.1"/></geometry><material name="can"><color rgba="0.750 0.750 0.780 1.000"/></material></visual>
    <collision><origin xyz="0.0000 0.0000 0.0500" rpy="0.0000 0.0000 0.0000"/><geometry><cylinder radius="0.028" length="0.1"/></geometry></collision>
    <visual><origin xyz="0.0000 0.0000 0.0500" rpy="0.0000 0.0000 0.0000"/><geometry><cylinder radius="0.0285" length="0.05"/></geometry><material name="label"><color rgba="0.800 0.200 0.200 1.000"/></material></visual>
    <collision><origin xyz="0.0000 0.0000 0.0500" rpy="0.0000 0.0000 0.0000"/><geometry><cylinder radius="0.0285" length="0.05"/></geometry></collision>
    <visual><origin xyz="0.0000 0.0000 0.1005" rpy="0.0000 0.0000 0.0000"/><geometry><cylinder radius="0.024" length="0.002"/></geometry><material name="lid"><color rgba="0.550 0.550 0.580 1.000"/></material></visual>
    <collision><origin xyz="0.0000 0.0000 0.1005" rpy="0.0000 0.0000 0.0000"/><geometry><cylinder radius="0.024" length="0.002"/></geometry></collision>
  </link>
</robot>
