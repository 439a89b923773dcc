<?xml version="1.0"?>
<robot name="arm_8link">
  <link name="base"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial><visual><origin xyz="0 0 0.025"/><geometry><cylinder radius="0.05" length="0.05"/></geometry><material name="base"><color rgba="0.2 0.2 0.2 1"/></material></visual></link>
  <joint name="j0" type="revolute"><parent link="base"/><child link="link0"/><origin xyz="0 0 0.0500"/><axis xyz="0 0 1"/><limit lower="-3.141593" upper="3.141593" effort="10" velocity="10"/></joint>
  <link name="link0"><inertial><origin xyz="0.062500 0 0"/><mass value="0.1"/><inertia ixx="2.66667e-05" iyy="0.000143542" izz="0.000143542" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.062500 0 0"/><geometry><box size="0.125000 0.0400 0.0400"/></geometry><material name="l0"><color rgba="0.35 0.35 0.95 1"/></material></visual>
    <visual><geometry><cylinder radius="0.0240" length="0.0480"/></geometry><material name="joint"><color rgba="0 0 0 1"/></material></visual>
    <collision><origin xyz="0.062500 0 0"/><geometry><box size="0.125000 0.0400 0.0400"/></geometry></collision>
  </link>
  <joint name="j1" type="revolute"><parent link="link0"/><child link="link1"/><origin xyz="0.125000 0 0"/><axis xyz="0 0 1"/><limit lower="-2.792527" upper="2.792527" effort="10" velocity="10"/></joint>
  <link name="link1"><inertial><origin xyz="0.062500 0 0"/><mass value="0.1"/><inertia ixx="2.66667e-05" iyy="0.000143542" izz="0.000143542" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.062500 0 0"/><geometry><box size="0.125000 0.0400 0.0400"/></geometry><material name="l1"><color rgba="0.42 0.42 0.95 1"/></material></visual>
    <visual><geometry><cylinder radius="0.0240" length="0.0480"/></geometry><material name="joint"><color rgba="0 0 0 1"/></material></visual>
    <collision><origin xyz="0.062500 0 0"/><geometry><box size="0.125000 0.0400 0.0400"/></geometry></collision>
  </link>
  <joint name="j2" type="revolute"><parent link="link1"/><child link="link2"/><origin xyz="0.125000 0 0"/><axis xyz="0 0 1"/><limit lower="-2.792527" upper="2.792527" effort="10" velocity="10"/></joint>
  <link name="link2"><inertial><origin xyz="0.062500 0 0"/><mass value="0.1"/><inertia ixx="2.66667e-05" iyy="0.000143542" izz="0.000143542" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.062500 0 0"/><geometry><box size="0.125000 0.0400 0.0400"/></geometry><material name="l2"><color rgba="0.49 0.49 0.95 1"/></material></visual>
    <visual><geometry><cylinder radius="0.0240" length="0.0480"/></geometry><material name="joint"><color rgba="0 0 0 1"/></material></visual>
    <collision><origin xyz="0.062500 0 0"/><geometry><box size="0.125000 0.0400 0.0400"/></geometry></collision>
  </link>
  <joint name="j3" type="revolute"><parent link="link2"/><child link="link3"/><origin xyz="0.125000 0 0"/><axis xyz="0 0 1"/><limit lower="-2.792527" upper="2.792527" effort="10" velocity="10"/></joint>
  <link name="link3"><inertial><origin xyz="0.062500 0 0"/><mass value="0.1"/><inertia ixx="2.66667e-05" iyy="0.000143542" izz="0.000143542" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.062500 0 0"/><geometry><box size="0.125000 0.0400 0.0400"/></geometry><material name="l3"><color rgba="0.56 0.56 0.95 1"/></material></visual>
    <visual><geometry><cylinder radius="0.0240" length="0.0480"/></geometry><material name="joint"><color rgba="0 0 0 1"/></material></visual>
    <collision><origin xyz="0.062500 0 0"/><geometry><box size="0.125000 0.0400 0.0400"/></geometry></collision>
  </link>
  <joint name="j4" type="revolute"><parent link="link3"/><child link="link4"/><origin xyz="0.125000 0 0"/><axis xyz="0 0 1"/><limit lower="-2.792527" upper="2.792527" effort="10" velocity="10"/></joint>
  <link name="link4"><inertial><origin xyz="0.062500 0 0"/><mass value="0.1"/><inertia ixx="2.66667e-05" iyy="0.000143542" izz="0.000143542" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.062500 0 0"/><geometry><box size="0.125000 0.0400 0.0400"/></geometry><material name="l4"><color rgba="0.64 0.64 0.95 1"/></material></visual>
    <visual><geometry><cylinder radius="0.0240" length="0.0480"/></geometry><material name="joint"><color rgba="0 0 0 1"/></material></visual>
    <collision><origin xyz="0.062500 0 0"/><geometry><box size="0.125000 0.0400 0.0400"/></geometry></collision>
  </link>
  <joint name="j5" type="revolute"><parent link="link4"/><child link="link5"/><origin xyz="0.125000 0 0"/><axis xyz="0 0 1"/><limit lower="-2.792527" upper="2.792527" effort="10" velocity="10"/></joint>
  <link name="link5"><inertial><origin xyz="0.062500 0 0"/><mass value="0.1"/><inertia ixx="2.66667e-05" iyy="0.000143542" izz="0.000143542" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.062500 0 0"/><geometry><box size="0.125000 0.0400 0.0400"/></geometry><material name="l5"><color rgba="0.71 0.71 0.95 1"/></material></visual>
    <visual><geometry><cylinder radius="0.0240" length="0.0480"/></geometry><material name="joint"><color rgba="0 0 0 1"/></material></visual>
    <collision><origin xyz="0.062500 0 0"/><geometry><box size="0.125000 0.0400 0.0400"/></geometry></collision>
  </link>
  <joint name="j6" type="revolute"><parent link="link5"/><child link="link6"/><origin xyz="0.125000 0 0"/><axis xyz="0 0 1"/><limit lower="-2.792527" upper="2.792527" effort="10" velocity="10"/></joint>
  <link name="link6"><inertial><origin xyz="0.062500 0 0"/><mass value="0.1"/><inertia ixx="2.66667e-05" iyy="0.000143542" izz="0.000143542" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.062500 0 0"/><geometry><box size="0.125000 0.0400 0.0400"/></geometry><material name="l6"><color rgba="0.78 0.78 0.95 1"/></material></visual>
    <visual><geometry><cylinder radius="0.0240" length="0.0480"/></geometry><material name="joint"><color rgba="0 0 0 1"/></material></visual>
    <collision><origin xyz="0.062500 0 0"/><geometry><box size="0.125000 0.0400 0.0400"/></geometry></collision>
  </link>
  <joint name="j7" type="revolute"><parent link="link6"/><child link="link7"/><origin xyz="0.125000 0 0"/><axis xyz="0 0 1"/><limit lower="-2.792527" upper="2.792527" effort="10" velocity="10"/></joint>
  <link name="link7"><inertial><origin xyz="0.062500 0 0"/><mass value="0.1"/><inertia ixx="2.66667e-05" iyy="0.000143542" izz="0.000143542" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.062500 0 0"/><geometry><box size="0.125000 0.0400 0.0400"/></geometry><material name="l7"><color rgba="0.85 0.85 0.95 1"/></material></visual>
    <visual><geometry><cylinder radius="0.0240" length="0.0480"/></geometry><material name="joint"><color rgba="0 0 0 1"/></material></visual>
    <collision><origin xyz="0.062500 0 0"/><geometry><box size="0.125000 0.0400 0.0400"/></geometry></collision>
  </link>
  <joint name="tip" type="fixed"><parent link="link7"/><child link="tip"/><origin xyz="0.125000 0 0"/></joint>
  <link name="tip"><inertial><mass value="0.01"/><inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><sphere radius="0.0260"/></geometry><material name="tip"><color rgba="0.85 0.1 0.1 1"/></material></visual>
    <collision><geometry><sphere radius="0.0200"/></geometry></collision>
  </link>
</robot>
