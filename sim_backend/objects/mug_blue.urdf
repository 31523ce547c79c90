<?xml version="1.0"?>
<robot name="mug_blue">
  <link name="base">
    <inertial><origin xyz="0 0 0"/><mass value="0.15"/><inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/></inertial>
    <visual><origin xyz="0.0000 0.0000 0.0375" rpy="0.0000 0.0000 0.0000"/><geometry><cylinder radius="0.028" length="0.075"/></geometry><material name="body"><color rgba="0.150 0.350 0.800 1.000"/></material></visual>
    <collision><origin xyz="0.0000 0.0000 0.0375" rpy="0.0000 0.0000 0.0000"/><geometry><cylinder radius="0.028" length="0.075"/></geometry></collision>
    <visual><origin xyz="0.0370 0.0000 0.0400" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.022 0.012 0.045"/></geometry><material name="handle"><color rgba="0.150 0.350 0.800 1.000"/></material></visual>
    <collision><origin xyz="0.0370 0.0000 0.0400" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.022 0.012 0.045"/></geometry></collision>
    <visual><origin xyz="0.0000 0.0000 0.0755" rpy="0.0000 0.0000 0.0000"/><geometry><cylinder radius="0.022" length="0.002"/></geometry><material name="inside"><color rgba="0.920 0.920 0.900 1.000"/></material></visual>
    <collision><origin xyz="0.0000 0.0000 0.0755" rpy="0.0000 0.0000 0.0000"/><geometry><cylinder radius="0.022" length="0.002"/></geometry></collision>
  </link>
</robot>
