<?xml version="1.0"?>
<robot name="puck">
  <link name="base">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/><inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/></inertial>
    <visual><origin xyz="0.0000 0.0000 0.0110" rpy="0.0000 0.0000 0.0000"/><geometry><cylinder radius="0.028" length="0.022"/></geometry><material name="puck"><color rgba="0.200 0.200 0.250 1.000"/></material></visual>
    <collision><origin xyz="0.0000 0.0000 0.0110" rpy="0.0000 0.0000 0.0000"/><geometry><cylinder radius="0.028" length="0.022"/></geometry></collision>
    <visual><origin xyz="0.0000 0.0000 0.0225" rpy="0.0000 0.0000 0.0000"/><geometry><cylinder radius="0.018" length="0.001"/></geometry><material name="ring"><color rgba="0.900 0.500 0.100 1.000"/></material></visual>
    <collision><origin xyz="0.0000 0.0000 0.0225" rpy="0.0000 0.0000 0.0000"/><geometry><cylinder radius="0.018" length="0.001"/></geometry></collision>
  </link>
</robot>
