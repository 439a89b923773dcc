<?xml version="1.0"?>
<robot name="crawler_3leg">
  <link name="world"><inertial><mass value="0.001"/><inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="root_x"><inertial><mass value="0.001"/><inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="root_z"><inertial><mass value="0.001"/><inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="slide_x" type="prismatic"><parent link="world"/><child link="root_x"/><axis xyz="1 0 0"/><limit lower="1" upper="-1" effort="0" velocity="1000"/></joint>
  <joint name="slide_z" type="prismatic"><parent link="root_x"/><child link="root_z"/><axis xyz="0 0 1"/><limit lower="-1" upper="10" effort="0" velocity="1000"/></joint>
  <joint name="pitch" type="continuous"><parent link="root_z"/><child link="body"/><axis xyz="0 1 0"/></joint>
  <link name="body"><inertial><origin xyz="0 0 0.0700"/><mass value="0.3"/><inertia ixx="0.0008125" iyy="0.00153" izz="0.0021625" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.0000 0 0.0700"/><geometry><box size="0.2400 0.1700 0.0200"/></geometry><material name="body"><color rgba="0.25 0.45 0.8 1"/></material></visual>
    <visual><origin xyz="0.1000 0 0.0300"/><geometry><box size="0.0400 0.1700 0.0600"/></geometry><material name="body"><color rgba="0.25 0.45 0.8 1"/></material></visual>
    <visual><origin xyz="-0.1000 0 0.0300"/><geometry><box size="0.0400 0.1700 0.0600"/></geometry><material name="body"><color rgba="0.25 0.45 0.8 1"/></material></visual>
    <collision><origin xyz="0.0000 0 0.0700"/><geometry><box size="0.2400 0.1700 0.0200"/></geometry></collision>
    <collision><origin xyz="0.1000 0 0.0300"/><geometry><box size="0.0400 0.1700 0.0600"/></geometry></collision>
    <collision><origin xyz="-0.1000 0 0.0300"/><geometry><box size="0.0400 0.1700 0.0600"/></geometry></collision>
  </link>
  <joint name="hip0" type="revolute"><parent link="body"/><child link="upper0"/><origin xyz="0 -0.0500 0.0600"/><axis xyz="0 1 0"/><limit lower="-1.047198" upper="1.047198" effort="3.0" velocity="8.0"/></joint>
  <link name="upper0"><inertial><origin xyz="0 0 -0.0200"/><mass value="0.05"/><inertia ixx="7.08333e-06" iyy="7.08333e-06" izz="8.33333e-07" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.0200"/><geometry><box size="0.008 0.008 0.0400"/></geometry><material name="leg"><color rgba="0.9 0.55 0.1 1"/></material></visual>
    <collision><origin xyz="0 0 -0.0400"/><geometry><sphere radius="0.008"/></geometry></collision>
  </link>
  <joint name="knee0" type="revolute"><parent link="upper0"/><child link="lower0"/><origin xyz="0 0 -0.0400"/><axis xyz="0 1 0"/><limit lower="-2.094395" upper="2.094395" effort="3.0" velocity="8.0"/></joint>
  <link name="lower0"><inertial><origin xyz="0 0 -0.0200"/><mass value="0.05"/><inertia ixx="7.08333e-06" iyy="7.08333e-06" izz="8.33333e-07" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.0200"/><geometry><box size="0.007 0.007 0.0400"/></geometry><material name="leg"><color rgba="0.9 0.55 0.1 1"/></material></visual>
    <visual><origin xyz="0 0 -0.0400"/><geometry><sphere radius="0.008"/></geometry><material name="tip"><color rgba="0.85 0.1 0.1 1"/></material></visual>
    <collision><origin xyz="0 0 -0.0400"/><geometry><sphere radius="0.008"/></geometry></collision>
  </link>
  <joint name="hip1" type="revolute"><parent link="body"/><child link="upper1"/><origin xyz="0 0.0000 0.0600"/><axis xyz="0 1 0"/><limit lower="-1.047198" upper="1.047198" effort="3.0" velocity="8.0"/></joint>
  <link name="upper1"><inertial><origin xyz="0 0 -0.0200"/><mass value="0.05"/><inertia ixx="7.08333e-06" iyy="7.08333e-06" izz="8.33333e-07" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.0200"/><geometry><box size="0.008 0.008 0.0400"/></geometry><material name="leg"><color rgba="0.9 0.55 0.1 1"/></material></visual>
    <collision><origin xyz="0 0 -0.0400"/><geometry><sphere radius="0.008"/></geometry></collision>
  </link>
  <joint name="knee1" type="revolute"><parent link="upper1"/><child link="lower1"/><origin xyz="0 0 -0.0400"/><axis xyz="0 1 0"/><limit lower="-2.094395" upper="2.094395" effort="3.0" velocity="8.0"/></joint>
  <link name="lower1"><inertial><origin xyz="0 0 -0.0200"/><mass value="0.05"/><inertia ixx="7.08333e-06" iyy="7.08333e-06" izz="8.33333e-07" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.0200"/><geometry><box size="0.007 0.007 0.0400"/></geometry><material name="leg"><color rgba="0.9 0.55 0.1 1"/></material></visual>
    <visual><origin xyz="0 0 -0.0400"/><geometry><sphere radius="0.008"/></geometry><material name="tip"><color rgba="0.85 0.1 0.1 1"/></material></visual>
    <collision><origin xyz="0 0 -0.0400"/><geometry><sphere radius="0.008"/></geometry></collision>
  </link>
  <joint name="hip2" type="revolute"><parent link="body"/><child link="upper2"/><origin xyz="0 0.0500 0.0600"/><axis xyz="0 1 0"/><limit lower="-1.047198" upper="1.047198" effort="3.0" velocity="8.0"/></joint>
  <link name="upper2"><inertial><origin xyz="0 0 -0.0200"/><mass value="0.05"/><inertia ixx="7.08333e-06" iyy="7.08333e-06" izz="8.33333e-07" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.0200"/><geometry><box size="0.008 0.008 0.0400"/></geometry><material name="leg"><color rgba="0.9 0.55 0.1 1"/></material></visual>
    <collision><origin xyz="0 0 -0.0400"/><geometry><sphere radius="0.008"/></geometry></collision>
  </link>
  <joint name="knee2" type="revolute"><parent link="upper2"/><child link="lower2"/><origin xyz="0 0 -0.0400"/><axis xyz="0 1 0"/><limit lower="-2.094395" upper="2.094395" effort="3.0" velocity="8.0"/></joint>
  <link name="lower2"><inertial><origin xyz="0 0 -0.0200"/><mass value="0.05"/><inertia ixx="7.08333e-06" iyy="7.08333e-06" izz="8.33333e-07" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.0200"/><geometry><box size="0.007 0.007 0.0400"/></geometry><material name="leg"><color rgba="0.9 0.55 0.1 1"/></material></visual>
    <visual><origin xyz="0 0 -0.0400"/><geometry><sphere radius="0.008"/></geometry><material name="tip"><color rgba="0.85 0.1 0.1 1"/></material></visual>
    <collision><origin xyz="0 0 -0.0400"/><geometry><sphere radius="0.008"/></geometry></collision>
  </link>
</robot>
