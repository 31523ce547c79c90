<?xml version="1.0"?>
<robot name="dispenser">
  <link name="base">
    <inertial><origin xyz="0 0 0"/><mass value="0.2"/><inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/></inertial>
    <visual><origin xyz="0.0000 0.0000 0.0450" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.05 0.075 0.09"/></geometry><material name="bottle"><color rgba="0.900 0.900 0.950 1.000"/></material></visual>
    <collision><origin xyz="0.0000 0.0000 0.0450" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.05 0.075 0.09"/></geometry></collision>
    <visual><origin xyz="0.0000 0.0275 0.1050" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.05 0.02 0.03"/></geometry><material name="pump"><color rgba="0.200 0.600 0.300 1.000"/></material></visual>
    <collision><origin xyz="0.0000 0.0275 0.1050" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.05 0.02 0.03"/></geometry></collision>
    <visual><origin xyz="0.0000 0.0500 0.1150" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.012 0.035 0.012"/></geometry><material name="nozzle"><color rgba="0.200 0.600 0.300 1.000"/></material></visual>
    <collision><origin xyz="0.0000 0.0500 0.1150" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.012 0.035 0.012"/></geometry></collision>
  </link>
</robot>
