<?xml version="1.0"?>
<!--
  The true arm of scenarios/six_joint.toml: controller/models/six_joint_arm.urdf (the controllers'
  nominal model) with the link masses and inertias off by 10-20 % (each link's factor in its
  comment: a denser or lighter link of the same shape) and joint friction the nominal model does not
  have (<dynamics> viscous damping N m s/rad and Coulomb friction N m). Kinematics, joint limits and
  rotor inertias are the nominal ones.
-->
<robot name="six_joint_arm" xmlns:drake="http://drake.mit.edu">
  <link name="base_link"/>

  <joint name="shoulder_yaw" type="revolute">
    <parent link="base_link"/> <child link="shoulder"/>
    <origin xyz="0 0 0.10" rpy="0 0 0"/> <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="150" velocity="3.2"/>
    <dynamics damping="0.5" friction="1"/>
  </joint>
  <link name="shoulder">  <!-- true: 1.15 x nominal mass and inertia -->
    <inertial>
      <origin xyz="0 0 0.08"/> <mass value="4.6"/>
      <inertia ixx="0.0139533" ixy="0" ixz="0" iyy="0.0139533" iyz="0" izz="0.00828"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.08"/>
      <geometry><cylinder radius="0.06" length="0.16"/></geometry>
    </visual>
  </link>

  <joint name="shoulder_pitch" type="revolute">
    <parent link="shoulder"/> <child link="upper_arm"/>
    <origin xyz="0 0 0.16" rpy="0 0 0"/> <axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="150" velocity="3.2"/>
    <dynamics damping="0.5" friction="1"/>
  </joint>
  <link name="upper_arm">  <!-- true: 0.85 x nominal mass and inertia -->
    <inertial>
      <origin xyz="0.225 0 0"/> <mass value="6.8"/>
      <inertia ixx="0.0085" ixy="0" ixz="0" iyy="0.119" iyz="0" izz="0.119"/>
    </inertial>
    <visual>
      <origin xyz="0.225 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.05" length="0.45"/></geometry>
    </visual>
  </link>

  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/> <child link="forearm"/>
    <origin xyz="0.45 0 0" rpy="0 0 0"/> <axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="150" velocity="3.2"/>
    <dynamics damping="0.3" friction="0.6"/>
  </joint>
  <link name="forearm">  <!-- true: 1.2 x nominal mass and inertia -->
    <inertial>
      <origin xyz="0.20 0 0"/> <mass value="3.6"/>
      <inertia ixx="0.00288" ixy="0" ixz="0" iyy="0.04944" iyz="0" izz="0.04944"/>
    </inertial>
    <visual>
      <origin xyz="0.2 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.04" length="0.4"/></geometry>
    </visual>
  </link>

  <joint name="wrist_pitch" type="revolute">
    <parent link="forearm"/> <child link="wrist_1"/>
    <origin xyz="0.40 0 0" rpy="0 0 0"/> <axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="28" velocity="3.2"/>
    <dynamics damping="0.1" friction="0.2"/>
  </joint>
  <link name="wrist_1">  <!-- true: 0.88 x nominal mass and inertia -->
    <inertial>
      <origin xyz="0 0 0.055"/> <mass value="1.32"/>
      <inertia ixx="0.001859" ixy="0" ixz="0" iyy="0.001859" iyz="0" izz="0.001056"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.055"/>
      <geometry><cylinder radius="0.04" length="0.11"/></geometry>
    </visual>
  </link>

  <joint name="wrist_yaw" type="revolute">
    <parent link="wrist_1"/> <child link="wrist_2"/>
    <origin xyz="0 0 0.11" rpy="0 0 0"/> <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="28" velocity="3.2"/>
    <dynamics damping="0.1" friction="0.2"/>
  </joint>
  <link name="wrist_2">  <!-- true: 1.12 x nominal mass and inertia -->
    <inertial>
      <origin xyz="0.05 0 0"/> <mass value="1.68"/>
      <inertia ixx="0.001344" ixy="0" ixz="0" iyy="0.002072" iyz="0" izz="0.002072"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.04" length="0.1"/></geometry>
    </visual>
  </link>

  <joint name="wrist_roll" type="revolute">
    <parent link="wrist_2"/> <child link="flange"/>
    <origin xyz="0.10 0 0" rpy="0 0 0"/> <axis xyz="1 0 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="28" velocity="3.2"/>
    <dynamics damping="0.1" friction="0.2"/>
  </joint>
  <link name="flange">  <!-- true: 0.82 x nominal mass and inertia -->
    <inertial>
      <origin xyz="0.04 0 0"/> <mass value="0.41"/>
      <inertia ixx="0.000328" ixy="0" ixz="0" iyy="0.000382667" iyz="0" izz="0.000382667"/>
    </inertial>
    <visual>
      <origin xyz="0.04 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.04" length="0.08"/></geometry>
    </visual>
  </link>

  <!-- rotor inertia (kg m^2) * 100^2 = reflected inertia: 0.6, 0.6, 0.3, 0.1, 0.1, 0.1 kg m^2 -->
  <transmission name="shoulder_yaw_drive">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder_yaw"/>
    <actuator name="shoulder_yaw_motor"><drake:rotor_inertia value="6e-5"/><drake:gear_ratio value="100"/></actuator>
  </transmission>
  <transmission name="shoulder_pitch_drive">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder_pitch"/>
    <actuator name="shoulder_pitch_motor"><drake:rotor_inertia value="6e-5"/><drake:gear_ratio value="100"/></actuator>
  </transmission>
  <transmission name="elbow_drive">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="elbow"/>
    <actuator name="elbow_motor"><drake:rotor_inertia value="3e-5"/><drake:gear_ratio value="100"/></actuator>
  </transmission>
  <transmission name="wrist_pitch_drive">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_pitch"/>
    <actuator name="wrist_pitch_motor"><drake:rotor_inertia value="1e-5"/><drake:gear_ratio value="100"/></actuator>
  </transmission>
  <transmission name="wrist_yaw_drive">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_yaw"/>
    <actuator name="wrist_yaw_motor"><drake:rotor_inertia value="1e-5"/><drake:gear_ratio value="100"/></actuator>
  </transmission>
  <transmission name="wrist_roll_drive">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_roll"/>
    <actuator name="wrist_roll_motor"><drake:rotor_inertia value="1e-5"/><drake:gear_ratio value="100"/></actuator>
  </transmission>
</robot>
