<?xml version="1.0"?>
<robot name="spool">
  <link name="base">
    <inertial><origin xyz="0 0 0"/><mass value="0.06"/><inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/></inertial>
    <visual><origin xyz="0.0220 0.0000 0.0150" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.008 0.013 0.03"/></geometry><material name="flange0"><color rgba="0.300 0.250 0.700 1.000"/></material></visual>
    <collision><origin xyz="0.0220 0.0000 0.0150" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.008 0.013 0.03"/></geometry></collision>
    <visual><origin xyz="0.0191 0.0110 0.0150" rpy="0.0000 0.0000 0.5236"/><geometry><box size="0.008 0.013 0.03"/></geometry><material name="flange1"><color rgba="0.300 0.250 0.700 1.000"/></material></visual>
    <collision><origin xyz="0.0191 0.0110 0.0150" rpy="0.0000 0.0000 0.5236"/><geometry><box size="0.008 0.013 0.03"/></geometry></collision>
    <visual><origin xyz="0.0110 0.0191 0.0150" rpy="0.0000 0.0000 1.0472"/><geometry><box size="0.008 0.013 0.03"/></geometry><material name="flange2"><color rgba="0.300 0.250 0.700 1.000"/></material></visual>
    <collision><origin xyz="0.0110 0.0191 0.0150" rpy="0.0000 0.0000 1.0472"/><geometry><box size="0.008 0.013 0.03"/></geometry></collision>
    <visual><origin xyz="0.0000 0.0220 0.0150" rpy="0.0000 0.0000 1.5708"/><geometry><box size="0.008 0.013 0.03"/></geometry><material name="flange3"><color rgba="0.300 0.250 0.700 1.000"/></material></visual>
    <collision><origin xyz="0.0000 0.0220 0.0150" rpy="0.0000 0.0000 1.5708"/><geometry><box size="0.008 0.013 0.03"/></geometry></collision>
    <visual><origin xyz="-0.0110 0.0191 0.0150" rpy="0.0000 0.0000 2.0944"/><geometry><box size="0.008 0.013 0.03"/></geometry><material name="flange4"><color rgba="0.300 0.250 0.700 1.000"/></material></visual>
    <collision><origin xyz="-0.0110 0.0191 0.0150" rpy="0.0000 0.0000 2.0944"/><geometry><box size="0.008 0.013 0.03"/></geometry></collision>
    <visual><origin xyz="-0.0191 0.0110 0.0150" rpy="0.0000 0.0000 2.6180"/><geometry><box size="0.008 0.013 0.03"/></geometry><material name="flange5"><color rgba="0.300 0.250 0.700 1.000"/></material></visual>
    <collision><origin xyz="-0.0191 0.0110 0.0150" rpy="0.0000 0.0000 2.6180"/><geometry><box size="0.008 0.013 0.03"/></geometry></collision>
    <visual><origin xyz="-0.0220 0.0000 0.0150" rpy="0.0000 0.0000 3.1416"/><geometry><box size="0.008 0.013 0.03"/></geometry><material name="flange6"><color rgba="0.300 0.250 0.700 1.000"/></material></visual>
    <collision><origin xyz="-0.0220 0.0000 0.0150" rpy="0.0000 0.0000 3.1416"/><geometry><box size="0.008 0.013 0.03"/></geometry></collision>
    <visual><origin xyz="-0.0191 -0.0110 0.0150" rpy="0.0000 0.0000 3.6652"/><geometry><box size="0.008 0.013 0.03"/></geometry><material name="flange7"><color rgba="0.300 0.250 0.700 1.000"/></material></visual>
    <collision><origin xyz="-0.0191 -0.0110 0.0150" rpy="0.0000 0.0000 3.6652"/><geometry><box size="0.008 0.013 0.03"/></geometry></collision>
    <visual><origin xyz="-0.0110 -0.0191 0.0150" rpy="0.0000 0.0000 4.1888"/><geometry><box size="0.008 0.013 0.03"/></geometry><material name="flange8"><color rgba="0.300 0.250 0.700 1.000"/></material></visual>
    <collision><origin xyz="-0.0110 -0.0191 0.0150" rpy="0.0000 0.0000 4.1888"/><geometry><box size="0.008 0.013 0.03"/></geometry></collision>
    <visual><origin xyz="-0.0000 -0.0220 0.0150" rpy="0.0000 0.0000 4.7124"/><geometry><box size="0.008 0.013 0.03"/></geometry><material name="flange9"><color rgba="0.300 0.250 0.700 1.000"/></material></visual>
    <collision><origin xyz="-0.0000 -0.0220 0.0150" rpy="0.0000 0.0000 4.7124"/><geometry><box size="0.008 0.013 0.03"/></geometry></collision>
    <visual><origin xyz="0.0110 -0.0191 0.0150" rpy="0.0000 0.0000 5.2360"/><geometry><box size="0.008 0.013 0.03"/></geometry><material name="flange10"><color rgba="0.300 0.250 0.700 1.000"/></material></visual>
    <collision><origin xyz="0.0110 -0.0191 0.0150" rpy="0.0000 0.0000 5.2360"/><geometry><box size="0.008 0.013 0.03"/></geometry></collision>
    <visual><origin xyz="0.0191 -0.0110 0.0150" rpy="0.0000 0.0000 5.7596"/><geometry><box size="0.008 0.013 0.03"/></geometry><material name="flange11"><color rgba="0.300 0.250 0.700 1.000"/></material></visual>
    <collision><origin xyz="0.0191 -0.0110 0.0150" rpy="0.0000 0.0000 5.7596"/><geometry><box size="0.008 0.013 0.03"/></geometry></collision>
    <visual><origin xyz="0.0000 0.0000 0.0150" rpy="0.0000 0.0000 0.0000"/><geometry><cylinder radius="0.011" length="0.03"/></geometry><material name="core"><color rgba="0.900 0.900 0.850 1.000"/></material></visual>
    <collision><origin xyz="0.0000 0.0000 0.0150" rpy="0.0000 0.0000 0.0000"/><geometry><cylinder radius="0.011" length="0.03"/></geometry></collision>
  </link>
</robot>
