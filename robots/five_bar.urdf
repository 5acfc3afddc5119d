<?xml version="1.0"?>
<!-- A planar five-bar parallel linkage in the x-z plane (joint axes along y, gravity -z):
     two base joints 0.2 m apart (active), proximal links 0.3 m, distal links 0.35 m, passive
     elbows.  As a tree it is two serial arms; the loop is closed by a constraint that makes
     left_tip and right_tip coincide (configs/five_bar.yaml): n = 4, r = 2, l = 2.
     Links are uniform rods of 0.2 kg (proximal) and 0.15 kg (distal) along their local +z. -->
<robot name="five_bar">
  <link name="base">
    <visual><geometry><box size="0.3 0.04 0.04"/></geometry><material name="grey"><color rgba="0.5 0.5 0.5 1"/></material></visual>
  </link>

  <joint name="left_base" type="revolute">
    <parent link="base"/><child link="left_proximal"/>
    <origin xyz="-0.1 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3.1416" upper="3.1416" effort="20" velocity="20"/>
  </joint>
  <link name="left_proximal">
    <inertial><origin xyz="0 0 0.15"/><mass value="0.2"/><inertia ixx="0.0015" iyy="0.0015" izz="0.00001" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.15"/><geometry><cylinder radius="0.01" length="0.3"/></geometry><material name="blue"><color rgba="0.2 0.4 0.8 1"/></material></visual>
  </link>
  <joint name="left_elbow" type="revolute">
    <parent link="left_proximal"/><child link="left_distal"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3.1416" upper="3.1416" effort="0" velocity="20"/>
  </joint>
  <link name="left_distal">
    <inertial><origin xyz="0 0 0.175"/><mass value="0.15"/><inertia ixx="0.00153" iyy="0.00153" izz="0.00001" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.175"/><geometry><cylinder radius="0.008" length="0.35"/></geometry><material name="light"><color rgba="0.6 0.7 0.9 1"/></material></visual>
  </link>
  <joint name="left_tip_joint" type="fixed">
    <parent link="left_distal"/><child link="left_tip"/><origin xyz="0 0 0.35" rpy="0 0 0"/>
  </joint>
  <link name="left_tip"/>

  <joint name="right_base" type="revolute">
    <parent link="base"/><child link="right_proximal"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3.1416" upper="3.1416" effort="20" velocity="20"/>
  </joint>
  <link name="right_proximal">
    <inertial><origin xyz="0 0 0.15"/><mass value="0.2"/><inertia ixx="0.0015" iyy="0.0015" izz="0.00001" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.15"/><geometry><cylinder radius="0.01" length="0.3"/></geometry><material name="red"><color rgba="0.8 0.3 0.2 1"/></material></visual>
  </link>
  <joint name="right_elbow" type="revolute">
    <parent link="right_proximal"/><child link="right_distal"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3.1416" upper="3.1416" effort="0" velocity="20"/>
  </joint>
  <link name="right_distal">
    <inertial><origin xyz="0 0 0.175"/><mass value="0.15"/><inertia ixx="0.00153" iyy="0.00153" izz="0.00001" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.175"/><geometry><cylinder radius="0.008" length="0.35"/></geometry><material name="pink"><color rgba="0.9 0.6 0.5 1"/></material></visual>
  </link>
  <joint name="right_tip_joint" type="fixed">
    <parent link="right_distal"/><child link="right_tip"/><origin xyz="0 0 0.35" rpy="0 0 0"/>
  </joint>
  <link name="right_tip"/>
</robot>
