<?xml version="1.0"?>
<robot name="tape_roll">
  <link name="base">
    <inertial><origin xyz="0 0 0"/><mass value="0.08"/><inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/></inertial>
    <visual><origin xyz="0.0245 0.0000 0.0125" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.011 0.0145 0.025"/></geometry><material name="tape0"><color rgba="0.850 0.800 0.550 1.000"/></material></visual>
    <collision><origin xyz="0.0245 0.0000 0.0125" rpy="0.0000 0.0000 0.0000"/><geometry><box size="0.011 0.0145 0.025"/></geometry></collision>
    <visual><origin xyz="0.0221 0.0106 0.0125" rpy="0.0000 0.0000 0.4488"/><geometry><box size="0.011 0.0145 0.025"/></geometry><material name="tape1"><color rgba="0.850 0.800 0.550 1.000"/></material></visual>
    <collision><origin xyz="0.0221 0.0106 0.0125" rpy="0.0000 0.0000 0.4488"/><geometry><box size="0.011 0.0145 0.025"/></geometry></collision>
    <visual><origin xyz="0.0153 0.0192 0.0125" rpy="0.0000 0.0000 0.8976"/><geometry><box size="0.011 0.0145 0.025"/></geometry><material name="tape2"><color rgba="0.850 0.800 0.550 1.000"/></material></visual>
    <collision><origin xyz="0.0153 0.0192 0.0125" rpy="0.0000 0.0000 0.8976"/><geometry><box size="0.011 0.0145 0.025"/></geometry></collision>
    <visual><origin xyz="0.0055 0.0239 0.0125" rpy="0.0000 0.0000 1.3464"/><geometry><box size="0.011 0.0145 0.025"/></geometry><material name="tape3"><color rgba="0.850 0.800 0.550 1.000"/></material></visual>
    <collision><origin xyz="0.0055 0.0239 0.0125" rpy="0.0000 0.0000 1.3464"/><geometry><box size="0.011 0.0145 0.025"/></geometry></collision>
    <visual><origin xyz="-0.0055 0.0239 0.0125" rpy="0.0000 0.0000 1.7952"/><geometry><box size="0.011 0.0145 0.025"/></geometry><material name="tape4"><color rgba="0.850 0.800 0.550 1.000"/></material></visual>
    <collision><origin xyz="-0.0055 0.0239 0.0125" rpy="0.0000 0.0000 1.7952"/><geometry><box size="0.011 0.0145 0.025"/></geometry></collision>
    <visual><origin xyz="-0.0153 0.0192 0.0125" rpy="0.0000 0.0000 2.2440"/><geometry><box size="0.011 0.0145 0.025"/></geometry><material name="tape5"><color rgba="0.850 0.800 0.550 1.000"/></material></visual>
    <collision><origin xyz="-0.0153 0.0192 0.0125" rpy="0.0000 0.0000 2.2440"/><geometry><box size="0.011 0.0145 0.025"/></geometry></collision>
    <visual><origin xyz="-0.0221 0.0106 0.0125" rpy="0.0000 0.0000 2.6928"/><geometry><box size="0.011 0.0145 0.025"/></geometry><material name="tape6"><color rgba="0.850 0.800 0.550 1.000"/></material></visual>
    <collision><origin xyz="-0.0221 0.0106 0.0125" rpy="0.0000 0.0000 2.6928"/><geometry><box size="0.011 0.0145 0.025"/></geometry></collision>
    <visual><origin xyz="-0.0245 0.0000 0.0125" rpy="0.0000 0.0000 3.1416"/><geometry><box size="0.011 0.0145 0.025"/></geometry><material name="tape7"><color rgba="0.850 0.800 0.550 1.000"/></material></visual>
    <collision><origin xyz="-0.0245 0.0000 0.0125" rpy="0.0000 0.0000 3.1416"/><geometry><box size="0.011 0.0145 0.025"/></geometry></collision>
    <visual><origin xyz="-0.0221 -0.0106 0.0125" rpy="0.0000 0.0000 3.5904"/><geometry><box size="0.011 0.0145 0.025"/></geometry><material name="tape8"><color rgba="0.850 0.800 0.550 1.000"/></material></visual>
    <collision><origin xyz="-0.0221 -0.0106 0.0125" rpy="0.0000 0.0000 3.5904"/><geometry><box size="0.011 0.0145 0.025"/></geometry></collision>
    <visual><origin xyz="-0.0153 -0.0192 0.0125" rpy="0.0000 0.0000 4.0392"/><geometry><box size="0.011 0.0145 0.025"/></geometry><material name="tape9"><color rgba="0.850 0.800 0.550 1.000"/></material></visual>
    <collision><origin xyz="-0.0153 -0.0192 0.0125" rpy="0.0000 0.0000 4.0392"/><geometry><box size="0.011 0.0145 0.025"/></geometry></collision>
    <visual><origin xyz="-0.0055 -0.0239 0.0125" rpy="0.0000 0.0000 4.4880"/><geometry><box size="0.011 0.0145 0.025"/></geometry><material name="tape10"><color rgba="0.850 0.800 0.550 1.000"/></material></visual>
    <collision><origin xyz="-0.0055 -0.0239 0.0125" rpy="0.0000 0.0000 4.4880"/><geometry><box size="0.011 0.0145 0.025"/></geometry></collision>
    <visual><origin xyz="0.0055 -0.0239 0.0125" rpy="0.0000 0.0000 4.9368"/><geometry><box size="0.011 0.0145 0.025"/></geometry><material name="tape11"><color rgba="0.850 0.800 0.550 1.000"/></material></visual>
    <collision><origin xyz="0.0055 -0.0239 0.0125" rpy="0.0000 0.0000 4.9368"/><geometry><box size="0.011 0.0145 0.025"/></geometry></collision>
    <visual><origin xyz="0.0153 -0.0192 0.0125" rpy="0.0000 0.0000 5.3856"/><geometry><box size="0.011 0.0145 0.025"/></geometry><material name="tape12"><color rgba="0.850 0.800 0.550 1.000"/></material></visual>
    <collision><origin xyz="0.0153 -0.0192 0.0125" rpy="0.0000 0.0000 5.3856"/><geometry><box size="0.011 0.0145 0.025"/></geometry></collision>
    <visual><origin xyz="0.0221 -0.0106 0.0125" rpy="0.0000 0.0000 5.8344"/><geometry><box size="0.011 0.0145 0.025"/></geometry><material name="tape13"><color rgba="0.850 0.800 0.550 1.000"/></material></visual>
    <collision><origin xyz="0.0221 -0.0106 0.0125" rpy="0.0000 0.0000 5.8344"/><geometry><box size="0.011 0.0145 0.025"/></geometry></collision>
  </link>
</robot>
