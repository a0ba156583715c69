<?xml version="1.0"?>
<!-- e-puck (v1) after Webots E-puck.proto: wheels r 0.02 m on a 0.052 m axle, body cylinder
     r 0.037 m x 0.045 m, 0.15 kg in all. The base_link frame sits on the wheel axle, 0.02 m above
     the ground, x forward, z up (REP 103); PyBullet reports the base pose at the inertial origin,
     so the inertial origin is kept at the link origin. Two small frictionless skids stand in for the
     plastic points the real robot rests on. -->
<robot name="epuck">
  <material name="body"><color rgba="0.85 0.85 0.80 1"/></material>
  <material name="wheel"><color rgba="0.15 0.15 0.15 1"/></material>
  <material name="top"><color rgba="0.2 0.6 0.2 1"/></material>

  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="0.13"/>
      <inertia ixx="5.9e-5" iyy="5.9e-5" izz="8.9e-5" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0055"/>
      <geometry><cylinder radius="0.037" length="0.045"/></geometry>
      <material name="body"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.0285"/>
      <geometry><cylinder radius="0.036" length="0.002"/></geometry>
      <material name="top"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0055"/>
      <geometry><cylinder radius="0.037" length="0.045"/></geometry>
    </collision>
  </link>

  <link name="front_skid">
    <inertial><origin xyz="0 0 0"/><mass value="0.005"/>
      <inertia ixx="1e-8" iyy="1e-8" izz="1e-8" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><sphere radius="0.004"/></geometry></collision>
  </link>
  <joint name="front_skid_joint" type="fixed">
    <parent link="base_link"/><child link="front_skid"/>
    <origin xyz="0.025 0 -0.016"/>
  </joint>

  <link name="rear_skid">
    <inertial><origin xyz="0 0 0"/><mass value="0.005"/>
      <inertia ixx="1e-8" iyy="1e-8" izz="1e-8" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><sphere radius="0.004"/></geometry></collision>
  </link>
  <joint name="rear_skid_joint" type="fixed">
    <parent link="base_link"/><child link="rear_skid"/>
    <origin xyz="-0.025 0 -0.016"/>
  </joint>

  <link name="left_wheel">
    <inertial><origin xyz="0 0 0"/><mass value="0.005"/>
      <inertia ixx="5e-7" iyy="1e-6" izz="5e-7" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.02" length="0.003"/></geometry>
      <material name="wheel"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.02" length="0.003"/></geometry>
    </collision>
  </link>
  <joint name="left_wheel_joint" type="continuous">
    <parent link="base_link"/><child link="left_wheel"/>
    <origin xyz="0 0.026 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <link name="right_wheel">
    <inertial><origin xyz="0 0 0"/><mass value="0.005"/>
      <inertia ixx="5e-7" iyy="1e-6" izz="5e-7" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.02" length="0.003"/></geometry>
      <material name="wheel"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.02" length="0.003"/></geometry>
    </collision>
  </link>
  <joint name="right_wheel_joint" type="continuous">
    <parent link="base_link"/><child link="right_wheel"/>
    <origin xyz="0 -0.026 0"/>
    <axis xyz="0 1 0"/>
  </joint>
</robot>
