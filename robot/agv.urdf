<?xml version="1.0"?>
<!-- A differential-drive factory tugger, about 1.0 x 0.7 m.
     base_link sits on the floor under the midpoint of the drive axle: x forward, y left, z up.
     Sensor parameters that URDF cannot hold live in agv.toml beside this file. -->
<robot name="agv">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.27"/>
      <mass value="150"/>
      <inertia ixx="7.3" ixy="0" ixz="0" iyy="13.6" iyz="0" izz="18.6"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.27"/>
      <geometry><box size="1.0 0.7 0.3"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.27"/>
      <geometry><box size="1.0 0.7 0.3"/></geometry>
    </collision>
  </link>

  <link name="left_wheel">
    <inertial>
      <mass value="5"/>
      <inertia ixx="0.014" ixy="0" ixz="0" iyy="0.025" iyz="0" izz="0.014"/>
    </inertial>
    <visual>
      <origin rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.1" length="0.06"/></geometry>
    </visual>
    <collision>
      <origin rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.1" length="0.06"/></geometry>
    </collision>
  </link>
  <joint name="left_wheel_joint" type="continuous">
    <origin xyz="0 0.29 0.1"/>
    <parent link="base_link"/>
    <child link="left_wheel"/>
    <axis xyz="0 1 0"/>
  </joint>

  <link name="right_wheel">
    <inertial>
      <mass value="5"/>
      <inertia ixx="0.014" ixy="0" ixz="0" iyy="0.025" iyz="0" izz="0.014"/>
    </inertial>
    <visual>
      <origin rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.1" length="0.06"/></geometry>
    </visual>
    <collision>
      <origin rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.1" length="0.06"/></geometry>
    </collision>
  </link>
  <joint name="right_wheel_joint" type="continuous">
    <origin xyz="0 -0.29 0.1"/>
    <parent link="base_link"/>
    <child link="right_wheel"/>
    <axis xyz="0 1 0"/>
  </joint>

  <!-- Passive casters: frictionless spheres. The simulation mounts each on a stiff preloaded
       spring (see src/sim), as sprung casters are on a real tugger, so the drive wheels keep
       their traction on four-point contact. -->
  <link name="front_caster">
    <visual><geometry><sphere radius="0.05"/></geometry></visual>
    <collision><geometry><sphere radius="0.05"/></geometry></collision>
  </link>
  <joint name="front_caster_joint" type="fixed">
    <origin xyz="0.4 0 0.05"/>
    <parent link="base_link"/>
    <child link="front_caster"/>
  </joint>
  <link name="rear_caster">
    <visual><geometry><sphere radius="0.05"/></geometry></visual>
    <collision><geometry><sphere radius="0.05"/></geometry></collision>
  </link>
  <joint name="rear_caster_joint" type="fixed">
    <origin xyz="-0.4 0 0.05"/>
    <parent link="base_link"/>
    <child link="rear_caster"/>
  </joint>

  <!-- Sensor mast at the front, carrying the stereo pair and the IR bar-code scanner. -->
  <link name="mast">
    <inertial>
      <mass value="8"/>
      <inertia ixx="0.6" ixy="0" ixz="0" iyy="0.6" iyz="0" izz="0.05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.5"/>
      <geometry><box size="0.08 0.4 1.0"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.5"/>
      <geometry><box size="0.08 0.4 1.0"/></geometry>
    </collision>
  </link>
  <joint name="mast_joint" type="fixed">
    <origin xyz="0.38 0 0.42"/>
    <parent link="base_link"/>
    <child link="mast"/>
  </joint>

  <!-- Camera links: x forward, y left, z up (ROS body convention), pitched 0.2 rad down.
       The optical frame (x right, y down, z forward) is derived from them in src/robot. -->
  <link name="left_camera"/>
  <joint name="left_camera_joint" type="fixed">
    <origin xyz="0.06 0.15 0.85" rpy="0 0.2 0"/>
    <parent link="mast"/>
    <child link="left_camera"/>
  </joint>
  <link name="right_camera"/>
  <joint name="right_camera_joint" type="fixed">
    <origin xyz="0.06 -0.15 0.85" rpy="0 0.2 0"/>
    <parent link="mast"/>
    <child link="right_camera"/>
  </joint>

  <link name="ir_scanner">
    <visual><geometry><cylinder radius="0.06" length="0.1"/></geometry></visual>
  </link>
  <joint name="ir_scanner_joint" type="fixed">
    <origin xyz="0 0 1.05"/>
    <parent link="mast"/>
    <child link="ir_scanner"/>
  </joint>
</robot>
