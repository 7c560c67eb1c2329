<?xml version="1.0"?>
<!--
  A generic six-joint industrial-style arm (yaw, pitch, pitch, pitch, yaw, roll) for the
  n = 6 controller benchmark and tests. Invented, plausible numbers: solid-cylinder
  links (inertia about each link's centre of mass), harmonic-drive rotors with gear
  ratio 100 (Drake's transmission tags, read by controller.urdf_model.UrdfModel as
  armature). World z is up; gravity is the standard (0, 0, -9.81). The visual cylinders are
  the links' shapes for viewers (Rerun draws them); the dynamics read only the inertials.
-->
<robot name="six_joint_arm" xmlns:drake="http://drake.mit.edu">
  <link name="base_link"/>

  <joint name="shoulder_yaw" type="revolute">
    <parent link="base_link"/> <child link="shoulder"/>
    <origin xyz="0 0 0.10" rpy="0 0 0"/> <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="150" velocity="3.2"/>
  </joint>
  <link name="shoulder">  <!-- cylinder 4.0 kg, r 0.06 m, length 0.16 m along z -->
    <inertial>
      <origin xyz="0 0 0.08"/> <mass value="4.0"/>
      <inertia ixx="0.0121333" ixy="0" ixz="0" iyy="0.0121333" iyz="0" izz="0.0072"/>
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
  </joint>
  <link name="upper_arm">  <!-- cylinder 8.0 kg, r 0.05 m, length 0.45 m along x -->
    <inertial>
      <origin xyz="0.225 0 0"/> <mass value="8.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.14" iyz="0" izz="0.14"/>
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
  </joint>
  <link name="forearm">  <!-- cylinder 3.0 kg, r 0.04 m, length 0.40 m along x -->
    <inertial>
      <origin xyz="0.20 0 0"/> <mass value="3.0"/>
      <inertia ixx="0.0024" ixy="0" ixz="0" iyy="0.0412" iyz="0" izz="0.0412"/>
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
  </joint>
  <link name="wrist_1">  <!-- cylinder 1.5 kg, r 0.04 m, length 0.11 m along z -->
    <inertial>
      <origin xyz="0 0 0.055"/> <mass value="1.5"/>
      <inertia ixx="0.0021125" ixy="0" ixz="0" iyy="0.0021125" iyz="0" izz="0.0012"/>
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
  </joint>
  <link name="wrist_2">  <!-- cylinder 1.5 kg, r 0.04 m, length 0.10 m along x -->
    <inertial>
      <origin xyz="0.05 0 0"/> <mass value="1.5"/>
      <inertia ixx="0.0012" ixy="0" ixz="0" iyy="0.00185" iyz="0" izz="0.00185"/>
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
  </joint>
  <link name="flange">  <!-- cylinder 0.5 kg, r 0.04 m, length 0.08 m along x -->
    <inertial>
      <origin xyz="0.04 0 0"/> <mass value="0.5"/>
      <inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.000466667" iyz="0" izz="0.000466667"/>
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
