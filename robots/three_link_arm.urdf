<?xml version="1.0"?>
<!--
  A planar three-link arm: the seed paper's arm (section 3) with a third link, for the crank of
  issue 23 (R-bar handed over by margin). Base at the top, links 1 m long and hanging along -z at
  theta = 0, unit point masses at the ends of links 1 and 2 and at the middle of link 3 (no
  rotational inertia). All joints turn about -y, so that the tip is at
      x = sin(t1) + sin(t1 + t2) + sin(t1 + t2 + t3),
      z = -(cos(t1) + cos(t1 + t2) + cos(t1 + t2 + t3)).
  The link cylinders and mass spheres are visual only: they carry no inertia.
-->
<robot name="three_link_arm">
  <material name="steel"><color rgba="0.55 0.6 0.68 1"/></material>
  <material name="mass"><color rgba="0.1 0.1 0.12 1"/></material>
  <material name="base"><color rgba="0.8 0.45 0.1 1"/></material>

  <link name="base">
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.3 0.3 0.1"/></geometry>
      <material name="base"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-12.5664" upper="12.5664" effort="200" velocity="20"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 -1" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="1.0"/></geometry>
      <material name="steel"/>
    </visual>
    <visual>
      <origin xyz="0 0 -1" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
      <material name="mass"/>
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 -1" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-12.5664" upper="12.5664" effort="200" velocity="20"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 -1" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="1.0"/></geometry>
      <material name="steel"/>
    </visual>
    <visual>
      <origin xyz="0 0 -1" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
      <material name="mass"/>
    </visual>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 -1" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-12.5664" upper="12.5664" effort="200" velocity="20"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="1.0"/></geometry>
      <material name="steel"/>
    </visual>
    <visual>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
      <material name="mass"/>
    </visual>
  </link>
  <joint name="tip_joint" type="fixed">
    <parent link="link3"/>
    <child link="tip"/>
    <origin xyz="0 0 -1" rpy="0 0 0"/>
  </joint>
  <link name="tip"/>
</robot>
