<?xml version="1.0"?>
<robot name="marker">
  <link name="base">
    <inertial><origin xyz="0 0 0"/><mass value="0.03"/><inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/></inertial>
    <visual><origin xyz="-0.0150 0.0000 0.0090" rpy="0.0000 1.5708 0.0000"/><geometry><cylinder radius="0.009" length="0.1"/></geometry><material name="barrel"><color rgba="0.920 0.920 0.900 1.000"/></material></visual>
    <collision><origin xyz="-0.0150 0.0000 0.0090" rpy="0.0000 1.5708 0.0000"/><geometry><cylinder radius="0.009" length="0.1"/></geometry></collision>
    <visual><origin xyz="0.0525 0.0000 0.0090" rpy="0.0000 1.5708 0.0000"/><geometry><cylinder radius="0.0095" length="0.035"/></geometry><material name="cap"><color rgba="0.100 0.600 0.200 1.000"/></material></visual>
    <collision><origin xyz="0.0525 0.0000 0.0090" rpy="0.0000 1.5708 0.0000"/><geometry><cylinder radius="0.0095" length="0.035"/></geometry></collision>
  </link>
</robot>
