<?xml version="1.0"?>
<!--
  A test arm with every feature the URDF plant FMU reads: a fixed mount turned by rpy, revolute and
  prismatic joints, an axis off the coordinate axes, joint origins with rpy, a link behind a fixed
  joint (merged into the body before it), a fixed side branch (a sensor), full inertia tensors
  with rotated inertial frames, <dynamics> damping and friction, limits, and a rotor inertia in
  Drake's transmission tags. Invented numbers.
-->
<robot name="mixed_arm" xmlns:drake="http://drake.mit.edu">
  <link name="world_base">
    <inertial><mass value="20"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
  </link>
  <joint name="mount" type="fixed">
    <parent link="world_base"/> <child link="pedestal"/>
    <origin xyz="0.1 -0.05 0.3" rpy="0.2 -0.1 0.4"/>
  </joint>
  <link name="pedestal">
    <inertial><mass value="5"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
  </link>

  <joint name="turn" type="revolute">
    <parent link="pedestal"/> <child link="column"/>
    <origin xyz="0 0 0.2" rpy="0 0 0.3"/> <axis xyz="0 0 1"/>
    <dynamics damping="0.4" friction="0.3"/>
    <limit lower="-3" upper="3" effort="100" velocity="4"/>
  </joint>
  <link name="column">
    <inertial>
      <origin xyz="0.02 0.01 0.25" rpy="0.1 0.2 0.3"/> <mass value="3.5"/>
      <inertia ixx="0.05" ixy="0.002" ixz="-0.001" iyy="0.06" iyz="0.003" izz="0.02"/>
    </inertial>
  </link>

  <joint name="lift" type="prismatic">
    <parent link="column"/> <child link="carriage"/>
    <origin xyz="0.05 0 0.4" rpy="0.3 0 0"/> <axis xyz="0.3 0.4 0.866"/>
    <dynamics damping="2.0"/>
    <limit lower="-0.5" upper="0.5" effort="300" velocity="1"/>
  </joint>
  <link name="carriage">
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0.5 0"/> <mass value="2.0"/>
      <inertia ixx="0.01" ixy="0.001" ixz="0" iyy="0.02" iyz="-0.002" izz="0.015"/>
    </inertial>
  </link>
  <joint name="carriage_plate" type="fixed">
    <parent link="carriage"/> <child link="plate"/>
    <origin xyz="0.2 0.05 -0.02" rpy="0 0 1.0"/>
  </joint>
  <link name="plate">
    <inertial>
      <origin xyz="0.03 0 0.01"/> <mass value="0.7"/>
      <inertia ixx="0.002" ixy="0" ixz="0.0003" iyy="0.003" iyz="0" izz="0.004"/>
    </inertial>
  </link>

  <joint name="tilt" type="revolute">
    <parent link="plate"/> <child link="forearm"/>
    <origin xyz="0.1 0 0" rpy="-0.2 0.1 0"/> <axis xyz="1 0 0"/>
    <dynamics damping="0.1" friction="0.05"/>
    <limit lower="-2" upper="2" effort="50" velocity="5"/>
  </joint>
  <link name="forearm">
    <inertial>
      <origin xyz="0 0.15 0" rpy="0.4 0 0.2"/> <mass value="1.2"/>
      <inertia ixx="0.008" ixy="0.0005" ixz="0.0002" iyy="0.002" iyz="0.0001" izz="0.008"/>
    </inertial>
  </link>
  <joint name="sensor_mount" type="fixed">
    <parent link="forearm"/> <child link="sensor"/>
    <origin xyz="0 0.05 0.04" rpy="0 0 0"/>
  </joint>
  <link name="sensor">
    <inertial><origin xyz="0.01 0 0"/><mass value="0.3"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
  </link>

  <joint name="wrist" type="revolute">
    <parent link="forearm"/> <child link="hand"/>
    <origin xyz="0 0.3 0" rpy="0 0 0"/> <axis xyz="0 -0.6 0.8"/>
    <limit lower="-3" upper="3" effort="20" velocity="6"/>
  </joint>
  <link name="hand">
    <inertial>
      <origin xyz="0 0.05 0.02"/> <mass value="0.6"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.0008" iyz="0" izz="0.001"/>
    </inertial>
  </link>

  <transmission name="tilt_drive">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="tilt"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="tilt_motor"><drake:rotor_inertia value="2e-5"/><drake:gear_ratio value="50"/></actuator>
  </transmission>
</robot>
