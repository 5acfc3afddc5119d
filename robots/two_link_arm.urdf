<?xml version="1.0"?>
<!--
  The two-link arm of section 3 of the seed paper (Gras & Nijmeijer 1989).
  Base at the top, both links 1 m long and hanging along -z at theta = 0, unit point
  masses at the elbow and at the tip (no rotational inertia).  Both joints turn about
  -y, so that the tip is at
      x = sin(theta1) + sin(theta1 + theta2),   z = -(cos(theta1) + cos(theta1 + theta2)).
  The link cylinders and mass spheres are visual only: they carry no inertia.
-->
<robot name="two_link_arm">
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
    <limit lower="-6.2832" upper="6.2832" effort="200" velocity="20"/>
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
      <geometry><sphere radius="0.07"/></geometry>
      <material name="mass"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 -1" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.2832" upper="6.2832" effort="200" velocity="20"/>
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
      <geometry><sphere radius="0.07"/></geometry>
      <material name="mass"/>
    </visual>
  </link>

  <joint name="tip_joint" type="fixed">
    <parent link="link2"/>
    <child link="tip"/>
    <origin xyz="0 0 -1" rpy="0 0 0"/>
  </joint>
  <link name="tip"/>
</robot>
