<?xml version="1.0"?>
<robot name="screwdriver">
  <link name="base">
    <inertial><origin xyz="0 0 0"/><mass value="0.07"/><inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/></inertial>
    <visual><origin xyz="-0.0400 0.0000 0.0140" rpy="0.0000 1.5708 0.0000"/><geometry><cylinder radius="0.014" length="0.1"/></geometry><material name="handle"><color rgba="0.850 0.150 0.100 1.000"/></material></visual>
    <collision><origin xyz="-0.0400 0.0000 0.0140" rpy="0.0000 1.5708 0.0000"/><geometry><cylinder radius="0.014" length="0.1"/></geometry></collision>
    <visual><origin xyz="0.0500 0.0000 0.0140" rpy="0.0000 1.5708 0.0000"/><geometry><cylinder radius="0.0035" length="0.08"/></geometry><material name="shaft"><color rgba="0.550 0.550 0.580 1.000"/></material></visual>
    <collision><origin xyz="0.0500 0.0000 0.0140" rpy="0.0000 1.5708 0.0000"/><geometry><cylinder radius="0.0035" length="0.08"/></geometry></collision>
    <visual><origin xyz="0.0920 0.0000 0.0140" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.02 0.002 0.0069"/></geometry><material name="tip"><color rgba="0.550 0.550 0.580 1.000"/></material></visual>
    <collision><origin xyz="0.0920 0.0000 0.0140" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.02 0.002 0.0069"/></geometry></collision>
  </link>
</robot>
