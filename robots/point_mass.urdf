<?xml version="1.0"?>
<!-- A point mass of 1 kg moving in the x-z plane: two actuated prismatic joints (x, then z) and
     no joint dynamics. The closed-form reference of flatforce's unilateral contacts: a block on a
     table (z = 0) pulled up, dropped onto it. -->
<robot name="point_mass">
  <link name="world"/>
  <link name="carriage">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="1e-6"/>
      <inertia ixx="1e-9" ixy="0" ixz="0" iyy="1e-9" iyz="0" izz="1e-9"/>
    </inertial>
  </link>
  <link name="mass">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>
    </inertial>
  </link>
  <joint name="slide_x" type="prismatic">
    <parent link="world"/>
    <child link="carriage"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="100" velocity="10"/>
  </joint>
  <joint name="slide_z" type="prismatic">
    <parent link="carriage"/>
    <child link="mass"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="100" velocity="10"/>
  </joint>
</robot>
