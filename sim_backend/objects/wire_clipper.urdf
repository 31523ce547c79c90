<?xml version="1.0"?>
<robot name="wire_clipper">
  <link name="base">
    <inertial><origin xyz="0 0 0"/><mass value="0.12"/><inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/></inertial>
    <visual><origin xyz="-0.0300 0.0150 0.0060" rpy="0.0000 0.0000 0.1200"/><geometry><box size="0.1 0.012 0.012"/></geometry><material name="grip1"><color rgba="0.950 0.750 0.100 1.000"/></material></visual>
    <collision><origin xyz="-0.0300 0.0150 0.0060" rpy="0.0000 0.0000 0.1200"/><geometry><box size="0.1 0.012 0.012"/></geometry></collision>
    <visual><origin xyz="-0.0300 -0.0150 0.0060" rpy="0.0000 0.0000 -0.1200"/><geometry><box size="0.1 0.012 0.012"/></geometry><material name="grip2"><color rgba="0.950 0.750 0.100 1.000"/></material></visual>
    <collision><origin xyz="-0.0300 -0.0150 0.0060" rpy="0.0000 0.0000 -0.1200"/><geometry><box size="0.1 0.012 0.012"/></geometry></collision>
    <visual><origin xyz="0.0400 0.0000 0.0060" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.045 0.022 0.012"/></geometry><material name="jaws"><color rgba="0.550 0.550 0.580 1.000"/></material></visual>
    <collision><origin xyz="0.0400 0.0000 0.0060" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.045 0.022 0.012"/></geometry></collision>
  </link>
</robot>
